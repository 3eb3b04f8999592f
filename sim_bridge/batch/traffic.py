"""The scenarios' ``[[intruders]]`` in the batch simulator: flown, heard on ADS-B, avoided, tallied.

Each intruder flies its trajectory whatever the swarm does. The aircraft know it as our SITL's
ADS-B list tells the agent (``sim_bridge.sitl.adsb``): heard every ``HEARD_PERIOD_S``, its
position and velocity of that instant, predicted forward at that velocity
(``core.traffic.TrafficTable.intruders``). Intruders further than ``[traffic] altitude_band_m``
from ``[agent] altitude_m`` are not avoided and not tallied, as the agent refuses them.

Tallied per swarm, against the true positions: the closest aircraft to an intruder, the steps
with one closer than r_I (``[traffic] safe_distance_m``), and the steps with an auxiliary inside
a_I of an intruder's predicted position while in a barrier (Theorem 13.1's conclusion).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from sim_bridge.sitl.adsb import HEARD_PERIOD_S
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.config.errors import ConfigError, Violation
from swarm_agent.config.scenario import Scenario
from swarm_agent.core import intruders as rule
from swarm_agent.core.params import ControlGains
from swarm_agent.core.traffic import TrafficSettings
from swarm_agent.core.trajectories import DesiredTracks


def traffic_settings(scenario: Scenario) -> TrafficSettings:
    return TrafficSettings.from_dict(dict(scenario.sections.get("traffic", {})), f"{scenario.name} traffic")


class BatchTraffic:
    """Every swarm's intruders in one set of arrays; rows of ``group`` are the aircraft's swarms."""

    def __init__(self, scenarios: Sequence[Scenario], group: np.ndarray, gains: ControlGains, r_b_m: np.ndarray,
                 geometry, n_groups: int, heard_period_s: float = HEARD_PERIOD_S):
        settings = {traffic_settings(sc) for sc in scenarios}
        if len(settings) > 1:
            raise ConfigError([Violation("traffic", "[traffic]: every swarm flown together needs the same settings")],
                              "batch")
        self.settings = settings.pop()
        kept, owner = [], []
        for g, sc in enumerate(scenarios):
            altitude = AgentSettings.from_dict(dict(sc.sections.get("agent", {}))).altitude_m
            for intruder in sc.intruders:
                if abs(intruder.altitude_m - altitude) <= self.settings.altitude_band_m:
                    kept.append(intruder)
                    owner.append(g)
        self.count = len(kept)
        self.owner = np.asarray(owner, dtype=np.intp)  # each intruder's swarm
        self.tracks = DesiredTracks([i.trajectory for i in kept]) if kept else None
        self.heard_period_s = heard_period_s
        # every (aircraft row, intruder) of one swarm: intruders are few
        rows = [np.flatnonzero(group == g) for g in self.owner]
        self.receiver = np.concatenate(rows).astype(np.intp) if rows else np.empty(0, dtype=np.intp)
        self.intruder = np.repeat(np.arange(self.count), [len(r) for r in rows]).astype(np.intp)
        self.inner_m, self.outer_m = self.settings.radii(geometry, r_b_m)
        self.safe_distance_m = self.settings.safe_distance_for(geometry)
        self.guarantee_speed_m_s = rule.guarantee_speed_m_s(gains.kappa_alpha_m_s)
        self.min_distance_m = np.full(n_groups, np.inf)  # aircraft to intruder, true positions
        self.loss_steps = np.zeros(n_groups, dtype=np.int64)  # steps with an aircraft closer than r_I
        self.barrier_violation_steps = np.zeros(n_groups, dtype=np.int64)  # an auxiliary inside a_I of a barrier one
        self._n_groups = n_groups

    def __bool__(self) -> bool:
        return self.count > 0

    def heard(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) of each intruder as the aircraft know it at ``t_s``: heard at the
        last multiple of the period, predicted forward at the velocity heard."""
        heard_s = np.floor(t_s / self.heard_period_s + 1e-9) * self.heard_period_s
        position, velocity = self.tracks.evaluate(heard_s)
        return position + velocity * (t_s - heard_s), velocity

    def links(self, t_s: float) -> rule.IntruderLinks:
        position, velocity = self.heard(t_s)
        return rule.links(self.receiver, position[self.intruder], velocity[self.intruder],
                          np.ones(len(self.intruder), dtype=bool), self.inner_m, self.outer_m,
                          self.guarantee_speed_m_s, self.settings.lookahead_s)

    def tally(self, t_s: float, position: np.ndarray, aux: np.ndarray, links: rule.IntruderLinks) -> None:
        """This step's closest approaches, from the aircraft's true positions and their auxiliaries."""
        true_position, _ = self.tracks.evaluate(t_s)
        d = np.hypot(*(position[self.receiver] - true_position[self.intruder]).T)
        swarm = self.owner[self.intruder]
        np.minimum.at(self.min_distance_m, swarm, d)
        closer = np.zeros(self._n_groups, dtype=bool)
        closer[swarm[d < self.safe_distance_m]] = True
        self.loss_steps += closer
        aux_d = np.hypot(*(aux[self.receiver] - links.position_m).T)
        inside = np.zeros(self._n_groups, dtype=bool)
        inside[swarm[links.barrier & (aux_d <= links.inner_m)]] = True
        self.barrier_violation_steps += inside
