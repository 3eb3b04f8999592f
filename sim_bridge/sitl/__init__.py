"""Built-in kinematic SITL: a simulated ArduPlane-like fixed-wing behind a MAVLink endpoint."""
