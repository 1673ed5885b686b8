"""Parameters: paper defaults, derived constants, validation messages."""

import dataclasses
import math

import pytest

from smr_viz.params import Gains, RobotParams, SimConfig, field_spec, sigma_interval_eq17


def test_paper_defaults_give_the_derived_constants_of_paper_notes():
    r = RobotParams()
    assert (r.m, r.J, r.h) == pytest.approx((22.0, 0.4, 4.5))
    assert (r.a, r.b, r.c3, r.c4) == pytest.approx((1.03, 1.8, 0.59, 0.95))


def test_derived_constants_follow_changes():
    r = RobotParams().replace(m_b=20.0, ell=0.5)
    assert r.h == pytest.approx(10.0)
    assert r.b == pytest.approx(0.45 + 20 * 0.25)
    assert r.m == pytest.approx(27.0)


def test_eq17_interval_for_the_paper_robot():
    lo, hi = sigma_interval_eq17(RobotParams())
    assert lo == pytest.approx(-3.5679, abs=1e-3)
    assert hi == 0.0


@pytest.mark.parametrize(
    ("cls", "name", "value", "needle"),
    [
        (RobotParams, "m_b", -1.0, "m_b = -1.0 is not allowed"),
        (RobotParams, "r", 0.0, "allowed range (0, inf)"),
        (RobotParams, "J_w2", math.nan, "J_w2 = nan"),
        (RobotParams, "ell", math.inf, "ell = inf"),
        (Gains, "sigma", 0.0, "must be negative"),
        (Gains, "sigma", 0.3, "allowed range (-inf, 0)"),
        (Gains, "kappa", -2.0, "kappa = -2.0 is not allowed"),
        (Gains, "k_d", -0.1, "k_d = -0.1"),
        (Gains, "k_b", -1.0, "allowed range [0, inf)"),
        (SimConfig, "dt", 0.0, "dt = 0.0 is not allowed"),
        (SimConfig, "dt", -1e-3, "(0, 0.1]"),
        (SimConfig, "u_max", -5.0, "u_max = -5.0 is not allowed"),
        (SimConfig, "controller", "fast", "choose one of full, balance, none"),
        (SimConfig, "posture_sign", "minus", "choose one of working, printed"),
    ],
)
def test_bad_values_are_refused_with_the_field_the_value_and_the_range(cls, name, value, needle):
    with pytest.raises(ValueError) as e:
        cls(**{name: value})
    assert needle in str(e.value)
    assert name in str(e.value)


def test_non_numbers_are_refused():
    with pytest.raises(ValueError, match="m_w must be a number"):
        RobotParams(m_w="heavy")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="sigma must be a number"):
        Gains(sigma=True)


def test_every_numeric_field_has_a_spec_whose_default_is_allowed_and_inside_the_slider_range():
    for cls in (RobotParams, Gains, SimConfig):
        for f in dataclasses.fields(cls):
            if "spec" not in f.metadata:
                continue
            spec = field_spec(cls, f.name)
            assert spec.contains(f.default), f.name
            assert spec.ui_min <= f.default <= spec.ui_max, f.name
            assert spec.contains(spec.ui_min) and spec.contains(spec.ui_max), f.name
            assert spec.step > 0


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        RobotParams().m_b = 3.0  # type: ignore[misc]
