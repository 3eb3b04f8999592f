"""The simulated agents' controller on the batch kernel's compiled laws (``kernel.control_rows``).

``compiled_control_step`` takes and returns what ``swarm_agent.core.control.control_step`` does,
for the rows of one agent (or several), and computes it with the same row-wise functions of
``core.control`` compiled by numba, in place of the NumPy calls sized for swarms that cost an
agent's one row most of its controller time. ``compiled_control_rows`` takes the calls of several
agents (the agents of a process whose telemetry came in one wake-up) and makes them one. Intruders (a barrier term and the sidestep) are
not compiled: a tick with ADS-B traffic to avoid runs ``control_step`` itself. The agent beside a
real autopilot (``swarm-agent``) runs ``control_step``; the agents of ``agent_host`` run this,
through ``LoadingController``.

Importing numba and loading the compiled laws from its cache takes about a second (and
compiling them into an empty cache a few more): ``load`` does it. A swarm run's launcher loads
them once before it starts any process, so that the cache is filled; each ``agent_host`` then
loads them in a thread of its own from its start, while its agents connect
(``LoadingController``), on ``control_step`` until then, so that its agents start as fast as
the daemon's. Loading holds the GIL for much of that second: begun as the agents flew, it
stalled their first second of flight.
"""

from __future__ import annotations

import gc
import logging
import threading
from functools import lru_cache
from typing import Sequence

import numpy as np

from swarm_agent.core import control
from swarm_agent.core.control import ControlOutput, HeadingCommand
from swarm_agent.core.params import HEADING_LAWS, ControlGains, SwarmGeometry


log = logging.getLogger("sim_bridge.batch.compiled_control")

_control_rows = None  # kernel.control_rows, once ``load`` has imported it


@lru_cache(maxsize=8)
def _radii(geometry: SwarmGeometry) -> tuple[float, ...]:
    return (float(geometry.r_alpha_m), float(geometry.h_alpha_m), float(geometry.R_alpha_m), float(geometry.sigma),
            float(control.sigma_h(geometry)), float(control.other_way_gradient(geometry)))


def _plain(x, dtype=np.float64) -> np.ndarray:
    """``x`` as a writable C-contiguous array of ``dtype``: numba compiles the laws once for each
    set of argument types, and a read-only or strided view is another type."""
    if type(x) is np.ndarray and x.dtype == dtype and x.flags.c_contiguous and x.flags.writeable:
        return x
    return np.array(x, dtype=dtype, order="C")


_GAIN_ROWS: dict[int, tuple] = {}  # id(gains) -> (gains, its rows): an agent's gains live as long as it


def _gain_rows(gains: ControlGains) -> tuple[np.ndarray, ...]:
    """(turn rate limit, v^d, r_phi, kappa^o, kappa^alpha, k, gamma) of ``gains``, as ``_plain`` arrays."""
    known = _GAIN_ROWS.get(id(gains))
    if known is not None and known[0] is gains:
        return known[1]
    rows = tuple(_plain(x) for x in (gains.turn_rate_limit_rad_s, gains.desired_speed_m_s, gains.r_phi_m,
                                     gains.kappa_o_m_s, gains.kappa_alpha_m_s, gains.k_heading_rad_s,
                                     gains.gamma_m_s))
    if len(_GAIN_ROWS) >= 256:
        _GAIN_ROWS.clear()
    _GAIN_ROWS[id(gains)] = (gains, rows)
    return rows


def compiled_control_step(position, heading_rad, target, aux_position, desired_position, desired_velocity,
                          receiver, neighbour_aux, gains: ControlGains, geometry: SwarmGeometry, law: str = "eq23",
                          ground_speed_m_s=None, heading_law: str = "eq15", intruders=None) -> ControlOutput:
    """``control_step``, compiled (see the module docstring)."""
    if intruders is not None and intruders.receiver.size > 0:
        return control.control_step(position, heading_rad, target, aux_position, desired_position, desired_velocity,
                                    receiver, neighbour_aux, gains, geometry, law, ground_speed_m_s, heading_law,
                                    intruders)
    _check_laws(law, heading_law)
    n = len(position)
    speed = gains.speed_m_s if ground_speed_m_s is None else ground_speed_m_s
    out = np.empty((9, n))
    _control_rows(_plain(position), _plain(heading_rad), _plain(speed), _plain(target), _plain(aux_position),
                  _plain(desired_position), _plain(desired_velocity), _plain(receiver, np.intp),
                  _plain(neighbour_aux).reshape(-1, 2), _gain_rows(gains), _radii(geometry), law,
                  heading_law == "standoff", out)
    return _output(out)


def compiled_control_rows(rows: Sequence[tuple]) -> list[ControlOutput]:
    """``control_step(*row)`` for each of ``rows``, every one the 14 arguments of one agent's call
    (``Agent.begin_tick``'s ``Tick.row``), computed as one call of the compiled laws for the
    rows of one geometry and laws without intruders, as the batch simulator steps a swarm: the
    rows stacked, each agent's links given its own rows as receivers, its gains beside its rows.
    A row with intruders runs alone (``compiled_control_step``)."""
    out: list[ControlOutput | None] = [None] * len(rows)
    together: dict[tuple, list[int]] = {}
    for k, row in enumerate(rows):
        intruders = row[13]
        if len(rows) == 1 or (intruders is not None and intruders.receiver.size > 0):
            out[k] = compiled_control_step(*row)
        else:
            together.setdefault((row[9], row[10], row[12]), []).append(k)
    for (geometry, law, heading_law), ks in together.items():
        for k, one in zip(ks, _stacked([rows[k] for k in ks], geometry, law, heading_law)):
            out[k] = one
    return out


