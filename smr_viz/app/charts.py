"""Axes a student can read: ranges, ticks and tick labels computed here and sent to uPlot as they are.

uPlot formats and places its own ticks in the browser; in a narrow panel its y axes cut labels off
(the minus sign of -0.003, the first digits of -20,000), a tiny signal gets ticks that all read 0 or
-0, and an all-zero series a meaningless 0-100 range. So the charts of this app fix their value
ranges here and send uPlot the tick positions (``splits``) and their labels (``values``) as static
arrays, with each axis as wide as its longest label: what is drawn is exactly what this module made,
and a test reads it back from the canvas. The charts are made without a ``padding`` of their own: viser's
client rebuilds a chart whenever one of its options is a new object, and its default padding is a new one
at each render, so a chart is rebuilt once its panel has its width. With a padding of ours the chart was
only resized from the 0 x 0 it is first made at (before its panel is measured), and uPlot then never laid
out its axes: no tick labels at all. Without a top padding the top tick sits at the canvas's edge, so a
vertical axis's scale reaches HEADROOM of its span above the top tick (:func:`value_range`), room for that
tick's label. A range is chosen with hysteresis (:class:`RangeKeeper`): it grows at once
when the data leave it and shrinks only when the data use less than a quarter of it, so the axes do
not jitter and the chart (which the browser rebuilds when its axes change) is rebuilt rarely.

This module does not import viser.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "MINUS",
    "nice_step",
    "nice_range",
    "tick_labels",
    "label_width",
    "Axis",
    "axis_for",
    "RangeKeeper",
    "axis_within",
    "time_page",
    "uplot_axis",
    "fmt_value",
    "value_range",
    "HEADROOM",
]

MINUS = "\u2212"  # the minus sign (as wide as a plus; a hyphen is easy to miss on a projector)
CHAR_PX = 7.2  # the width of a digit or a minus in uPlot's axis font (12 px system-ui), generously
AXIS_EXTRA_PX = 21.0  # uPlot's gap (5) and tick length (10) beside the labels, and a margin
_STEPS = (1.0, 2.0, 2.5, 5.0, 10.0)


def nice_step(span: float, target: int = 5) -> float:
    """A step of 1, 2, 2.5 or 5 times a power of ten that cuts ``span`` into about ``target`` intervals."""
    if not (math.isfinite(span) and span > 0):
        raise ValueError(f"span = {span!r} is not a positive finite number")
    raw = span / max(1, target)
    power = 10.0 ** math.floor(math.log10(raw))
    for m in _STEPS:
        if m * power >= raw * (1 - 1e-12):
            return m * power
    return 10.0 * power  # pragma: no cover - the loop always returns


def _tidy(v: float, step: float) -> float:
    """A multiple of ``step`` computed as k * step, rid of its rounding (439 * 0.1 = 43.900000000000006 -> 43.9)."""
    return round(v, max(0, 2 - math.floor(math.log10(step))))


def nice_range(lo: float, hi: float, target: int = 5) -> tuple[float, float, float]:
    """(lo', hi', step): [lo, hi] rounded out to multiples of a nice step (lo < hi)."""
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"[{lo!r}, {hi!r}] is not a finite range with lo < hi")
    step = nice_step(hi - lo, target)

    def out(step: float) -> tuple[float, float]:
        a = _tidy(math.floor(lo / step + 1e-9) * step, step)
        b = _tidy(math.ceil(hi / step - 1e-9) * step, step)
        return (a - step if a > lo else a), (b + step if b < hi else b)

    a, b = out(step)
    # about target intervals, not twice as many after rounding out
    while (b - a) / step > 2 * target:
        step = nice_step(step * 2.01, 1)
        a, b = out(step)
    return a, b, step


def _decimals(step: float) -> int:
    """Decimals that show every multiple of ``step`` exactly (2.5e-3 -> 4)."""
    for d in range(0, 12):
        if abs(round(step * 10**d) - step * 10**d) < 1e-6 * step * 10**d:
            return d
    return 12


def fmt_value(v: float, digits: int = 3) -> str:
    """A live value for a readout: ``digits`` significant digits, the sign always shown (+0.0123, -1.5e4)."""
    if not math.isfinite(v):
        return "-" if math.isnan(v) else ("+inf" if v > 0 else f"{MINUS}inf")
    if v == 0:
        return "0"
    text = f"{v:+.{digits}g}"
    if "e" in text:
        mant, exp = text.split("e")
        text = f"{mant}e{int(exp)}"
    return text.replace("-", MINUS)


def tick_labels(ticks: Sequence[float], step: float) -> list[str]:
    """The labels of ``ticks`` (multiples of ``step``): every one with its sign, as many decimals as the step
    needs, 0 as "0"; beyond 1e5 or below 1e-4 in magnitude in the form 2e5, 2.5e-6."""
    big = max((abs(t) for t in ticks), default=0.0)
    out = []
    if big >= 1e5 or step < 1e-4:  # one exponent for the axis, that of its largest tick: 0.5e6, 1.0e6, 1.5e6
        exp = math.floor(math.log10(big)) if big > 0 else 0
        d = _decimals(step / 10**exp)
        for t in ticks:
            if abs(t) < 0.5 * step:
                out.append("0")
            else:
                out.append(f"{t / 10**exp:.{d}f}e{exp}".replace("-", MINUS))
        return out
    d = _decimals(step)
    for t in ticks:
        if abs(t) < 0.5 * step:
            out.append("0")
        else:
            out.append(f"{t:.{d}f}".replace("-", MINUS))
    return out


def label_width(labels: Sequence[str]) -> float:
    """The pixels the widest of ``labels`` takes in uPlot's axis font (an upper estimate)."""
    return max((CHAR_PX * len(s) for s in labels), default=0.0)


