"""Independent swarms flown side by side in one set of arrays: the batch simulator's step.

One scenario is one swarm (``batch.simulate``); a campaign flies hundreds of encounters at
once (``sim_bridge.campaign``). Rows of different swarms never interact: the neighbour search
keeps each swarm in a plane of its own (the swarm's index is a third coordinate, further apart
than any radio range), and each swarm's radio draws from its own seed. Every row's arithmetic
is the same whichever swarms fly beside it, and the links are taken in a fixed order, so an
encounter replayed alone flies as it did in its campaign.

Each step: desired tracks -> neighbour links (k-d tree on the true positions, range R) ->
radio (loss, delay, publication period) -> controller for all rows at once -> integrate. The
vehicles follow eq. 1 over a step with the commanded turn rate held (the agent's setpoint
between its ticks), through the turn response of ``[batch]``; the controller's own states z^o,
z^alpha are integrated by forward Euler, as the agent does at its ticks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.spatial import cKDTree

from sim_bridge.batch.air import Air, heading_rate
from sim_bridge.batch.motion import advance_unicycle, lagged_arcs
from sim_bridge.batch.silence import Silence, orbit_radius_m, orbit_turn_rate
from sim_bridge.batch.traffic import BatchTraffic
from sim_bridge.output.metrics import CONFLICT_CLEAR_S
from sim_bridge.radio import DelayedNeighbourView, LinkModel, RadioParams
from swarm_agent.autopilots.arduplane import ROLL_RESPONSE_S, SETPOINT_LAPSE_S
from swarm_agent.config.errors import ConfigError, Violation, settings_from_dict
from swarm_agent.config.scenario import Scenario, initial_state
from swarm_agent.core.control import ControlOutput, advance_auxiliary, control_step
from swarm_agent.core.margins import Conditions, MarginSettings, check_margins, margins
from swarm_agent.core.params import ControlGains
from swarm_agent.core.trajectories import DesiredTracks


@dataclass(frozen=True)
class BatchModel:
    """What the batch simulator models beyond the paper (a scenario's ``[batch]`` table): how
    the aircraft follows its turn-rate command, how often it shares its state, and what the
    agent and the autopilot do when states or setpoints stop (``sim_bridge.batch.silence``). The
    defaults are the paper's for the first two (an instantaneous turn, a state shared at every
    step), the agent's and ArduPlane 4.6.3's for the rest."""

    turn_lag_s: float = 0.0  # first-order lag of the turn rate behind its command (a roll loop's)
    turn_delay_s: float = 0.0  # dead time before a command acts, rounded to whole steps
    publish_rate_hz: float = 0.0  # peer states per second; 0 = at every step
    substeps: int = 4  # integration steps per step while the turn lags
    peer_stale_after_s: float | None = None  # a peer not heard for longer is a ghost; None: [radio] max_age_s
    reposition_period_s: float = 1.0  # the loiter point follows the aircraft this often (the agent's)
    setpoint_lapse_s: float = SETPOINT_LAPSE_S + ROLL_RESPONSE_S  # the last setpoint flown on, then the loiter
    loiter_radius_m: float = 0.0  # of the loiter; never under 1.1 turn radii
    wind_speed_m_s: float = 0.0  # steady wind (``sim_bridge.batch.air``)
    wind_from_deg: float = 0.0  # the direction it blows from, clockwise from north
    wind_turbulence_m_s: float = 0.0  # SIM_WIND_TURB: the gusts' standard deviation

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], where: str = "batch") -> "BatchModel":
        return settings_from_dict(cls, raw, where)

    def check(self, where: str = "batch") -> list[Violation]:
        out = []
        for name in ("turn_lag_s", "turn_delay_s", "publish_rate_hz", "setpoint_lapse_s", "loiter_radius_m",
                     "wind_speed_m_s", "wind_turbulence_m_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value >= 0):
                out.append(Violation("non_negative", f"{where}.{name}: must be a finite number >= 0, got {value!r}"))
        if isinstance(self.wind_from_deg, bool) or not isinstance(self.wind_from_deg, (int, float)) \
                or not math.isfinite(self.wind_from_deg):
            out.append(Violation("finite", f"{where}.wind_from_deg: must be a finite number, got {self.wind_from_deg!r}"))
        for name in ("peer_stale_after_s", "reposition_period_s"):
            value = getattr(self, name)
            if value is None and name == "peer_stale_after_s":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                out.append(Violation("positive", f"{where}.{name}: must be a finite number > 0, got {value!r}"))
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            out.append(Violation("positive", f"{where}.substeps: must be an integer >= 1, got {self.substeps!r}"))
        return out

    def publish_every(self, dt_s: float) -> int:
        return 1 if self.publish_rate_hz == 0 else max(1, round(1.0 / (self.publish_rate_hz * dt_s)))


class NeighbourSearch:
    """Pairs of vehicles within range, O(N log N), with a Verlet list between k-d tree builds.

    Candidates are the pairs within ``range + skin`` at the last build. Vehicles fly at most
    ``max_speed`` each, so a pair's distance changes by at most 2 max_speed dt per step; until
    that adds up to ``skin`` no pair outside the candidates can be within range, and filtering
    the candidates by their true distance is exact. Rows of different ``group`` are never paired;
    the pairs come sorted by row, so that their order does not depend on other groups.
    """

    def __init__(self, range_m: float, max_speed_m_s: float, dt_s: float, skin_fraction: float = 0.25,
                 group: np.ndarray | None = None):
        self.range_m = range_m
        self.skin_m = skin_fraction * range_m
        self._steps_valid = max(1, int(self.skin_m / (2.0 * max_speed_m_s * dt_s)))
        self._age = self._steps_valid
        self._a = self._b = np.empty(0, dtype=np.intp)
        # each group in its own plane, further from the next than any candidate pair
        self._plane = None if group is None else 4.0 * (range_m + self.skin_m) * np.asarray(group, dtype=float)
        self.builds = 0

    def candidates(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """(i, j, steps): the candidate pairs i < j, sorted by row, and for how many steps (calls of
        ``pairs``, or ``spend``) they hold; rebuilt from ``position`` first if they have run out."""
        if self._age >= self._steps_valid:
            points = position if self._plane is None else np.column_stack((position, self._plane))
            candidates = cKDTree(points).query_pairs(self.range_m + self.skin_m, output_type="ndarray")
            order = np.lexsort((candidates[:, 1], candidates[:, 0]))
            self._a, self._b = candidates[order, 0].copy(), candidates[order, 1].copy()
            self._age = 0
            self.builds += 1
        return self._a, self._b, self._steps_valid - self._age

    def steps_to_hold(self) -> int:
        """For how many steps ``candidates`` will hold, rebuilt or not."""
        return self._steps_valid - self._age if self._age < self._steps_valid else self._steps_valid

    def spend(self, steps: int) -> None:
        """``steps`` steps flown on the candidates (by the compiled kernel)."""
        self._age += steps

    def pairs(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(i, j, squared distance) for every pair i < j within range."""
        self.candidates(position)
        self.spend(1)
        dx = position[self._a, 0] - position[self._b, 0]
        dy = position[self._a, 1] - position[self._b, 1]
        d2 = dx * dx + dy * dy
        near = d2 <= self.range_m * self.range_m
        return self._a[near], self._b[near], d2[near]


