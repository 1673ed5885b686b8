"""Axes a student can read (smr_viz.app.charts): signed, full-width tick labels and ranges that mean something."""

from __future__ import annotations

import math

import pytest

from smr_viz.app.charts import (
    MINUS,
    RangeKeeper,
    axis_for,
    axis_within,
    fmt_value,
    label_width,
    nice_range,
    tick_labels,
    time_page,
    uplot_axis,
)


def _value(label: str) -> float:
    """A tick label read back as a number (the minus sign as a hyphen)."""
    return float(label.replace(MINUS, "-"))


@pytest.mark.parametrize(
    "lo, hi",
    [(-0.003, 0.005), (-20_000.0, 5_000.0), (-1e-6, 3e-6), (-0.5, 0.5), (-250_000.0, 10.0), (0.0, 44.1), (43.9, 44.2)],
)
def test_every_tick_label_reads_back_as_its_tick_with_its_sign(lo: float, hi: float) -> None:
    ax = axis_for(lo, hi)
    assert ax.lo <= lo and ax.hi >= hi
    assert len(ax.ticks) == len(ax.labels) >= 3
    assert len(set(ax.labels)) == len(ax.labels)  # no two ticks read the same ("0", "-0", "0")
    step = ax.ticks[1] - ax.ticks[0]
    for t, label in zip(ax.ticks, ax.labels, strict=True):
        assert _value(label) == pytest.approx(t, abs=1e-9 * step)
        assert (t < 0) == label.startswith(MINUS)  # a negative tick always has its sign, a positive none
        assert "-" not in label  # the typographic minus, not a hyphen that a projector loses
    # the axis is as wide as its longest label (uPlot cuts labels off a narrow axis)
    assert uplot_axis(ax, scale="y", side=3)["size"] >= label_width(ax.labels) + 15


def test_the_paper_pitch_axis_and_a_large_negative_input_are_labelled_in_full() -> None:
    ax = axis_for(-0.003, 0.005)
    assert f"{MINUS}0.002" in ax.labels and "0.004" in ax.labels
    big = axis_for(-20_000.0, 1_000.0)
    assert f"{MINUS}20000" in big.labels
    assert label_width(big.labels) >= 6 * 7.0


def test_a_zero_signal_gets_the_axis_floor_and_a_tiny_one_does_not_look_wild() -> None:
    keeper = RangeKeeper(0.01)
    ax = keeper.update(0.0, 0.0)
    assert ax is not None and ax.lo == pytest.approx(-0.01) and ax.hi == pytest.approx(0.01)
    # a pitch within 1e-12 rad: still the floor's range, not 0-100 nor +-1e-12
    assert keeper.update(-1e-12, 1e-12) is None and keeper.axis is ax
    # a range without 0 for a value that sits near 44 J (E_c)
    e = RangeKeeper(0.05, zero=False).update(44.0, 44.02)
    assert e is not None and e.lo > 43 and e.hi < 45


def test_a_range_grows_at_once_and_shrinks_only_when_the_data_use_a_quarter_of_it() -> None:
    k = RangeKeeper(0.01)
    first = k.update(-1.0, 1.0)
    assert first is not None
    assert k.update(-0.6, 0.8) is None  # inside and using much of it: held
    grown = k.update(-3.0, 1.0)
    assert grown is not None and grown.lo <= -3.0
    assert k.update(-1.0, 0.5) is None  # a third of the range: held
    shrunk = k.update(-0.1, 0.1)
    assert shrunk is not None and shrunk.hi - shrunk.lo < 1.0
    assert k.update(math.nan, 1.0) is None  # a diverged run keeps what is shown


def test_time_pages_move_by_a_quarter_window_and_ticks_stay_inside() -> None:
    assert time_page(3.0, 20.0) == (0.0, 20.0)
    assert time_page(21.0, 20.0) == (5.0, 25.0)
    assert time_page(25.0, 20.0) == (5.0, 25.0)
    ax = axis_within(5.0, 25.0)
    assert ax.ticks[0] >= 5.0 and ax.ticks[-1] <= 25.0 and ax.labels[0] in ("5", "10")


def test_live_values_carry_their_sign() -> None:
    assert fmt_value(0.0123) == "+0.0123"
    assert fmt_value(-1.5e4) == f"{MINUS}1.5e4"
    assert fmt_value(0.0) == "0"
    assert fmt_value(math.nan) == "-"


def test_bad_ranges_are_refused() -> None:
    with pytest.raises(ValueError, match="finite range"):
        nice_range(1.0, 1.0)
    with pytest.raises(ValueError, match="floor"):
        RangeKeeper(0.0)
    assert tick_labels([-0.5, 0.0, 0.5], 0.5) == [f"{MINUS}0.5", "0", "0.5"]
