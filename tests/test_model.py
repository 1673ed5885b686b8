"""States and postures: the allowed ranges of their fields."""

import math

import pytest

from smr_viz.model import Posture, State


@pytest.mark.parametrize(
    ("cls", "name", "value", "needle"),
    [
        (Posture, "x", 1e308, "goal.x = 1e+308 is not allowed"),
        (Posture, "y", 10**400, "goal.y = a 401-digit integer"),
        (Posture, "psi", math.nan, "allowed range [-10000, 10000] rad"),
        (State, "theta", 4.0, "initial.theta = 4.0 is not allowed"),
        (State, "theta_dot", -1e4, "within 1000 rad/s"),
        (State, "x", "far", "initial.x must be a number"),
    ],
)
def test_states_and_postures_outside_their_ranges_are_refused_with_a_value_error(cls, name, value, needle):
    with pytest.raises(ValueError) as e:
        cls(**{name: value})
    assert needle in str(e.value)
