"""Publishes ground truth on Zenoh (embedded peer, explicit endpoints, no multicast scouting).

The session must be closed (``close`` or ``with``), and the process must not fork after
opening it (docs/zenoh.md, Sessions).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from sim_bridge.sitl.truth import TruthState
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.zenoh_settings import ZenohSettings, build_zenoh_config, load_zenoh_settings
from swarm_agent.messages import truth_key

log = logging.getLogger("sitl.truth")


@dataclass(frozen=True)
class ZenohTruthConfig:
    swarm_id: str = AgentSettings.swarm_id
    settings_path: str | None = None  # a Zenoh settings file (as swarm-agent --zenoh); overrides mode/endpoints
    mode: str = "peer"
    connect: tuple[str, ...] = field(default_factory=tuple)
    listen: tuple[str, ...] = field(default_factory=tuple)


def _zenoh_config(cfg: ZenohTruthConfig):
    if cfg.settings_path:
        return build_zenoh_config(load_zenoh_settings(cfg.settings_path))
    return build_zenoh_config(ZenohSettings(mode=cfg.mode, listen=cfg.listen, connect=cfg.connect))


class ZenohTruthPublisher:
    """One session, one publisher per aircraft key."""

    def __init__(self, cfg: ZenohTruthConfig) -> None:
        import zenoh

        zenoh.init_log_from_env_or("error")
        self.cfg = cfg
        self._zenoh = zenoh
        self.session = zenoh.open(_zenoh_config(cfg))
        self._pubs: dict[int, object] = {}
        log.info("truth on Zenoh: %s", truth_key(cfg.swarm_id, "<sysid>"))

    def publish(self, truth: TruthState) -> None:
        pub = self._pubs.get(truth.sysid)
        if pub is None:
            # not express: Zenoh's transmit task batches a step's samples, where express wrote
            # each to the socket in the SITL's own loop (benchmarks/bench_truth.py: 50 us a put, against 2-3)
            pub = self.session.declare_publisher(
                truth_key(self.cfg.swarm_id, truth.sysid),
                congestion_control=self._zenoh.CongestionControl.DROP, express=False)
            self._pubs[truth.sysid] = pub
        pub.put(truth.encode())

    def close(self) -> None:
        for pub in self._pubs.values():
            try:
                pub.undeclare()
            except Exception:
                pass
        self._pubs.clear()
        self.session.close()