def neighbour_links(position: np.ndarray, range_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Directed links (receiver, sender) for every pair within range: O(N log N)."""
    pairs = cKDTree(position).query_pairs(range_m, output_type="ndarray")
    return _directed(pairs[:, 0], pairs[:, 1])


def _directed(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate((a, b)), np.concatenate((b, a))


class SwarmTally:
    """Step-exact safety and liveness figures of each swarm, over every step (not only samples).

    Only pairs within communication range are looked at: a pair closer than r or auxiliaries
    closer than r_alpha is always within range, since r_alpha + 2 max r_B = r + 4 max r_B < R.
    """

    def __init__(self, group: np.ndarray, n_groups: int, r_m: float, r_alpha_m: float, r_b_m: np.ndarray,
                 dt_s: float):
        self.group, self.r_m, self.r_alpha_m, self.r_b_m, self.dt_s = group, r_m, r_alpha_m, r_b_m, dt_s
        self.first_row = np.searchsorted(group, np.arange(n_groups))  # rows are contiguous by swarm
        self.min_vehicle_m = np.full(n_groups, np.inf)
        self.min_vehicle_t_s = np.zeros(n_groups)
        self.min_aux_m = np.full(n_groups, np.inf)
        self.separation_violations = np.zeros(n_groups, dtype=np.int64)  # steps with a pair closer than r
        self.aux_violations = np.zeros(n_groups, dtype=np.int64)  # steps with auxiliaries closer than r^alpha
        n = len(group)
        self.max_aux_offset_m = np.zeros(n)  # |z - z^alpha|, per aircraft
        self.peak_tracking_error_m = np.zeros(n)  # |z - z^d|
        self.last_off_track_s = np.full(n, -np.inf)  # last time |z - z^d| > r_B
        self.last_avoiding_s = np.full(n_groups, -np.inf)  # last time any of its tracking laws avoided
        self.conflicts = np.zeros(n_groups, dtype=np.int64)  # stretches of avoiding, CONFLICT_CLEAR_S apart
        self.conflict_since_s = np.full(n_groups, -np.inf)  # when the latest of them began
        self.tracks_close_s = np.full(n_groups, -np.inf)  # last time two desired points were within h^alpha

    def update(self, t_s: float, position, aux, desired, a, b, vehicle_d2, silent=None) -> None:
        """``silent``: rows whose agent is silent; their aircraft count for separation only."""
        offset = np.hypot(position[:, 0] - aux[:, 0], position[:, 1] - aux[:, 1])
        error = np.hypot(position[:, 0] - desired[:, 0], position[:, 1] - desired[:, 1])
        if silent is not None:
            offset[silent] = error[silent] = 0.0
        np.maximum(self.max_aux_offset_m, offset, out=self.max_aux_offset_m)
        np.maximum(self.peak_tracking_error_m, error, out=self.peak_tracking_error_m)
        self.last_off_track_s[error > self.r_b_m] = t_s
        if a.size == 0:
            return
        ga = self.group[a]
        starts = np.concatenate(([0], np.flatnonzero(np.diff(ga)) + 1))  # pairs come sorted by row
        groups = ga[starts]
        nearest = np.sqrt(np.minimum.reduceat(vehicle_d2, starts))
        dx = aux[a, 0] - aux[b, 0]
        dy = aux[a, 1] - aux[b, 1]
        aux_d2 = dx * dx + dy * dy
        if silent is not None:
            aux_d2[silent[a] | silent[b]] = np.inf  # a silent agent's auxiliary is no longer flown
        nearest_aux = np.sqrt(np.minimum.reduceat(aux_d2, starts))
        closer = nearest < self.min_vehicle_m[groups]
        self.min_vehicle_m[groups[closer]] = nearest[closer]
        self.min_vehicle_t_s[groups[closer]] = t_s
        self.min_aux_m[groups] = np.minimum(self.min_aux_m[groups], nearest_aux)
        self.separation_violations[groups] += nearest < self.r_m
        self.aux_violations[groups] += nearest_aux < self.r_alpha_m

    def avoided(self, t_s: float, avoiding: np.ndarray) -> None:
        """Rows ``avoiding`` avoided at ``t_s``. Their swarm's conflict goes on unless its last
        step clear of avoiding began ``CONFLICT_CLEAR_S`` ago: as ``metrics.conflict_intervals``."""
        g = np.unique(self.group[avoiding])
        new = g[t_s - self.dt_s - self.last_avoiding_s[g] >= CONFLICT_CLEAR_S]
        self.conflicts[new] += 1
        self.conflict_since_s[new] = t_s
        self.last_avoiding_s[g] = t_s

    def open_conflict_s(self, end_s: float) -> np.ndarray:
        """How long each swarm's conflict had been open at ``end_s``, its last step; NaN where
        none was: where it last avoided before ``CONFLICT_CLEAR_S`` of clear steps."""
        is_open = end_s - self.dt_s - self.last_avoiding_s < CONFLICT_CLEAR_S
        return np.where(is_open, end_s - self.conflict_since_s, np.nan)

    def tracks_close(self, t_s: float, a: np.ndarray) -> None:
        """Rows ``a`` have a desired point within h^alpha of another's: their swarm's tracks conflict."""
        self.tracks_close_s[self.group[a]] = t_s

    def per_swarm_max(self, per_row: np.ndarray) -> np.ndarray:
        return np.maximum.reduceat(per_row, self.first_row)


class Swarms:
    """The scenarios' aircraft in one set of arrays. ``control`` computes a step's commands at
    its time, ``advance`` flies them for one step. Every scenario must share the geometry and
    laws (a campaign's encounters do); ``radios`` may differ only in their seed.

    With ``margin.apply`` the controller flies with the radii inflated for this step, turn
    response and radio (``core.margins``); an aircraft's distance to its auxiliary is then judged
    against the inflated r_B' (``r_b_bound_m``) and the auxiliaries against what separation then
    needs, r + 2 max r_B'. Tracking is judged against r_B either way.

    ``fly`` flies many steps at once, on the compiled kernel (``sim_bridge.batch.kernel``) where it
    covers the model and ``compiled`` is set, with the same results."""

    def __init__(self, scenarios: Sequence[Scenario], radios: Sequence[RadioParams], dt_s: float,
                 model: BatchModel = BatchModel(), margin: MarginSettings = MarginSettings(),
                 compiled: bool = True):
        first = scenarios[0]
        for sc in scenarios[1:]:
            if sc.geometry != first.geometry or sc.law != first.law or sc.heading_law != first.heading_law:
                raise ValueError(f"scenario {sc.name!r}: every swarm flown together needs the same geometry and laws")
        radio = radios[0]
        if any(_without_seed(r) != _without_seed(radio) for r in radios):
            raise ValueError("every swarm flown together needs the same radio but for its seed")
        self.geometry, self.law, self.dt_s, self.model = first.geometry, first.law, dt_s, model
        self.heading_law = first.heading_law
        vehicles = [v for sc in scenarios for v in sc.vehicles]
        sizes = [len(sc.vehicles) for sc in scenarios]
        self.group = np.repeat(np.arange(len(scenarios)), sizes)
        self.gains = ControlGains.of([v.params for v in vehicles])
        self.tracks = DesiredTracks([v.trajectory for v in vehicles])
        states = [initial_state(sc) for sc in scenarios]
        self.position = np.concatenate([s.position_m for s in states])
        self.heading = np.concatenate([s.heading_rad for s in states])
        self.aux = np.concatenate([s.aux_position_m for s in states])
        self.target = np.concatenate([s.target_m for s in states])
        self.turn_rate = np.zeros(len(vehicles))  # flown, behind the command when the turn lags
        self.silent_after_s = np.concatenate([_silent_after_s(sc) for sc in scenarios])
        self.may_fall_silent = bool(np.isfinite(self.silent_after_s).any())
        self.silent = np.zeros(len(vehicles), dtype=bool)  # agent silent: no states, no setpoints
        self._silent_since_s = np.full(len(vehicles), np.inf)
        self._last_command = np.zeros(len(vehicles))
        self.loiter_point = self.position.copy()  # the GUIDED target point the agent keeps under its aircraft
        self._reposition_every = max(1, round(model.reposition_period_s / dt_s))
        self._delay_steps = round(model.turn_delay_s / dt_s)
        # the commands of the last delay steps, step k's in row k % delay; zero before the first
        self.commands_in_flight = np.zeros((self._delay_steps, len(vehicles)))
        ids = np.array([v.id for v in vehicles], dtype=np.int64)
        seeds = np.repeat([r.seed for r in radios], sizes)
        self.view = None
        if not radio.ideal or model.publish_every(dt_s) > 1 or self.may_fall_silent:
            self.view = DelayedNeighbourView(LinkModel(radio), len(vehicles), dt_s, ids, seeds,
                                             model.publish_every(dt_s), ghost_after_s=_ghost_after_s(model, radio, dt_s))
        self.air = None
        if model.wind_speed_m_s or model.wind_turbulence_m_s:
            self.air = Air(model.wind_speed_m_s, model.wind_from_deg, model.wind_turbulence_m_s, dt_s, ids, seeds)
        self.comm_range_m = first.geometry.comm_range_m if radio.range_m is None else radio.range_m
        self.search = NeighbourSearch(self.comm_range_m, float(self.gains.speed_m_s.max()), dt_s, group=self.group)
        # desired points closer than h^alpha: tracks eq. 23 cannot keep both aircraft on (docs/controller.md section 11)
        self.track_search = NeighbourSearch(self.geometry.h_alpha_m, float(self.gains.speed_m_s.max()), dt_s,
                                            group=self.group)
        r_b_bound, aux_bound = self.gains.r_b_m, first.geometry.r_alpha_m
        if margin.apply:
            found = margins(first.geometry, self.gains, batch_conditions(dt_s, model, radio, margin), self.heading_law)
            problems = check_margins(found)
            if problems:
                raise ConfigError(problems, f"scenario {first.name!r} margins")
            self.geometry = found.geometry
            r_b_bound = np.array(found.r_b_m)
            aux_bound = first.geometry.safe_distance_m + 2.0 * float(r_b_bound.max())
        self.r_b_bound_m = r_b_bound  # what an aircraft's distance to its auxiliary is judged against
        self.tally = SwarmTally(self.group, len(scenarios), first.geometry.safe_distance_m, aux_bound, self.gains.r_b_m,
                                 dt_s)
        # [[intruders]]: avoided as the agent avoids ADS-B traffic (docs/controller.md section 13)
        self.traffic = BatchTraffic(scenarios, self.group, self.gains, r_b_bound, first.geometry, len(scenarios))
        self.step_index = 0
        self.compiled = compiled

    @property
    def t_s(self) -> float:
        return self.step_index * self.dt_s

    def control(self) -> tuple[np.ndarray, ControlOutput]:
        """This step's desired positions and controller output, tallied."""
        t = self.t_s
        if self.may_fall_silent:
            self._fall_silent(t)
        if self.view is not None and self.step_index % self._reposition_every == 0:  # only peers read it
            self.loiter_point[~self.silent] = self.position[~self.silent]
        desired, desired_dot = self.tracks.evaluate(t)
        a, b, d2 = self.search.pairs(self.position)
        self.tally.update(t, self.position, self.aux, desired, a, b, d2, self.silent if self.silent.any() else None)
        self.tally.tracks_close(t, self.track_search.pairs(desired)[0])
        receiver, sender = _directed(a, b)
        if self.view is None:
            heard_aux = self.aux[sender]
        else:
            self.view.publish(self.step_index, self.aux, self.loiter_point)
            mask, heard_aux, _, _ = self.view.heard(self.step_index, receiver, sender)
            receiver = receiver[mask]
        course, ground_speed = self.heading, None
        if self.air is not None:
            self.air.blow(self.step_index)
            course, ground_speed = self.air.course(self.heading, self.gains.speed_m_s)
        self._course, self._ground_speed = course, ground_speed
        intruders = None
        if self.traffic:
            intruders = self.traffic.links(t)
            self.traffic.tally(t, self.position, self.aux, intruders)
        out = control_step(self.position, course, self.target, self.aux, desired, desired_dot,
                           receiver, heard_aux, self.gains, self.geometry, self.law, ground_speed, self.heading_law,
                           intruders)
        self.tally.avoided(t, out.avoiding & ~self.silent)
        return desired, out

    def _fall_silent(self, t_s: float) -> None:
        newly = ~self.silent & (t_s >= self.silent_after_s)
        if newly.any():
            self.silent |= newly
            self._silent_since_s[newly] = t_s
            self.view.silence(np.flatnonzero(newly), self.step_index - 1)

    def _silent_turn_rate(self, command: np.ndarray) -> np.ndarray:
        """The last setpoint until it lapses, then the orbit of the loiter point (``silence``)."""
        rows = self.silent
        lapsed = rows & (self.t_s - self._silent_since_s >= self.model.setpoint_lapse_s)
        command = np.where(rows & ~lapsed, self._last_command, command)
        if lapsed.any():
            g = self.gains
            radius = orbit_radius_m(self.model.loiter_radius_m, g.speed_m_s[lapsed], g.turn_rate_limit_rad_s[lapsed])
            position, centre = self.position[lapsed], self.loiter_point[lapsed]
            command[lapsed] = orbit_turn_rate(position[:, 0], position[:, 1], self._course[lapsed], centre[:, 0],
                                              centre[:, 1], radius, g.speed_m_s[lapsed], g.turn_rate_limit_rad_s[lapsed])
        return command

    def advance(self, out: ControlOutput) -> None:
        """Fly one step on ``out``'s turn rates (held over the step) and move the auxiliaries;
        in wind (``sim_bridge.batch.air``) the turn rate asked is the course's, and the air carries
        the aircraft along."""
        target, aux = advance_auxiliary(self.target, self.aux, out, self.dt_s)
        command = out.turn_rate_rad_s
        if self.silent.any():  # a silent agent's auxiliary system stops; its aircraft flies on alone
            target[self.silent], aux[self.silent] = self.target[self.silent], self.aux[self.silent]
            command = self._silent_turn_rate(command)
        if self.may_fall_silent:
            self._last_command = np.where(self.silent, self._last_command, out.turn_rate_rad_s)
        self.target, self.aux = target, aux
        speed = self.gains.speed_m_s
        if self.air is not None:  # a course rate asked, a heading rate flown
            command = heading_rate(command, self._course, self._ground_speed, self.heading, speed,
                                   self.gains.turn_rate_limit_rad_s)
        if self._delay_steps:
            slot = self.step_index % self._delay_steps
            command, self.commands_in_flight[slot] = self.commands_in_flight[slot].copy(), command
        if self.model.turn_lag_s == 0.0:
            self.turn_rate = command
            self.position, self.heading = advance_unicycle(self.position, self.heading, speed, command, self.dt_s)
            self._drift(self.dt_s)
        else:
            x, y, self.heading, self.turn_rate = lagged_arcs(
                self.position[:, 0], self.position[:, 1], self.heading, self.turn_rate, command, speed,
                self.dt_s, self.model.turn_lag_s, self.model.substeps)
            self.position = np.column_stack((x, y))
            self._drift(self.dt_s)
        self.step_index += 1

    def _drift(self, dt_s: float) -> None:
        if self.air is not None:
            self.position += self.air.drift_m_s * dt_s


    def fly(self, steps: int, sample_every: int = 0, on_sample=None) -> None:
        """``control`` then ``advance``, ``steps`` times; at the steps that are multiples of
        ``sample_every``, ``on_sample(t, position, heading, aux, desired, turn_rate)`` after control."""
        if self.compiled:
            from sim_bridge.batch import kernel

            if kernel.covers(self):
                kernel.fly(self, steps, sample_every, on_sample)
                return
        for _ in range(steps):
            desired, out = self.control()
            if on_sample is not None and sample_every and self.step_index % sample_every == 0:
                on_sample(self.t_s, self.position, self.heading, self.aux, desired, out.turn_rate_rad_s)
            self.advance(out)


def batch_conditions(dt_s: float, model: BatchModel, radio: RadioParams, margin: MarginSettings) -> Conditions:
    """What a batch run at ``dt_s`` adds to the paper's model (``core.margins``)."""
    every = model.publish_every(dt_s)
    age = 0.0  # an ideal radio at every step: the neighbours' auxiliaries of this very step
    if not radio.ideal or every > 1:
        lost = margin if radio.loss_probability > 0 else replace(margin, lost_states=0)
        age = lost.peer_age_s(every * dt_s, radio.latency_s + radio.jitter_s, radio.max_age_s)
    return Conditions(dt_s, model.turn_lag_s, model.turn_delay_s, age)


def _ghost_after_s(model: BatchModel, radio: RadioParams, dt_s: float) -> float:
    """How old a peer's newest state may be before it is a ghost: ``[batch] peer_stale_after_s``,
    which must exceed what a live peer's state ages to between two states, or the radio's
    ``max_age_s``, the oldest state it keeps."""
    if model.peer_stale_after_s is None:
        return radio.max_age_s
    between = model.publish_every(dt_s) * dt_s + radio.latency_s + radio.jitter_s
    if model.peer_stale_after_s <= between:
        raise ConfigError([Violation("peer_stale_after", (
            f"batch.peer_stale_after_s = {model.peer_stale_after_s:g} s: must exceed the publication period plus the "
            f"radio's latency and jitter, {between:g} s, or every peer turns into a ghost between its states"))],
            "[batch]")
    return model.peer_stale_after_s


def _silent_after_s(scenario: Scenario) -> np.ndarray:
    """When each vehicle's agent falls silent (``[silence]``); inf: never."""
    silence = Silence.from_dict(dict(scenario.sections.get("silence", {})), f"{scenario.name} silence")
    unknown = set(silence.ids) - set(scenario.ids)
    if unknown:
        raise ConfigError([Violation("ids", f"silence.ids: no vehicle {sorted(unknown)} in the scenario")],
                          f"scenario {scenario.name!r}")
    return np.array([silence.after_s if v.id in silence.ids else np.inf for v in scenario.vehicles])


def _without_seed(radio: RadioParams) -> RadioParams:
    return replace(radio, seed=0)
