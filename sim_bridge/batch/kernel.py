"""The batch simulator's compiled engine: many steps of ``Swarms`` in one numba call.

Nothing of the paper's controller is restated here. numba compiles the row-wise laws of
``swarm_agent.core.control`` (``auxiliary_velocities``: eqs. 9/23 and 12-13; ``turn_rate``:
eqs. 14-17; ``euler_step``), the flight of ``sim_bridge.batch.motion`` (``unicycle_arc``: eq. 1;
``lagged_arcs``), the air's ``sim_bridge.batch.air``, the silent aircraft's orbit of
``sim_bridge.batch.silence`` and the radio's hash of ``sim_bridge.radio``: the very functions the
agent and the NumPy engine call on arrays, which the kernel calls row by row on floats. What the
kernel adds is what the NumPy engine does with array calls around them: the candidate pairs
filtered to range, the neighbour view's choice of the newest state each link has heard
(``DelayedNeighbourView``, ghosts included), the links' sums c_i (eq. 5), the dead time's
commands in flight, the step-exact tally of ``SwarmTally`` and the samples. It flies every model
the NumPy engine does but intruders (``covers``).

``control_rows`` is the same laws for rows that each heard links of their own rather than a
swarm's arrays: the controller of the agents a swarm run hosts (``sim_bridge.batch.compiled_control``).

Python keeps what changes seldom: the desired tracks are evaluated for a run of steps at once,
and the k-d tree candidates (``NeighbourSearch``) are rebuilt between runs, each run ending
where a candidate list runs out. The results are the NumPy engine's, step by step, bit for bit
where NumPy calls libm as numba does (tests/sim_bridge/batch/test_kernel.py).

numba's cache (``cache=True``) checks only the source file of the function it compiled, not
those of the functions compiled into it; the cache is therefore kept in a directory named after
the sources of all of them, so that an edit to the controller is never flown stale. Compiling
takes tens of seconds, once: every later run loads the kernel from the cache, and
``compilation_reported`` tells a run's progress when it is compiled instead.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import sys
from pathlib import Path

import numba
import numpy as np
from numba.core import event
from numba.extending import overload, register_jitable

from sim_bridge import radio as radio_model
from sim_bridge.batch import air as air_model
from sim_bridge.batch import motion
from sim_bridge.batch import silence as silence_model
from sim_bridge.batch.silence import orbit_radius_m
from sim_bridge.output.metrics import CONFLICT_CLEAR_S
from sim_bridge.sitl.model import ModelParams
from swarm_agent.core import control, frames

_COMPILED_IN = (
    control._clamped_d2, control._normalise, control._shape, control._standoff_offset,
    control.avoidance_gradient_coeff, control.avoidance_of_squared,
    control.tracking_candidate, control.rotated_tracking, control.faded_tracking,
    control.auxiliary_velocities, control.turn_rate, control.euler_step,
    motion.unicycle_arc, motion.lagged_arcs, motion.half_turn_series,
    radio_model._splitmix64, radio_model.hashed_key_uniform, radio_model.link_key, radio_model.link_uniform,
    air_model.gust, air_model.course_over_ground, air_model.heading_rate, silence_model.orbit_turn_rate,
)
for _function in _COMPILED_IN:
    register_jitable(error_model="numpy")(_function)


@overload(frames.wrapped_pi, jit_options={"error_model": "numpy"})
def _wrapped_pi_compiled(angle_rad):
    """``frames.wrapped_pi`` on a float, its fmod taken only where it changes something: within
    (-2 pi, 2 pi) fmod returns its argument itself, exactly, and numba calls a helper for it."""
    def wrapped_pi(angle_rad):
        remainder = math.pi - angle_rad
        if not -frames.TWO_PI < remainder < frames.TWO_PI:
            remainder = np.fmod(remainder, frames.TWO_PI)
        return math.pi - (remainder + frames.TWO_PI * (remainder < 0.0))
    return wrapped_pi


@overload(motion.half_turn_cos_sinc, jit_options={"error_model": "numpy"})
def _half_turn_cos_sinc_compiled(t):
    """``motion.half_turn_cos_sinc`` on a float: the series or libm, whichever its range picks."""
    def half_turn_cos_sinc(t):
        if abs(t) <= motion.SERIES_HALF_TURN_RAD:
            return motion.half_turn_series(t)
        return np.cos(t), np.sin(t) / t
    return half_turn_cos_sinc


_GUST_1, _GUST_2, _GUST_3 = air_model.GUST_STREAMS
_STEPS_PER_CALL_TIMES_ROWS = 1 << 16  # the desired tracks of one call: 2 MB, mostly within a core's cache
# Swarms with at most this many pairs per aircraft take every pair within a swarm as the
# candidates, at every step: cheaper than rebuilding k-d tree candidates, and the same pairs
# within range in the same order.
_EVERY_PAIR_PER_ROW = 8


def _sources_digest() -> str:
    digest = hashlib.sha256()
    for module in (frames, control, motion, radio_model, air_model, silence_model, sys.modules[__name__]):
        digest.update(Path(module.__file__).read_bytes())
    return digest.hexdigest()[:16]


@contextlib.contextmanager
def _cache_named_after_sources():
    base = numba.config.CACHE_DIR or str(Path(__file__).parent / "__pycache__")
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = os.path.join(base, f"kernel-{_sources_digest()}")
    try:
        yield
    finally:
        numba.config.CACHE_DIR = previous


@contextlib.contextmanager
def compilation_reported(started, finished):
    """Within it, ``started()`` when numba begins to compile the kernel (for a new set of
    argument types: the first run with an empty cache) and ``finished()`` once it has; nothing
    when it loads the kernel from its cache."""
    with event.install_listener("numba:compile", _Compilation(started, finished)):
        yield


class _Compilation(event.Listener):
    """numba's compile events of the kernel itself (not of the functions compiled into it)."""

    def __init__(self, started, finished):
        self._started, self._finished = started, finished

    def on_start(self, ev) -> None:
        if ev.data["dispatcher"] is _fly_run:
            self._started()

    def on_end(self, ev) -> None:
        if ev.data["dispatcher"] is _fly_run:
            self._finished()


