"""The swarm in a browser: live over Zenoh (``swarm-sim view --live``, ``swarm-sim run --view``)
and replayed from a run directory or a campaign's encounter (``swarm-sim view PATH``); docs/view.md."""