def _stacked(rows: list[tuple], geometry: SwarmGeometry, law: str, heading_law: str) -> list[ControlOutput]:
    _check_laws(law, heading_law)
    sizes = [len(row[0]) for row in rows]
    first = np.cumsum([0, *sizes])
    n = int(first[-1])
    stacked = [np.concatenate([np.asarray(row[i], dtype=np.float64) for row in rows]) for i in range(6)]
    receiver = np.concatenate([np.asarray(row[6], dtype=np.intp) + first[k] for k, row in enumerate(rows)])
    neighbour_aux = np.concatenate([np.asarray(row[7], dtype=np.float64).reshape(-1, 2) for row in rows])
    speed = np.concatenate([np.asarray(row[8].speed_m_s if row[11] is None else row[11], dtype=np.float64)
                            for row in rows])
    gains = tuple(np.concatenate(field) for field in zip(*(_gain_rows(row[8]) for row in rows)))
    out = np.empty((9, n))
    _control_rows(*(_plain(x) for x in stacked[:2]), _plain(speed), *(_plain(x) for x in stacked[2:]),
                  _plain(receiver, np.intp), _plain(neighbour_aux), gains, _radii(geometry), law,
                  heading_law == "standoff", out)
    return [_output(out[:, a:b]) for a, b in zip(first[:-1], first[1:])]


def _check_laws(law: str, heading_law: str) -> None:
    """The laws refused as ``control_step`` refuses them."""
    if law not in control.TRACKING_LAWS:
        raise ValueError(f"law must be one of {control.TRACKING_LAWS}, got {law!r}")
    if heading_law not in HEADING_LAWS:
        raise ValueError(f"heading_law must be one of {HEADING_LAWS}, got {heading_law!r}")


def _output(out: np.ndarray) -> ControlOutput:
    """``control_rows``' (9, n) output (omega, its unsaturated value, phi^alpha, its error, u^o,
    u^alpha, avoiding) as ``control_step`` returns it."""
    return ControlOutput(out[0], out[4:6].T, out[6:8].T, out[8] > 0.0, HeadingCommand(out[0], out[1], out[2], out[3]))


def load(gains: ControlGains, geometry: SwarmGeometry) -> None:
    """The compiled laws imported and loaded from numba's cache, or compiled into it first (once,
    a few seconds): before ``compiled_control_step`` may be called. One row with no links is
    enough, every call taking the same argument types."""
    global _control_rows
    from sim_bridge.batch import kernel  # numba and LLVM: most of the second, and 100 MB

    _control_rows = kernel.control_rows
    one = np.zeros((1, 2))
    compiled_control_step(one, np.zeros(1), one, one + 1.0, one + 2.0, one, np.zeros(0, dtype=np.intp),
                          np.zeros((0, 2)), gains, geometry, "eq23", np.ones(1))


class LoadingController:
    """What the agents of one process run in place of ``control_step``: ``control_step`` itself
    until ``load`` has run in the thread ``start`` starts, ``compiled_control_step`` from the next
    tick on. The two agree to 1e-9 (tests/sim_bridge/batch/test_compiled_control.py)."""

    def __init__(self, gains: ControlGains, geometry: SwarmGeometry):
        self._gains, self._geometry = gains, geometry
        self._step = control.control_step
        self.loaded = threading.Event()
        self.batches = self.batched_rows = 0

    def start(self) -> None:
        threading.Thread(target=self._load, args=(self._gains, self._geometry), name="compiled-controller",
                         daemon=True).start()

    def _load(self, gains: ControlGains, geometry: SwarmGeometry) -> None:
        try:
            load(gains, geometry)
        except Exception:  # the agents fly on control_step, as the daemon does
            log.exception("the compiled controller could not be loaded: the agents fly on control_step")
            return
        # numba's and LLVM's ~90,000 objects live as long as the process: out of the collector's
        # full passes (daemon.freeze_heap), each of which would otherwise stall the agents ~35 ms
        gc.freeze()
        self._step = compiled_control_step
        self.loaded.set()
        log.info("the agents fly on the compiled controller from their next tick")

    @property
    def step(self):
        """The function the agents run now."""
        return self._step

    def __call__(self, *args, **kwargs) -> ControlOutput:
        return self._step(*args, **kwargs)

    def rows(self, rows: Sequence[tuple]) -> list[ControlOutput]:
        """``control_step(*row)`` for each of ``rows``: one call of the compiled laws for them all
        once loaded (``compiled_control_rows``), one ``control_step`` each until then. Counted:
        ``batches`` of ``batched_rows``."""
        if self._step is compiled_control_step:
            self.batches += 1
            self.batched_rows += len(rows)
            return compiled_control_rows(rows)
        return [control.control_step(*row) for row in rows]
