"""Pure math and state machines: no I/O, no clock of their own (times are arguments)."""
