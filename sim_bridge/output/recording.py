"""What a simulation run produced: the samples of a run, held in memory.

A simulator (``swarm-sim batch`` in-process, or ``swarm-sim run`` with SITL vehicles) fills a
:class:`RunRecorder` once per recorded sample and turns it into a :class:`RunRecord`.

All positions are East-North metres in the swarm frame; arrays are indexed ``[sample, vehicle]``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["RunRecord", "RunRecorder"]


@dataclass(frozen=True)
class RunRecord:
    """Everything a run produced, sampled at times ``t_s``.

    Array shapes: ``N`` vehicles, ``K`` samples. ``position_m``, ``aux_position_m`` and
    ``desired_position_m`` are ``(K, N, 2)`` (East, North); ``heading_rad`` and
    ``turn_rate_rad_s`` are ``(K, N)``; ``ids``, ``r_b_m`` and ``turn_rate_limit_rad_s`` are
    ``(N,)``. Missing values (a vehicle with no report at a sample) may be NaN.

    The optional safety figures are what a simulator counted at every integration step; when
    given they replace the sample-based figures in the metrics (which are then reported under
    ``*_sampled`` keys as well).
    """

    scenario: str
    mode: str
    step_s: float
    params: dict
    ids: np.ndarray
    r_b_m: np.ndarray
    turn_rate_limit_rad_s: np.ndarray
    t_s: np.ndarray
    position_m: np.ndarray
    heading_rad: np.ndarray
    aux_position_m: np.ndarray
    desired_position_m: np.ndarray
    turn_rate_rad_s: np.ndarray
    wall_time_s: float
    separation_violations: int | None = None
    aux_violations: int | None = None
    min_vehicle_distance_m: float | None = None
    min_vehicle_distance_time_s: float | None = None
    min_aux_distance_m: float | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        ids = np.asarray(self.ids).astype(np.int64).reshape(-1)
        n = ids.shape[0]
        put("ids", ids)
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        k = t.shape[0]
        put("t_s", t)
        for name in ("r_b_m", "turn_rate_limit_rad_s"):
            arr = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,)).copy()
            put(name, arr)
        for name in ("position_m", "aux_position_m", "desired_position_m"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (k, n, 2):
                raise ValueError(f"{name} has shape {arr.shape}, expected {(k, n, 2)}")
            put(name, arr)
        for name in ("heading_rad", "turn_rate_rad_s"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (k, n):
                raise ValueError(f"{name} has shape {arr.shape}, expected {(k, n)}")
            put(name, arr)
        if self.mode not in ("batch", "swarm"):
            raise ValueError(f"mode must be 'batch' or 'swarm', not {self.mode!r}")
        if k > 1 and np.any(np.diff(t) < 0):
            raise ValueError("t_s must be non-decreasing")
        put("params", dict(self.params))
        put("extra", dict(self.extra))

    @property
    def n_vehicles(self) -> int:
        return int(self.ids.shape[0])

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if self.n_samples else 0.0

    def tracking_error_m(self) -> np.ndarray:
        """``‖z^d_i − z_i‖`` per sample and vehicle, ``(K, N)``."""
        d = self.desired_position_m - self.position_m
        return np.hypot(d[..., 0], d[..., 1])

    def aux_offset_m(self) -> np.ndarray:
        """``‖z_i − z^α_i‖`` per sample and vehicle, ``(K, N)``."""
        d = self.position_m - self.aux_position_m
        return np.hypot(d[..., 0], d[..., 1])

    def param(self, key: str, default: float | None = None) -> float | None:
        value = self.params.get(key, default)
        return None if value is None else float(value)


class RunRecorder:
    """Collects one sample per call and builds a :class:`RunRecord`.

    ``n_samples`` preallocates storage when the number of samples is known; otherwise the
    buffers grow geometrically. ``wall_time_s`` defaults to the time since construction.
    """

    def __init__(
        self,
        *,
        scenario: str,
        mode: str,
        step_s: float,
        params: dict,
        ids,
        r_b_m,
        turn_rate_limit_rad_s,
        n_samples: int | None = None,
    ) -> None:
        self.scenario = scenario
        self.mode = mode
        self.step_s = float(step_s)
        self.params = dict(params)
        self.ids = np.asarray(ids).astype(np.int64).reshape(-1)
        n = self.ids.shape[0]
        self.r_b_m = np.broadcast_to(np.asarray(r_b_m, dtype=float), (n,)).copy()
        self.turn_rate_limit_rad_s = np.broadcast_to(
            np.asarray(turn_rate_limit_rad_s, dtype=float), (n,)
        ).copy()
        self._n = n
        self._k = 0
        self._alloc(max(int(n_samples) if n_samples else 256, 1))
        self._started = time.perf_counter()

    def _alloc(self, capacity: int) -> None:
        n = self._n
        new = {
            "t": np.full(capacity, np.nan),
            "pos": np.full((capacity, n, 2), np.nan),
            "hdg": np.full((capacity, n), np.nan),
            "aux": np.full((capacity, n, 2), np.nan),
            "des": np.full((capacity, n, 2), np.nan),
            "om": np.full((capacity, n), np.nan),
        }
        if getattr(self, "_buf", None) is not None:
            for key, arr in self._buf.items():
                new[key][: self._k] = arr[: self._k]
        self._buf = new
        self._capacity = capacity

    def __len__(self) -> int:
        return self._k

    def append(self, t_s: float, position, heading, aux, desired, turn_rate) -> None:
        """Record one sample: positions ``(N, 2)``, heading and turn rate ``(N,)``."""
        if self._k == self._capacity:
            self._alloc(2 * self._capacity)
        k = self._k
        b = self._buf
        b["t"][k] = t_s
        b["pos"][k] = position
        b["hdg"][k] = heading
        b["aux"][k] = aux
        b["des"][k] = desired
        b["om"][k] = turn_rate
        self._k = k + 1

    def finish(self, *, wall_time_s: float | None = None, **optional: Any) -> RunRecord:
        """Build the record. ``optional`` takes the step-exact safety figures and ``extra``."""
        if wall_time_s is None:
            wall_time_s = time.perf_counter() - self._started
        k = self._k
        b = self._buf
        return RunRecord(
            scenario=self.scenario,
            mode=self.mode,
            step_s=self.step_s,
            params=self.params,
            ids=self.ids,
            r_b_m=self.r_b_m,
            turn_rate_limit_rad_s=self.turn_rate_limit_rad_s,
            t_s=b["t"][:k].copy(),
            position_m=b["pos"][:k].copy(),
            heading_rad=b["hdg"][:k].copy(),
            aux_position_m=b["aux"][:k].copy(),
            desired_position_m=b["des"][:k].copy(),
            turn_rate_rad_s=b["om"][:k].copy(),
            wall_time_s=float(wall_time_s),
            **optional,
        )
