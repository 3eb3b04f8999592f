"""Swarm runs on one machine (``swarm-sim run``): a SITL and an agent process per aircraft over
real MAVLink sockets and real Zenoh sessions; the launcher, its options, the processes and their
command lines, the observer of ground truth and peer states, and injected faults."""
