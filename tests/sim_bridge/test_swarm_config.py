"""The checks a swarm run applies before it starts (``sim_bridge/swarm_config.py``)."""

from __future__ import annotations

import math

import pytest

from sim_bridge.swarm_config import check_turn_rate_in_wind, simulated_envelope
from swarm_agent.config.agent_settings import AgentSettings
from swarm_agent.core.frames import GRAVITY_M_S2


def test_in_calm_air_no_wind_margin_is_asked():
    assert check_turn_rate_in_wind(1, 0.5, 22.0, 0.0, math.radians(55), 0.72) == []


@pytest.mark.parametrize("wind_m_s, warned", [(2.0, False), (4.0, True)])
def test_the_turn_rate_must_be_reachable_with_the_wind_behind(wind_m_s, warned):
    # 0.72 g tan(55 deg) / (22 + w): 0.4584 rad/s at w = 0, 0.4217 at 2 m/s, 0.3896 at 4 m/s
    omega_bar = 0.72 * GRAVITY_M_S2 * math.tan(math.radians(55)) / 24.0
    out = check_turn_rate_in_wind(3, omega_bar, 22.0, wind_m_s, math.radians(55), 0.72)
    assert bool(out) is warned
    if warned:
        assert out[0].rule == "wind_turn_rate" and out[0].severity == "warn" and "vehicles[id=3]" in out[0].message


def test_the_firmwares_envelope_is_plane_parms_and_ours_follows_the_vehicles_speed():
    firmware = simulated_envelope("arduplane", AgentSettings(), 22.0)
    assert (firmware.bank_limit_deg, firmware.airspeed_min_m_s, firmware.airspeed_max_m_s,
            firmware.stall_prevention) == (65.0, 10.0, 30.0, True)
    assert firmware.name("airspeed_max_m_s") == "AIRSPEED_MAX"
    ours = simulated_envelope("ours", AgentSettings(bank_limit_deg=40.0), 12.0)
    assert (ours.bank_limit_deg, ours.airspeed_min_m_s, ours.airspeed_max_m_s) == (40.0, 6.0, 18.0)