# --- Python side: runs of steps ----------------------------------------------------------


def covers(swarms) -> bool:
    """Whether the kernel flies this model: everything but intruders, which the NumPy engine flies."""
    return not swarms.traffic


def fly(swarms, steps: int, sample_every: int = 0, on_sample=None) -> None:
    """``Swarms.fly`` on the kernel: runs of steps, each as long as its candidate pairs hold."""
    n = len(swarms.position)
    state = tuple(np.array(x, dtype=float) for x in
                  (swarms.position, swarms.heading, swarms.aux, swarms.target, swarms.turn_rate))
    every_pair = _every_pair_if_few(swarms.tally.first_row, n)
    world = (_radio(swarms), _silence(swarms), _air(swarms), (swarms._delay_steps, swarms.commands_in_flight))
    end = swarms.step_index + steps
    while swarms.step_index < end:
        first = swarms.step_index
        run = min(end - first, max(1, _STEPS_PER_CALL_TIMES_ROWS // n))
        run, pairs, track_pairs, desired, desired_dot = _run_inputs(swarms, state[0], run, every_pair)
        samples = _sample_buffers(first, run, sample_every, n)
        _fly_run(first, run, swarms.dt_s, desired, desired_dot, state, _gains(swarms), _radii(swarms),
                 swarms.law, swarms.heading_law == "standoff",
                 (float(swarms.model.turn_lag_s), int(swarms.model.substeps)), world, pairs, track_pairs,
                 swarms.group, _tally(swarms.tally), sample_every, samples)
        swarms.search.spend(run)
        swarms.track_search.spend(run)
        swarms.step_index += run
        if on_sample is not None:
            for sample in zip(*samples):
                on_sample(*sample)
    swarms.position, swarms.heading, swarms.aux, swarms.target, swarms.turn_rate = state
    if swarms.view is not None:
        counts = world[0][-1]
        swarms.view.stale_links += int(counts[0])
        swarms.view.heard_links += int(counts[1])
        swarms.view.ghost_links += int(counts[2])


def _radio(swarms):
    """The neighbour view (``radio.DelayedNeighbourView``) as arrays the kernel reads and writes in
    place, and a count of its stale, heard and ghost link-steps; an empty one for the ideal radio."""
    view = swarms.view
    if view is None:
        return (False, np.zeros((1, 1, 2)), np.zeros((1, 1, 2)), np.zeros((1, 2)), np.zeros(1, dtype=np.int64),
                np.zeros(1, dtype=np.uint64), np.zeros(1, dtype=np.uint64), 1, 1, 0, 0.0, 0.0, 0.0, 0.0,
                np.zeros(3, dtype=np.int64))
    link = view.link.params
    return (True, view._history, view._loiter, view._last_loiter, view._last_seq, view.ids.astype(np.uint64),
            view.seeds & np.uint64(0xFFFFFFFF), int(view.publish_every), int(view.depth),
            int(link.latency_s // view.dt_s), float(link.loss_probability), float(link.latency_s),
            float(link.jitter_s), float(view.ghost_after_s), np.zeros(3, dtype=np.int64))


def _silence(swarms):
    """The agents falling silent (``Swarms._fall_silent``, ``_silent_turn_rate``), in place."""
    g = swarms.gains
    radius = orbit_radius_m(swarms.model.loiter_radius_m, g.speed_m_s, g.turn_rate_limit_rad_s)
    return (swarms.may_fall_silent, swarms.silent, swarms._silent_since_s, swarms.silent_after_s,
            swarms._last_command, swarms.loiter_point, int(swarms._reposition_every),
            float(swarms.model.setpoint_lapse_s), np.asarray(radius, dtype=float),
            float(ModelParams.orbit_gain), float(ModelParams.heading_gain_per_s))


def _air(swarms):
    """The wind and gusts (``air.Air``): its gust state in place; still air when there is none."""
    air = swarms.air
    n = len(swarms.position)
    if air is None:
        return (False, 0.0, 0.0, 0.0, 0.0, np.zeros(n), np.zeros((n, 2)), np.zeros(n, dtype=np.uint64),
                np.zeros(n, dtype=np.uint64))
    return (True, float(air.wind_en_m_s[0]), float(air.wind_en_m_s[1]), float(air.turbulence_m_s), float(air.keep),
            air.gust_speed_m_s, air.gust_en_m_s, air.ids, air.seed_bases)


def _run_inputs(swarms, position, run, every_pair):
    """(run, aircraft pairs, desired-point pairs, z^d, z^d-dot) for a run of at most ``run`` steps
    from now: on every pair of a swarm if given, on the k-d tree candidates while they hold otherwise."""
    first = swarms.step_index
    if every_pair is None:
        a, b, fresh = swarms.search.candidates(position)
        run = min(run, fresh, swarms.track_search.steps_to_hold())
    desired, desired_dot = swarms.tracks.evaluate(np.arange(first, first + run) * swarms.dt_s)
    if every_pair is not None:
        return run, every_pair, every_pair, desired, desired_dot
    return run, (a, b), swarms.track_search.candidates(desired[0])[:2], desired, desired_dot


def _every_pair_if_few(first_row: np.ndarray, n: int):
    """Every pair i < j of rows of one swarm, sorted by row (as ``NeighbourSearch`` gives them), if
    there are at most ``_EVERY_PAIR_PER_ROW`` per row; None otherwise."""
    sizes = np.diff(np.append(first_row, n))
    if int((sizes * (sizes - 1) // 2).sum()) > _EVERY_PAIR_PER_ROW * n:
        return None
    pairs = [np.triu_indices(size, 1) for size in sizes]
    return (np.concatenate([i + start for start, (i, _) in zip(first_row, pairs)]).astype(np.intp),
            np.concatenate([j + start for start, (_, j) in zip(first_row, pairs)]).astype(np.intp))


def _gains(swarms):
    g = swarms.gains
    return (g.speed_m_s, g.turn_rate_limit_rad_s, g.desired_speed_m_s, g.r_phi_m, g.kappa_o_m_s,
            g.kappa_alpha_m_s, g.k_heading_rad_s, g.gamma_m_s)


def _radii(swarms):
    geo = swarms.geometry
    return (float(swarms.search.range_m), float(swarms.track_search.range_m), float(geo.r_alpha_m),
            float(geo.h_alpha_m), float(geo.R_alpha_m), float(geo.sigma), float(control.sigma_h(geo)),
            control.other_way_gradient(geo))


def _tally(tally):
    return (tally.min_vehicle_m, tally.min_vehicle_t_s, tally.min_aux_m, tally.separation_violations,
            tally.aux_violations, tally.max_aux_offset_m, tally.peak_tracking_error_m, tally.last_off_track_s,
            tally.last_avoiding_s, tally.tracks_close_s, float(tally.r_m), float(tally.r_alpha_m),
            np.asarray(tally.r_b_m, dtype=float), tally.conflicts, tally.conflict_since_s, CONFLICT_CLEAR_S)


def _sample_buffers(first: int, run: int, sample_every: int, n: int):
    """(t, position, heading, aux, desired, turn rate) for the run's steps that are sampled."""
    count = 0 if sample_every == 0 else len(range(-first % sample_every, run, sample_every))
    return (np.empty(count), np.empty((count, n, 2)), np.empty((count, n)), np.empty((count, n, 2)),
            np.empty((count, n, 2)), np.empty((count, n)))


# --- Compiled side: one run --------------------------------------------------------------


@numba.njit(error_model="numpy", inline="always")
def _near_pairs(position, a, b, range_m, near_a, near_b, near_d2, near_k):
    """The candidates within range, in their order (``NeighbourSearch.pairs``), and the index of
    each among the candidates; their count."""
    m = 0
    limit = range_m * range_m
    for k in range(len(a)):
        dx = position[a[k], 0] - position[b[k], 0]
        dy = position[a[k], 1] - position[b[k], 1]
        d2 = dx * dx + dy * dy
        if d2 <= limit:
            near_a[m], near_b[m], near_d2[m], near_k[m] = a[k], b[k], d2, k
            m += 1
    return m


# x*x + y*y this far below b*b: hypot(x, y) < b whatever the rounding of either (each is within
# a few 1e-16 of the exact value), so the tally needs no hypot to know that it changes nothing
_SURELY_BELOW = 1.0 - 1e-12


@numba.njit(error_model="numpy", inline="always")
def _tally_rows(t_s, position, aux, desired, silent, tally):
    """``SwarmTally.update``, per aircraft: |z - z^alpha| and |z - z^d|, of the agents not silent;
    each hypot taken only where it may raise a maximum or pass r_B (``_SURELY_BELOW``), the same
    figures as taking it at every step."""
    max_aux_offset, peak_error, last_off_track, r_b = tally[5], tally[6], tally[7], tally[12]
    for i in range(len(position)):
        if silent[i]:
            continue
        dx, dy = position[i, 0] - aux[i, 0], position[i, 1] - aux[i, 1]
        if not (dx * dx + dy * dy < max_aux_offset[i] * max_aux_offset[i] * _SURELY_BELOW):
            max_aux_offset[i] = np.maximum(max_aux_offset[i], np.hypot(dx, dy))
        ex, ey = position[i, 0] - desired[i, 0], position[i, 1] - desired[i, 1]
        bound = min(peak_error[i], r_b[i])
        if not (ex * ex + ey * ey < bound * bound * _SURELY_BELOW):
            error = np.hypot(ex, ey)
            peak_error[i] = np.maximum(peak_error[i], error)
            if error > r_b[i]:
                last_off_track[i] = t_s


@numba.njit(error_model="numpy", inline="always")
def _tally_swarm(t_s, g, nearest_d2, nearest_aux_d2, min_vehicle, min_vehicle_t, min_aux, separation,
                 aux_violations, r_m, r_alpha_m):
    """``SwarmTally.update``, per swarm: its closest pair of aircraft and of auxiliaries this step."""
    nearest = np.sqrt(nearest_d2)
    nearest_aux = np.sqrt(nearest_aux_d2)
    if nearest < min_vehicle[g]:
        min_vehicle[g] = nearest
        min_vehicle_t[g] = t_s
    min_aux[g] = np.minimum(min_aux[g], nearest_aux)
    separation[g] += nearest < r_m
    aux_violations[g] += nearest_aux < r_alpha_m


@numba.njit(error_model="numpy", inline="always")
def _tally_pairs(t_s, aux, silent, group, near_a, near_b, near_d2, m, tally):
    """``SwarmTally.update`` over the pairs within range, which come sorted by row, so by swarm; a
    silent agent's auxiliary is no longer flown and counts for nothing. (No tuple of arrays is
    indexed inside a loop here or below: each would cost an atomic reference count.)"""
    min_vehicle, min_vehicle_t, min_aux, separation, aux_violations = tally[0], tally[1], tally[2], tally[3], tally[4]
    r_m, r_alpha_m = tally[10], tally[11]
    k = 0
    while k < m:
        g = group[near_a[k]]
        nearest_d2 = np.inf
        nearest_aux_d2 = np.inf
        while k < m and group[near_a[k]] == g:
            nearest_d2 = min(nearest_d2, near_d2[k])
            if not (silent[near_a[k]] or silent[near_b[k]]):
                dx = aux[near_a[k], 0] - aux[near_b[k], 0]
                dy = aux[near_a[k], 1] - aux[near_b[k], 1]
                nearest_aux_d2 = min(nearest_aux_d2, dx * dx + dy * dy)
            k += 1
        _tally_swarm(t_s, g, nearest_d2, nearest_aux_d2, min_vehicle, min_vehicle_t, min_aux, separation,
                     aux_violations, r_m, r_alpha_m)


@numba.njit(error_model="numpy", inline="always")
def _tracks_close(t_s, desired, ta, tb, range_m, group, tracks_close_s):
    """``SwarmTally.tracks_close``: a swarm's desired points within h^alpha of each other."""
    limit = range_m * range_m
    for k in range(len(ta)):
        dx = desired[ta[k], 0] - desired[tb[k], 0]
        dy = desired[ta[k], 1] - desired[tb[k], 1]
        if dx * dx + dy * dy <= limit:
            tracks_close_s[group[ta[k]]] = t_s


# --- The world beyond the paper's: silence, the radio, the air ----------------------------


@numba.njit(error_model="numpy", inline="always")
def _fall_silent(step, t_s, silence, radio):
    """``Swarms._fall_silent``: agents whose time has come send nothing after the step before."""
    silent, since, after, last_seq = silence[1], silence[2], silence[3], radio[4]
    for i in range(len(silent)):
        if not silent[i] and t_s >= after[i]:
            silent[i] = True
            since[i] = t_s
            last_seq[i] = min(last_seq[i], step - 1)


@numba.njit(error_model="numpy", inline="always")
def _reposition(position, silent, loiter_point):
    """The loiter point each agent not silent keeps under its aircraft (``Swarms.control``)."""
    for i in range(len(position)):
        if not silent[i]:
            loiter_point[i, 0], loiter_point[i, 1] = position[i, 0], position[i, 1]


@numba.njit(error_model="numpy", inline="always")
def _publish(step, aux, loiter_point, radio):
    """``DelayedNeighbourView.publish``: every agent's state of a publication step, and the loiter
    point last published by each agent not yet silent."""
    history, loiter, last_loiter, last_seq, every, depth = radio[1], radio[2], radio[3], radio[4], radio[7], radio[8]
    if step % every:
        return
    slot = step % depth
    for i in range(len(aux)):
        history[slot, i, 0], history[slot, i, 1] = aux[i, 0], aux[i, 1]
        loiter[slot, i, 0], loiter[slot, i, 1] = loiter_point[i, 0], loiter_point[i, 1]
        if step <= last_seq[i]:
            last_loiter[i, 0], last_loiter[i, 1] = loiter_point[i, 0], loiter_point[i, 1]


@numba.njit(error_model="numpy", inline="always")
def _link_keys(a, b, radio, keys):
    """Into ``keys`` (4, candidates): each candidate pair's ``radio.link_key`` for the loss of
    a's link from b, of b's from a, then for the jitter of each, which hold for every seq."""
    ids, seed_base = radio[5], radio[6]
    for k in range(len(a)):
        i, j = a[k], b[k]
        keys[0, k] = radio_model.link_key(seed_base[i], ids[i], ids[j], radio_model.LOSS_STREAM)
        keys[1, k] = radio_model.link_key(seed_base[j], ids[j], ids[i], radio_model.LOSS_STREAM)
        keys[2, k] = radio_model.link_key(seed_base[i], ids[i], ids[j], radio_model.JITTER_STREAM)
        keys[3, k] = radio_model.link_key(seed_base[j], ids[j], ids[i], radio_model.JITTER_STREAM)


@numba.njit(error_model="numpy", inline="always")
def _heard_age(step, last_seq, loss_key, jitter_key, every, depth, first_age, loss, latency, jitter, dt_s):
    """``DelayedNeighbourView.heard`` for one link, on scalars: the age in steps of the newest
    state delivered and arrived within the view's depth; the depth where none has (a ghost once
    the view is full), -1 before it is. Each state's fate is its draws' as there (from the
    link's ``radio.link_key`` of each stream), but a draw is made only where it decides: a
    jitter no larger than ``jitter_s`` cannot make a state late that its latency plus
    ``jitter_s`` has brought, and a state not yet arrived is not heard whether it is lost or not."""
    latest = latency + jitter  # no state arrives later than this after it was sent
    now = step * dt_s + 1e-12
    for age in range(first_age, min(depth, step + 1)):
        seq = step - age
        if seq % every or seq > last_seq:
            continue
        sent = seq * dt_s
        if sent + latency > now:  # not arrived, whatever its jitter
            continue
        if jitter != 0.0 and sent + latest > now and not (
                sent + (latency + jitter * radio_model.link_uniform(jitter_key, np.uint64(seq))) <= now):
            continue  # its jitter not yet over
        if loss > 0.0 and not (radio_model.link_uniform(loss_key, np.uint64(seq)) >= loss):
            continue  # lost
        return age
    return depth if step >= depth else -1  # beyond the view's depth: still a ghost, never dropped


@numba.njit(error_model="numpy", inline="always")
def _blow(step, air, heading, speed, course, ground_speed):
    """``Air.blow`` then ``Air.course``: this step's gusts, and each aircraft's course and ground
    speed in the air (its heading and airspeed in still air)."""
    blowing, wind_e, wind_n, turbulence, keep, gust_speed, gust_en, ids, seed_base = air
    for i in range(len(heading)):
        if not blowing:
            course[i], ground_speed[i] = heading[i], speed[i]
            continue
        if turbulence != 0.0:
            step_key = np.uint64(step)
            u1 = radio_model.hashed_key_uniform(seed_base[i], ids[i], ids[i], step_key, _GUST_1)
            u2 = radio_model.hashed_key_uniform(seed_base[i], ids[i], ids[i], step_key, _GUST_2)
            u3 = radio_model.hashed_key_uniform(seed_base[i], ids[i], ids[i], step_key, _GUST_3)
            gust_speed[i], gust_en[i, 0], gust_en[i, 1] = air_model.gust(gust_speed[i], keep, turbulence, u1, u2, u3)
        course[i], ground_speed[i] = air_model.course_over_ground(heading[i], speed[i], wind_e + gust_en[i, 0],
                                                                  wind_n + gust_en[i, 1])


# --- The controller, and the flight -------------------------------------------------------


@numba.njit(error_model="numpy", inline="always")
def _add_link(i, ox, oy, r_alpha, h_alpha, big_alpha, fades, cx, cy, detection):
    """Row ``i``'s link to an auxiliary at z^a_i - (``ox``, ``oy``) into c_i (eq. 5) and, where
    the law ``fades`` (eq. 9), into its sum of A(., ., r^alpha, R^alpha)."""
    d2 = ox * ox + oy * oy
    coeff = control.avoidance_gradient_coeff(d2, r_alpha, h_alpha)
    cx[i] += coeff * ox
    cy[i] += coeff * oy
    if fades:
        detection[i] += control.avoidance_of_squared(d2, r_alpha, big_alpha)


@numba.njit(error_model="numpy", inline="always")
def _link_sums(step, dt_s, aux, near_a, near_b, near_k, m, keys, radii, law, radio, cx, cy, detection):
    """c_i = sum_j dA(z^a_i, z^a_j, r^a, h^a)/dz^a_i (eq. 5) and, for eq. 9, sum_j A(., ., r^a, R^a),
    summed in the NumPy engine's link order: every pair's first row, then every pair's second;
    z^a_j as the radio carried it (``_heard_age`` on the pair's ``keys``, ghosts included) where
    it is not ideal."""
    r_alpha, h_alpha, big_alpha = radii[2], radii[3], radii[4]
    (through_view, history, loiter, last_loiter, last_seq, _, _, every, depth, first_age, loss, latency,
     jitter, ghost_after, counts) = radio
    stale = heard = ghosts = 0
    cx[:] = 0.0
    cy[:] = 0.0
    detection[:] = 0.0
    fades = law == "eq9"
    for side in range(2):
        for k in range(m):
            i, j = (near_a[k], near_b[k]) if side == 0 else (near_b[k], near_a[k])
            if not through_view:  # the ideal radio: this very step's auxiliary
                heard_x, heard_y = aux[j, 0], aux[j, 1]
            else:
                age = _heard_age(step, last_seq[j], keys[side, near_k[k]], keys[2 + side, near_k[k]], every, depth,
                                 first_age, loss, latency, jitter, dt_s)
                if age < 0:
                    stale += 1
                    continue
                heard += 1
                slot = (step - age) % depth
                if age == depth:  # a ghost at the loiter point its agent last published
                    ghosts += 1
                    heard_x, heard_y = last_loiter[j, 0], last_loiter[j, 1]
                elif age * dt_s > ghost_after + 1e-12:  # a ghost at the loiter point of its newest state
                    ghosts += 1
                    heard_x, heard_y = loiter[slot, j, 0], loiter[slot, j, 1]
                else:
                    heard_x, heard_y = history[slot, j, 0], history[slot, j, 1]
            _add_link(i, aux[i, 0] - heard_x, aux[i, 1] - heard_y, r_alpha, h_alpha, big_alpha, fades, cx, cy,
                      detection)
    counts[0] += stale  # link-steps as DelayedNeighbourView counts them
    counts[1] += heard
    counts[2] += ghosts


@numba.njit(error_model="numpy", inline="always")
def _control_rows(state, course, ground_speed, desired, desired_dot, cx, cy, detection, gains, radii, law, standoff,
                  out):
    """``control_step`` row by row: u^o, u^alpha, avoiding and the saturated omega into ``out``,
    on each aircraft's course and ground speed."""
    position, aux, target = state[0], state[2], state[3]
    _, limit, desired_speed, r_phi, kappa_o, kappa_alpha, k_heading, gamma = gains
    sigma, sigma_h_value, other_way_below = radii[5], radii[6], radii[7]
    uo_x, uo_y, ua_x, ua_y, omega, avoiding = out
    for i in range(len(position)):
        uo_x[i], uo_y[i], ua_x[i], ua_y[i], avoiding[i] = control.auxiliary_velocities(
            target[i, 0], target[i, 1], aux[i, 0], aux[i, 1], desired[i, 0], desired[i, 1],
            desired_dot[i, 0], desired_dot[i, 1], cx[i], cy[i], detection[i], kappa_o[i], kappa_alpha[i],
            gamma[i], desired_speed[i], sigma, sigma_h_value, other_way_below, law)
        omega[i] = control.turn_rate(position[i, 0], position[i, 1], course[i], aux[i, 0], aux[i, 1],
                                     ua_x[i], ua_y[i], ground_speed[i], r_phi[i], k_heading[i], limit[i], standoff)[0]


@numba.njit(error_model="numpy", inline="always")
def _advance_rows(t_s, step, state, out, course, ground_speed, gains, dt_s, model, world):
    """``Swarms.advance``: z^o, z^alpha by Euler (held where the agent is silent); the turn-rate
    command, the controller's omega or a silent agent's last setpoint and then the orbit of its
    loiter point, in the air the heading rate that turns the course so, through the dead time;
    the aircraft along eq. 1 on that command held over the step, and carried by the air."""
    position, heading, aux, target, turn_rate = state
    uo_x, uo_y, ua_x, ua_y, omega, _ = out
    speed, limit = gains[0], gains[1]
    turn_lag_s, substeps = model
    (may_fall_silent, silent, since, _, last_command, loiter_point, _, setpoint_lapse_s, orbit_radius, orbit_gain,
     orbit_heading_gain) = world[1]
    blowing, wind_e, wind_n, _, _, _, gust_en, _, _ = world[2]
    delay_steps, in_flight = world[3]
    slot = step % delay_steps if delay_steps else 0
    for i in range(len(position)):
        if not silent[i]:
            target[i, 0] = control.euler_step(target[i, 0], uo_x[i], dt_s)
            target[i, 1] = control.euler_step(target[i, 1], uo_y[i], dt_s)
            aux[i, 0] = control.euler_step(aux[i, 0], ua_x[i], dt_s)
            aux[i, 1] = control.euler_step(aux[i, 1], ua_y[i], dt_s)
        command = omega[i]
        if may_fall_silent:
            if not silent[i]:
                last_command[i] = omega[i]
            elif t_s - since[i] >= setpoint_lapse_s:
                command = silence_model.orbit_turn_rate(position[i, 0], position[i, 1], course[i], loiter_point[i, 0],
                                                        loiter_point[i, 1], orbit_radius[i], speed[i], limit[i],
                                                        orbit_gain, orbit_heading_gain)
            else:
                command = last_command[i]
        if blowing:
            command = air_model.heading_rate(command, course[i], ground_speed[i], heading[i], speed[i], limit[i])
        if delay_steps:
            command, in_flight[slot, i] = in_flight[slot, i], command
        if turn_lag_s == 0.0:
            turn_rate[i] = command
            position[i, 0], position[i, 1], heading[i] = motion.unicycle_arc(
                position[i, 0], position[i, 1], heading[i], speed[i], command, dt_s)
        else:
            position[i, 0], position[i, 1], heading[i], turn_rate[i] = motion.lagged_arcs(
                position[i, 0], position[i, 1], heading[i], turn_rate[i], command, speed[i], dt_s,
                turn_lag_s, substeps)
        if blowing:
            position[i, 0] += (wind_e + gust_en[i, 0]) * dt_s
            position[i, 1] += (wind_n + gust_en[i, 1]) * dt_s


@numba.njit(error_model="numpy", inline="always")
def _avoided(t_s, dt_s, avoiding, silent, group, tally):
    """``SwarmTally.avoided`` row by row."""
    last_avoiding, conflicts, since, clear_s = tally[8], tally[13], tally[14], tally[15]
    for i in range(len(avoiding)):
        g = group[i]
        if avoiding[i] and not silent[i] and last_avoiding[g] < t_s:
            if t_s - dt_s - last_avoiding[g] >= clear_s:
                conflicts[g] += 1
                since[g] = t_s
            last_avoiding[g] = t_s


@numba.njit(error_model="numpy", inline="always")
def _sample(slot, t_s, state, desired, omega, samples):
    t, position, heading, aux, desired_out, turn_rate = samples
    t[slot] = t_s
    position[slot] = state[0]
    heading[slot] = state[1]
    aux[slot] = state[2]
    desired_out[slot] = desired
    turn_rate[slot] = omega


@numba.njit(error_model="numpy")
def _fly_steps(first, steps, dt_s, desired, desired_dot, state, gains, radii, law, standoff, model, world, pairs,
               track_pairs, group, tally, sample_every, samples):
    """``steps`` steps from step ``first``: control (tallied, sampled) then advance, as
    ``Swarms.control`` and ``Swarms.advance`` do."""
    n = len(state[0])
    a, b = pairs
    radio, silence = world[0], world[1]
    silent, loiter_point, reposition_every = silence[1], silence[5], silence[6]
    near_a, near_b, near_d2, near_k = np.empty_like(a), np.empty_like(b), np.empty(len(a)), np.empty_like(a)
    keys = np.empty((4, len(a) if radio[0] else 0), dtype=np.uint64)
    if radio[0]:
        _link_keys(a, b, radio, keys)
    cx, cy, detection = np.empty(n), np.empty(n), np.empty(n)
    course, ground_speed = np.empty(n), np.empty(n)
    avoiding = np.empty(n, dtype=np.bool_)
    out = (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n), avoiding)
    slot = 0
    for j in range(steps):
        step = first + j
        t_s = step * dt_s
        if silence[0]:
            _fall_silent(step, t_s, silence, radio)
        if radio[0] and step % reposition_every == 0:  # the loiter points: only peers read them
            _reposition(state[0], silent, loiter_point)
        m = _near_pairs(state[0], a, b, radii[0], near_a, near_b, near_d2, near_k)
        _tally_rows(t_s, state[0], state[2], desired[j], silent, tally)
        _tally_pairs(t_s, state[2], silent, group, near_a, near_b, near_d2, m, tally)
        _tracks_close(t_s, desired[j], track_pairs[0], track_pairs[1], radii[1], group, tally[9])
        if radio[0]:
            _publish(step, state[2], loiter_point, radio)
        _link_sums(step, dt_s, state[2], near_a, near_b, near_k, m, keys, radii, law, radio, cx, cy, detection)
        _blow(step, world[2], state[1], gains[0], course, ground_speed)
        _control_rows(state, course, ground_speed, desired[j], desired_dot[j], cx, cy, detection, gains, radii, law,
                      standoff, out)
        _avoided(t_s, dt_s, avoiding, silent, group, tally)
        if sample_every > 0 and step % sample_every == 0:
            _sample(slot, t_s, state, desired[j], out[4], samples)
            slot += 1
        _advance_rows(t_s, step, state, out, course, ground_speed, gains, dt_s, model, world)


with _cache_named_after_sources():
    @numba.njit(cache=True, error_model="numpy")
    def control_rows(position, course, ground_speed, target, aux, desired, desired_dot, receiver, heard_aux,
                     gains, radii, law, standoff, out):
        """``control_step`` for rows that each heard their own links (agents, not a swarm's
        arrays): c_i (eq. 5) and, for eq. 9, the sum of A(., ., r^alpha, R^alpha) over the links
        ``receiver`` (row) and ``heard_aux`` (z^alpha_j), in link order as ``auxiliary_command``
        sums them; then eqs. 9/23 and 12-13 and 14-17 row by row. Into the rows of ``out``: omega
        saturated, omega, phi^alpha, the heading error, u^o (x, y), u^alpha (x, y), avoiding
        (1.0 or 0.0). ``gains``: (turn rate limit, v^d, r_phi, kappa^o, kappa^alpha, k, gamma)."""
        limit, desired_speed, r_phi, kappa_o, kappa_alpha, k_heading, gamma = gains
        r_alpha, h_alpha, big_alpha, sigma, sigma_h_value, other_way_below = radii
        n = len(position)
        cx, cy, detection = np.zeros(n), np.zeros(n), np.zeros(n)
        fades = law == "eq9"
        for k in range(len(receiver)):
            i = receiver[k]
            _add_link(i, aux[i, 0] - heard_aux[k, 0], aux[i, 1] - heard_aux[k, 1], r_alpha, h_alpha, big_alpha,
                      fades, cx, cy, detection)
        for i in range(n):
            uo_x, uo_y, ua_x, ua_y, avoiding = control.auxiliary_velocities(
                target[i, 0], target[i, 1], aux[i, 0], aux[i, 1], desired[i, 0], desired[i, 1],
                desired_dot[i, 0], desired_dot[i, 1], cx[i], cy[i], detection[i], kappa_o[i], kappa_alpha[i],
                gamma[i], desired_speed[i], sigma, sigma_h_value, other_way_below, law)
            out[0, i], out[1, i], out[2, i], out[3, i] = control.turn_rate(
                position[i, 0], position[i, 1], course[i], aux[i, 0], aux[i, 1], ua_x, ua_y, ground_speed[i],
                r_phi[i], k_heading[i], limit[i], standoff)
            out[4, i], out[5, i], out[6, i], out[7, i] = uo_x, uo_y, ua_x, ua_y
            out[8, i] = 1.0 if avoiding else 0.0

    @numba.njit(cache=True, error_model="numpy")
    def _fly_run(first, steps, dt_s, desired, desired_dot, state, gains, radii, law, standoff, model, world, pairs,
                 track_pairs, group, tally, sample_every, samples):
        """``_fly_steps`` compiled once for each tracking law, its law a constant there
        (``control.TRACKING_LAWS``); ``standoff`` is ``heading_law == "standoff"``."""
        if law == "eq23":
            _fly_steps(first, steps, dt_s, desired, desired_dot, state, gains, radii, "eq23", standoff, model, world,
                       pairs, track_pairs, group, tally, sample_every, samples)
        elif law == "eq9":
            _fly_steps(first, steps, dt_s, desired, desired_dot, state, gains, radii, "eq9", standoff, model, world,
                       pairs, track_pairs, group, tally, sample_every, samples)
        else:
            _fly_steps(first, steps, dt_s, desired, desired_dot, state, gains, radii, "budget", standoff, model,
                       world, pairs, track_pairs, group, tally, sample_every, samples)
