"""The edges: MAVLink to the autopilot, Zenoh to the peers. They convert between wire and messages."""
