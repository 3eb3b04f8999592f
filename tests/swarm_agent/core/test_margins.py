"""Margins by design (``swarm_agent/core/margins.py``)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, strategies as st

from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.margins import TERMS, Conditions, MarginSettings, check_margins, margins
from tests.conftest import CONFIG

PAPER8 = load_scenario(CONFIG / "paper8.toml")
conditions = st.builds(Conditions, st.floats(0.001, 0.2), st.floats(0.0, 0.5), st.floats(0.0, 0.5), st.floats(0.0, 1.0))


def test_with_the_paper_s_model_nothing_is_added():
    m = margins(PAPER8.geometry, PAPER8.gains(), Conditions(0.0))
    assert m.terms_m == {name: 0.0 for name in TERMS}
    assert m.geometry == PAPER8.geometry


@given(conditions)
def test_each_term_is_its_formula(c):
    gains = PAPER8.gains()
    v, v_a = gains.speed_m_s, gains.desired_speed_m_s + gains.kappa_o_m_s + gains.kappa_alpha_m_s
    m = margins(PAPER8.geometry, gains, c)
    assert m.terms_m["control_period"] == pytest.approx(float(((v + v_a) * c.control_period_s).max()))
    assert m.terms_m["turn_response"] == pytest.approx(float(((v + v_a) * (c.turn_lag_s + c.turn_delay_s)).max()))
    assert m.terms_m["aux_step"] == pytest.approx(2 * float(v_a.max()) * c.control_period_s)
    assert m.terms_m["peer_age"] == pytest.approx(float(v_a.max()) * c.peer_age_s)


@given(conditions)
def test_the_inflated_radii_keep_theorem_5_1_with_the_inflated_r_b(c):
    m = margins(PAPER8.geometry, PAPER8.gains(), c)
    g, widest = m.geometry, max(m.r_b_m)
    assert g.r_alpha_m >= g.safe_distance_m + 2 * widest + m.terms_m["aux_step"] + m.terms_m["peer_age"] - 1e-12
    assert g.R_alpha_m <= g.comm_range_m - 2 * widest - m.terms_m["peer_age"] + 1e-12
    assert g.r_alpha_m >= PAPER8.geometry.r_alpha_m and g.R_alpha_m <= PAPER8.geometry.R_alpha_m
    if not check_margins(m):
        assert g.r_alpha_m < g.h_alpha_m < g.R_alpha_m


def test_margins_that_leave_no_band_are_refused_naming_every_term():
    m = margins(PAPER8.geometry, PAPER8.gains(), Conditions(0.05, 0.3, 0.3, 1.0))
    problems = check_margins(m)
    assert [p.rule for p in problems] == ["margin_room"]
    assert all(name in problems[0].message for name in TERMS)


def test_the_peer_age_covers_the_lost_states_but_never_beyond_the_oldest_state_used():
    s = MarginSettings(apply=True, lost_states=2)
    assert s.peer_age_s(0.05, 0.1, 1.0) == pytest.approx(0.1 + 3 * 0.05)
    assert s.peer_age_s(0.05, 0.9, 1.0) == 1.0


@pytest.mark.parametrize("field, value", [("apply", "yes"), ("lost_states", -1)])
def test_a_bad_margins_table_names_the_field(field, value):
    with pytest.raises(ConfigError, match=f"margins.{field}"):
        MarginSettings.from_dict({field: value})


def test_the_control_period_term_is_the_distance_both_cover_in_one_period():
    # fast type: v = 2, v_a = 1.81 + 0.13 + 0.06 = 2.0 m/s; at 20 Hz 0.2 m
    m = margins(PAPER8.geometry, PAPER8.gains(), Conditions(0.05))
    assert m.terms_m["control_period"] == pytest.approx(0.2)
    assert max(m.r_b_m) == pytest.approx(7.57 + 0.2)
    assert math.isclose(m.geometry.r_alpha_m, 4.0 + 2 * 7.77 + 0.2)
