"""What the agent knows of each autopilot it flies: one module per autopilot (arduplane.py)."""
