"""Configuration: scenario files, the [agent] table, Zenoh settings, and how refusals are reported."""
