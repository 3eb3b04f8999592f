"""The real ArduPlane SITL firmware in the loop, from the executable a user gives: one process
and its bring-up (``process``), a fleet of them under a swarm run (``fleet``), ground truth from
its SIM_STATE (``truth``), and the flight-model fits that calibrate our SITL to it
(``calibration``)."""
