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
        (RobotParams, "r", 0.0, "allowed range [0.001, 100] m"),
        (RobotParams, "J_w2", math.nan, "J_w2 = nan"),
        (RobotParams, "ell", math.inf, "ell = inf"),
        (Gains, "sigma", 0.0, "negative (eq. 17)"),
        (Gains, "sigma", 0.3, "allowed range [-1000, -0.001]"),
        (Gains, "kappa", -2.0, "kappa = -2.0 is not allowed"),
        (Gains, "k_d", -0.1, "k_d = -0.1"),
        (Gains, "k_b", -1.0, "allowed range [0, 10000]"),
        (SimConfig, "dt", 0.0, "dt = 0.0 is not allowed"),
        (SimConfig, "dt", -1e-3, "[1e-06, 0.1] s"),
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


ROBOT_FIELDS = [f.name for f in dataclasses.fields(RobotParams)]
GAIN_FIELDS = [f.name for f in dataclasses.fields(Gains)]


@pytest.mark.parametrize("name", ROBOT_FIELDS + GAIN_FIELDS)
@pytest.mark.parametrize("value", [1e308, 5e-324, -5e-324, 10**400])
def test_values_that_describe_no_robot_are_refused_naming_the_field_the_value_and_the_range(name, value):
    # each of these used to be accepted (or to raise OverflowError) and to end in an overflow or a
    # division by zero in the derived constants, eq. 17, the linearization or the motion budget
    cls = RobotParams if name in ROBOT_FIELDS else Gains
    spec = field_spec(cls, name)
    if spec.contains(float(value) if value != 10**400 else math.inf):
        assert cls(**{name: value})  # e.g. k_d = 5e-324 is a (tiny) allowed gain
        return
    with pytest.raises(ValueError) as e:
        cls(**{name: value})
    msg = str(e.value)
    assert msg.startswith(f"{name} = ") and f"allowed range {spec.allowed()}" in msg
    assert ("401-digit integer" in msg) if value == 10**400 else (repr(float(value)) in msg)


def test_numbers_of_any_real_type_are_taken_as_floats():
    import numpy as np

    r = RobotParams(m_b=np.float32(15.0), m_w=np.int64(3))
    assert (r.m_b, r.m_w) == (15.0, 3.0) and type(r.m_b) is float and type(r.m_w) is float


def test_a_huge_string_or_a_nested_value_is_shown_short_and_printable():
    with pytest.raises(ValueError) as e:
        RobotParams(m_b="\x1b[2J" + "9" * 10_000)  # type: ignore[arg-type]
    msg = str(e.value)
    assert msg.isprintable() and len(msg) < 200 and "\\x1b[2J" in msg and "(10004 characters)" in msg
    nested: list = []
    for _ in range(100_000):
        nested = [nested]
    with pytest.raises(ValueError, match="got an array of 1 item"):
        Gains(sigma=nested)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="controller = an object with 1 key is not allowed"):
        SimConfig(controller={"a": 1})  # type: ignore[arg-type]


@pytest.mark.parametrize("u_max", [0.0, -1.0, -5e-324, math.inf, math.nan, 10**400, "5", True])
def test_the_input_bound_is_a_positive_finite_number(u_max):
    with pytest.raises(ValueError, match="u_max"):
        SimConfig(u_max=u_max)
    assert SimConfig(u_max=1e308).u_max == 1e308 and SimConfig(u_max=5e-324).u_max == 5e-324


def test_dt_has_a_floor_and_the_slider_ranges_keep_their_values():
    with pytest.raises(ValueError, match=r"dt = 5e-324 is not allowed.*\[1e-06, 0.1\] s"):
        SimConfig(dt=5e-324)
    # the GUI's slider ranges are unchanged by the new ranges
    assert (field_spec(RobotParams, "m_b").ui_min, field_spec(RobotParams, "m_b").ui_max) == (1, 100)
    assert (field_spec(Gains, "sigma").ui_min, field_spec(Gains, "sigma").ui_max) == (-5.0, -0.01)
    assert (field_spec(SimConfig, "dt").ui_min, field_spec(SimConfig, "dt").ui_max) == (1e-4, 1e-2)


# ---- words for students ------------------------------------------------------------------------------------
INTERNAL = ("SimConfig", "Gains", "RobotParams", "docs/", ".md", "PAPER", "smr_viz", "kernel")


def _every_spec():
    from smr_viz.model import Posture, State, field_range
    from smr_viz.params import PARAM_GROUPS, U_MAX_SPEC

    for cls in PARAM_GROUPS.values():
        for f in dataclasses.fields(cls):
            if "spec" in f.metadata:
                yield field_spec(cls, f.name)
    yield U_MAX_SPEC
    for cls in (State, Posture):
        for f in dataclasses.fields(cls):
            yield field_range(cls, f.name)


def test_every_parameter_has_a_plain_sentence_without_internal_names_and_the_gains_their_equations():
    specs = list(_every_spec())
    assert len(specs) > 25
    for s in specs:
        assert s.explain and s.explain[0].isupper() and s.explain.endswith("."), s.name
        assert not any(w in s.explain for w in INTERNAL), (s.name, s.explain)
        assert len(s.label) <= 22, s.label  # short enough not to wrap in the panel's label column
    for name in ("sigma", "kappa", "k_d", "k_c", "k_b", "k_F"):
        assert "eq" in field_spec(Gains, name).eq, name
    sigma = field_spec(Gains, "sigma").explain
    assert "energy" in sigma and "interval" in sigma  # what sigma does to the shaped energy
    assert "price" in field_spec(Gains, "kappa").explain  # what kappa trades


def test_every_choice_of_the_configuration_is_explained():
    from smr_viz.params import BALANCE_LAWS, CONTROLLER_MODES, OPTION_SPECS, POSTURE_SIGNS, SATURATIONS

    for name, choices in (("controller", CONTROLLER_MODES), ("posture_sign", POSTURE_SIGNS),
                          ("saturation", SATURATIONS), ("balance", BALANCE_LAWS)):  # fmt: skip
        spec = OPTION_SPECS[name]
        assert tuple(spec.choices) == choices
        assert all(words and not any(w in words for w in INTERNAL) for words in spec.choices.values())
    assert "slowly" in OPTION_SPECS["saturation"].choices["aware"]  # what the aware layer changes