@dataclass(frozen=True)
class Axis:
    """A value range with its ticks and their labels."""

    lo: float
    hi: float
    ticks: tuple[float, ...]
    labels: tuple[str, ...]

    @property
    def size(self) -> float:
        """The width in pixels a vertical axis needs for its labels, ticks and gap."""
        return math.ceil(label_width(self.labels) + AXIS_EXTRA_PX)


def axis_for(lo: float, hi: float, target: int = 5) -> Axis:
    """The :class:`Axis` over [lo, hi] rounded out to nice ticks."""
    a, b, step = nice_range(lo, hi, target)
    n = round((b - a) / step)
    ticks = tuple(0.0 if abs(a + k * step) < 0.5 * step else _tidy(a + k * step, step) for k in range(n + 1))
    return Axis(a, b, ticks, tuple(tick_labels(ticks, step)))


def axis_within(lo: float, hi: float, target: int = 5) -> Axis:
    """The :class:`Axis` over exactly [lo, hi], its ticks the multiples of a nice step inside it."""
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"[{lo!r}, {hi!r}] is not a finite range with lo < hi")
    step = nice_step(hi - lo, target)
    k0, k1 = math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9)
    ticks = tuple(0.0 if k == 0 else _tidy(k * step, step) for k in range(k0, k1 + 1))
    return Axis(lo, hi, ticks, tuple(tick_labels(ticks, step)))


def time_page(t_end: float, window: float) -> tuple[float, float]:
    """The x range of a time chart showing the last ``window`` s up to ``t_end``: [a, a + window], a a multiple of
    window / 4 (0 for a young run), so the range moves in steps of a quarter window (the chart is rebuilt in
    the browser when its range changes: at most every quarter window) and the newest quarter is free."""
    q = window / 4.0
    a = max(0.0, math.ceil((t_end - window) / q - 1e-9) * q)
    return a, a + window


class RangeKeeper:
    """The value range of one chart axis, kept from one refresh to the next (module docstring).

    ``floor``: the smallest half-range shown (in the data's unit), so that an all-zero or a tiny signal
    gets a range that means something (a pitch that stays within 1e-12 rad is drawn flat at 0, not as a
    wild oscillation); ``zero``: the range always holds 0 (deviations from the upright, inputs).
    :meth:`update` returns the new :class:`Axis` when the range changed, else None.
    """

    def __init__(self, floor: float, *, zero: bool = True, target: int = 5) -> None:
        if not (math.isfinite(floor) and floor > 0):
            raise ValueError(f"floor = {floor!r} must be a positive number")
        self.floor = float(floor)
        self.zero = zero
        self.target = target
        self.axis: Axis | None = None

    def reset(self) -> None:
        self.axis = None

    def wanted(self, lo: float, hi: float) -> tuple[float, float]:
        """The range the data [lo, hi] ask for: padded by 8 %, at least 2 floor wide, holding 0 if ``zero``."""
        if self.zero:
            lo, hi = min(lo, 0.0), max(hi, 0.0)
        pad = 0.08 * (hi - lo)
        lo, hi = lo - pad, hi + pad
        if hi - lo < 2 * self.floor:  # (with ``zero`` the data held 0, so the centred range still does)
            mid = 0.5 * (lo + hi)
            lo, hi = mid - self.floor, mid + self.floor
        return lo, hi

    def update(self, lo: float, hi: float) -> Axis | None:
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return None  # a run that diverged: keep what is shown
        if lo > hi:
            lo, hi = hi, lo
        want_lo, want_hi = self.wanted(lo, hi)
        ax = self.axis
        if ax is not None:
            inside = ax.lo <= want_lo and want_hi <= ax.hi
            big_enough = (want_hi - want_lo) >= 0.25 * (ax.hi - ax.lo)
            if inside and big_enough:
                return None
        new = axis_for(want_lo, want_hi, self.target)
        if ax is not None and (new.lo, new.hi) == (ax.lo, ax.hi):
            return None
        self.axis = new
        return new


HEADROOM = 0.06  # of a vertical axis's span, above its top tick: room for that tick's label (module docstring)


def value_range(axis: Axis) -> tuple[float, float]:
    """The range of a vertical axis's scale in uPlot: the axis's range with HEADROOM above the top tick."""
    return axis.lo, axis.hi + HEADROOM * (axis.hi - axis.lo)


def uplot_axis(axis: Axis, *, scale: str, side: int, label: str = "", stroke: str | None = None) -> dict[str, Any]:
    """uPlot's options for a value axis showing ``axis``: the ticks and labels as static arrays, the width to
    hold the longest label (``side`` 3: left, 1: right; 2: bottom, whose height is fixed)."""
    out: dict[str, Any] = {
        "scale": scale,
        "side": side,
        "splits": list(axis.ticks),
        "values": list(axis.labels),
        "size": axis.size if side in (1, 3) else 40,
    }
    if label:
        out["label"] = label
        out["labelSize"] = 18
    if stroke is not None:
        out["stroke"] = stroke
    if side == 1:
        out["grid"] = {"show": False}
    return out


def finite_extent(*columns: np.ndarray) -> tuple[float, float]:
    """(min, max) over the finite entries of ``columns`` ((0, 0) if there are none)."""
    lo, hi = math.inf, -math.inf
    for c in columns:
        c = np.asarray(c)
        if c.size == 0:
            continue
        good = c[np.isfinite(c)]
        if good.size:
            lo = min(lo, float(good.min()))
            hi = max(hi, float(good.max()))
    return (0.0, 0.0) if lo > hi else (lo, hi)


__all__ += ["finite_extent"]
