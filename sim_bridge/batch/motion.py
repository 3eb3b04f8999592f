"""How the batch simulator's aircraft move over one step: eq. 1, the unicycle at constant speed,
flown exactly for a turn rate held over the step, directly or through a first-order turn lag.
Plain arithmetic on floats or arrays, so that the NumPy engine calls it on arrays and the
compiled kernel compiles the same functions."""

from __future__ import annotations

import math

import numpy as np

from swarm_agent.core.frames import wrapped_pi


def advance_unicycle(position, heading_rad, speed_m_s, turn_rate_rad_s, dt_s):
    """Exact solution of eq. 1 over dt for a constant turn rate (``unicycle_arc`` of (N, 2) positions)."""
    moved = np.empty_like(position)
    moved[:, 0], moved[:, 1], heading = unicycle_arc(position[:, 0], position[:, 1], heading_rad, speed_m_s,
                                                     turn_rate_rad_s, dt_s)
    return moved, heading


def unicycle_arc(x, y, heading_rad, speed_m_s, turn_rate_rad_s, dt_s):
    """Exact solution of eq. 1 over dt for a constant turn rate, for floats or arrays.

    The arc's chord has length v dt sin(h)/h along the mid-step heading phi + h, h = omega dt / 2
    (a straight line when omega = 0, where sinc is 1).
    """
    half_turn = 0.5 * dt_s * turn_rate_rad_s
    chord = speed_m_s * dt_s * np.sinc(half_turn / np.pi)
    mid = heading_rad + half_turn
    return x + chord * np.cos(mid), y + chord * np.sin(mid), wrapped_pi(heading_rad + 2.0 * half_turn)


# Within this half-turn, cos t and sin(t)/t are their Taylor series to t^10 (``half_turn_series``),
# whose next terms are below 1e-20 of them: as exact as libm's, at a third of the cost. A lagging
# turn's substep at the agent's 20 Hz turns far less.
SERIES_HALF_TURN_RAD = 0.1


def half_turn_series(t):
    """(cos t, sin(t)/t) by their Taylor series to t^10, for |t| <= SERIES_HALF_TURN_RAD."""
    u = t * t
    cos = 1.0 + u * (-1.0 / 2 + u * (1.0 / 24 + u * (-1.0 / 720 + u * (1.0 / 40320 + u * (-1.0 / 3628800)))))
    sinc = 1.0 + u * (-1.0 / 6 + u * (1.0 / 120 + u * (-1.0 / 5040 + u * (1.0 / 362880 + u * (-1.0 / 39916800)))))
    return cos, sinc


def half_turn_cos_sinc(t):
    """(cos t, sin(t)/t) of floats or arrays: ``half_turn_series`` within its range, libm beyond.
    The compiled kernel branches where NumPy selects (``kernel._half_turn_cos_sinc_compiled``)."""
    cos, sinc = half_turn_series(t)
    beyond = np.abs(t) > SERIES_HALF_TURN_RAD
    if np.any(beyond):
        cos = np.where(beyond, np.cos(t), cos)
        sinc = np.where(beyond, np.sin(t) / np.where(beyond, t, 1.0), sinc)
    return cos, sinc


def lagged_arcs(x, y, heading_rad, turn_rate_rad_s, command_rad_s, speed_m_s, dt_s, turn_lag_s, substeps):
    """One step of eq. 1 with the turn rate relaxing to its command (first-order lag ``turn_lag_s``):
    each of ``substeps`` flies the arc of its mean rate. (x, y, heading, turn rate) after it.

    ``unicycle_arc``'s chord, with the heading's direction carried from one substep to the next
    by rotation: one sin and cos of the heading a step, the half-turn's by ``half_turn_cos_sinc``,
    and the heading wrapped once, at the end."""
    h = dt_s / substeps
    keep = math.exp(-h / turn_lag_s)
    mean_share = turn_lag_s / h * (1.0 - keep)
    cos_heading, sin_heading = np.cos(heading_rad), np.sin(heading_rad)
    turned = 0.0
    for _ in range(substeps):
        mean = command_rad_s + (turn_rate_rad_s - command_rad_s) * mean_share
        half_turn = 0.5 * h * mean
        cos_half, sinc_half = half_turn_cos_sinc(half_turn)
        sin_half = half_turn * sinc_half
        chord = speed_m_s * h * sinc_half
        cos_mid = cos_heading * cos_half - sin_heading * sin_half
        sin_mid = sin_heading * cos_half + cos_heading * sin_half
        x, y = x + chord * cos_mid, y + chord * sin_mid
        cos_heading = cos_mid * cos_half - sin_mid * sin_half
        sin_heading = sin_mid * cos_half + cos_mid * sin_half
        turned = turned + 2.0 * half_turn
        turn_rate_rad_s = command_rad_s + (turn_rate_rad_s - command_rad_s) * keep
    return x, y, wrapped_pi(heading_rad + turned), turn_rate_rad_s
