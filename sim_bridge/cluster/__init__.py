"""Swarm runs spread over a Dask cluster: each node flies its share of the aircraft behind its own
Zenoh router, and the launcher observes them all (swarm-sim run --backend dask; docs/cluster.md)."""
