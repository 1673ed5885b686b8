"""Parameters of the robot, the controllers and the simulation.

Frozen dataclasses with the paper's defaults (Tayefi & Geng, sec. 5.2). Every field
carries its unit, its physically allowed range and a range for GUI sliders as field
metadata, so the GUI and the validation read one table and cannot drift apart.
Derived constants (m, J, h, a, b, c3, c4; Table 1 and Lemma 1) are computed
properties, never stored copies.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = [
    "RobotParams",
    "Gains",
    "SimConfig",
    "FieldSpec",
    "field_spec",
    "PARAM_GROUPS",
    "OptionSpec",
    "OPTION_SPECS",
    "sigma_interval_eq17",
    "shown",
]


@dataclass(frozen=True)
class FieldSpec:
    """What a parameter field means and which values it may take.

    ``lo``/``hi`` bound the physically allowed values (``lo_open``/``hi_open`` say
    whether the bound itself is excluded); ``ui_min``/``ui_max``/``step`` are a
    sensible slider range for the GUI. ``explain`` is one plain sentence for a student (what
    the value does, no symbols beyond the paper's), shown under the control in the app and by
    ``smr-viz params``; ``eq`` names the paper's equations the value appears in ("" if none).
    """

    name: str
    label: str
    unit: str
    lo: float
    hi: float
    lo_open: bool
    hi_open: bool
    ui_min: float
    ui_max: float
    step: float
    doc: str
    explain: str = ""
    eq: str = ""

    def allowed(self) -> str:
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        unit = f" {self.unit}" if self.unit else ""
        return f"{left}{_fmt(self.lo)}, {_fmt(self.hi)}{right}{unit}"

    def contains(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        if value < self.lo or (self.lo_open and value == self.lo):
            return False
        return not (value > self.hi or (self.hi_open and value == self.hi))

    def check(self, value: object, owner: str = "") -> float:
        """``value`` as a float if it is an allowed value of this field, else ValueError naming the field
        (``owner.name`` if ``owner`` is given), the value (shortened) and the allowed range."""
        name = f"{owner}.{self.name}" if owner else self.name
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ValueError(f"{name} must be a number in {self.allowed()}, got {shown(value)}")
        try:
            v = float(value)
        except OverflowError:  # an integer too large for a float
            v = math.inf
        if not self.contains(v):
            raise ValueError(f"{name} = {shown(value)} is not allowed: {self.doc}; allowed range {self.allowed()}")
        return v


def shown(value: object, width: int = 40) -> str:
    """``value`` for an error message: one printable line of at most ``width`` characters or so.

    Strings are quoted and every character that is not printable (control characters, lone
    surrogates, line breaks) is escaped, so nothing from a file or a command line reaches the
    terminal raw; integers too long for a float are described by their number of digits; other
    containers by their type and size (never by their content, which may nest without end).
    """
    if isinstance(value, bool) or value is None or isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        if abs(value) < 10**width:
            return str(value)
        return f"a {_digits(value)}-digit integer"
    if isinstance(value, str):
        # repr escapes what is not printable (str.isprintable): control characters, surrogates, line breaks
        return repr(value) if len(value) <= width else f"{repr(value[:width])[:-1]}...' ({len(value)} characters)"
    if isinstance(value, dict):
        return f"an object with {len(value)} key{'s' if len(value) != 1 else ''}"
    if isinstance(value, (list, tuple)):
        return f"an array of {len(value)} item{'s' if len(value) != 1 else ''}"
    return f"a {type(value).__name__}"


def _digits(value: int) -> int:
    """The number of decimal digits of ``value`` (without converting it to text: Python limits that)."""
    n = abs(value)
    d = max(1, int(n.bit_length() * 0.30102999566398120))
    while n >= 10**d:
        d += 1
    while d > 1 and n < 10 ** (d - 1):
        d -= 1
    return d


def _fmt(v: float) -> str:
    if v == math.inf:
        return "inf"
    if v == -math.inf:
        return "-inf"
    return f"{v:g}"


def _f(
    default: float,
    label: str,
    unit: str,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    ui: tuple[float, float, float],
    doc: str,
    explain: str,
    eq: str = "",
) -> Any:
    return field(
        default=default,
        metadata={
            "spec": dict(
                label=label,
                unit=unit,
                lo=lo,
                hi=hi,
                lo_open=lo_open,
                hi_open=hi_open,
                ui_min=ui[0],
                ui_max=ui[1],
                step=ui[2],
                doc=doc,
                explain=explain,
                eq=eq,
            )
        },
    )


def field_spec(cls: type, name: str) -> FieldSpec:
    """The :class:`FieldSpec` of field ``name`` of dataclass ``cls``."""
    for f in dataclasses.fields(cls):
        if f.name == name and "spec" in f.metadata:
            return FieldSpec(name=name, **f.metadata["spec"])
    raise KeyError(name)


def _validate(obj: Any) -> None:
    for f in dataclasses.fields(obj):
        if "spec" not in f.metadata:
            continue
        value = getattr(obj, f.name)
        spec = field_spec(type(obj), f.name)
        object.__setattr__(obj, f.name, spec.check(value))


# The ranges below describe robots, from a toy to a heavy vehicle, and gains a user may explore:
# closed, finite and away from 0 where the model divides by a parameter (c4 = J_w2 + 2 r^2 J / l^2,
# rho = -(1 + h r / a) / sigma of eq. 10, psi^2 / kappa in eq. 23). Within them every derived
# constant (m, J, h, a, b, c3, c4), eq. 17's interval, the linearized balance loop and one step of
# the simulator are finite: the largest products stay below 1e15 and the smallest above 1e-30
# (tests/test_ranges.py checks this over the whole space). A run at extreme values may of course
# fall or diverge; that is its status, not an error.
# Table 2's fall criterion (smr_viz.analysis.table2): the body "falls" under a saturation level when, starting
# at rest at theta0, |theta| exceeds |theta0| + FALL_MARGIN within FALL_HORIZON seconds. Unsaturated, the undamped
# CL loop oscillates between -theta0 and theta0, so any torque that cannot hold the body at theta0 lets it run past
# at once.
FALL_MARGIN = 0.1  # rad
FALL_HORIZON = 5.0  # s

_MASS = (1e-3, 1e4)  # kg: a 1 g toy wheel to a 10 t vehicle
_INERTIA = (1e-9, 1e4)  # kg m^2: a 1 g disc of 1.4 mm radius to 10 t at 1 m
_LENGTH = (1e-3, 100.0)  # m: 1 mm to 100 m
_GAIN = (0.0, 1e4)  # 1000 times the paper's gains, far stiffer than a fixed step can integrate


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the SMR (Table 1; values of sec. 5.2)."""

    m_w: float = _f(
        3.5, "m_w (wheel mass)", "kg", *_MASS, ui=(0.1, 20, 0.1), doc="mass of one wheel, 1 g (a toy) to 10 t",
        explain="The mass of one wheel.", eq="Table 1, eq. 29",
    )  # fmt: skip
    m_b: float = _f(
        15.0, "m_b (body mass)", "kg", *_MASS, ui=(1, 100, 0.5), doc="mass of the body, 1 g to 10 t",
        explain="The mass of the body that has to be kept upright.", eq="Table 1, eq. 29",
    )  # fmt: skip
    J_w2: float = _f(
        0.15,
        "J_w2 (wheel, axle)",
        "kg m^2",
        *_INERTIA,
        ui=(0.005, 2, 0.005),
        doc="wheel inertia about its axle, 1e-9 (a 1 g disc of 1.4 mm radius) to 1e4 kg m^2 (10 t at 1 m)",
        explain="How hard a wheel is to spin up about its axle.",
        eq="Table 1, eq. 29",
    )
    J_w3: float = _f(
        0.1,
        "J_w3 (wheel, yaw)",
        "kg m^2",
        *_INERTIA,
        ui=(0.005, 2, 0.005),
        doc="wheel inertia about the vertical, 1e-9 to 1e4 kg m^2",
        explain="How hard a wheel is to turn about the vertical.",
        eq="Table 1, eq. 29",
    )
    J_b2: float = _f(
        0.45,
        "J_b2 (body, pitch)",
        "kg m^2",
        *_INERTIA,
        ui=(0.01, 5, 0.01),
        doc="body inertia about the axle, 1e-9 to 1e4 kg m^2",
        explain="How hard the body is to tip forwards or backwards (about the axle).",
        eq="Table 1, eq. 29",
    )
    J_b3: float = _f(
        0.3,
        "J_b3 (body, yaw)",
        "kg m^2",
        *_INERTIA,
        ui=(0.01, 5, 0.01),
        doc="body inertia about the vertical, 1e-9 to 1e4 kg m^2",
        explain="How hard the body is to turn about the vertical.",
        eq="Table 1, eq. 29",
    )
    l: float = _f(
        0.2,
        "l (wheel distance)",
        "m",
        *_LENGTH,
        ui=(0.05, 2, 0.01),
        doc="distance between the two wheels, 1 mm to 100 m",
        explain="The distance between the two wheels: for the same difference in wheel speed a wider robot turns more slowly.",
        eq="Lemma 1, eq. 2",
    )
    ell: float = _f(
        0.3,
        "ell (CoM height)",
        "m",
        *_LENGTH,
        ui=(0.02, 2, 0.01),
        doc="distance from the axle to the body's centre of mass, 1 mm to 100 m",
        explain="How high the body's centre of mass sits above the axle (the black disc).",
        eq="Table 1, eq. 29",
    )
    r: float = _f(
        0.2, "r (wheel radius)", "m", *_LENGTH, ui=(0.02, 1, 0.01), doc="wheel radius, 1 mm to 100 m",
        explain="The wheel radius: one wheel turn moves the robot 2 pi r.", eq="eq. 5",
    )  # fmt: skip
    g: float = _f(
        9.81,
        "g (gravity)",
        "m/s^2",
        0.1,
        100.0,
        ui=(1, 25, 0.01),
        doc="gravitational acceleration, 0.1 (a small moon; Pluto has 0.62) to 100 m/s^2 (Jupiter has 24.8)",
        explain="Gravity, which pulls the body over: 9.81 on Earth, 1.62 on the Moon.",
        eq="eq. 29",
    )

    def __post_init__(self) -> None:
        _validate(self)

    # Derived constants (Table 1, Lemma 1). Computed, never stored.
    @property
    def m(self) -> float:
        """Total mass m = 2 m_w + m_b (docs/paper-notes.md item 2)."""
        return 2.0 * self.m_w + self.m_b

    @property
    def J(self) -> float:
        """Yaw inertia J = J_w3 + J_b3 (Table 1)."""
        return self.J_w3 + self.J_b3

    @property
    def h(self) -> float:
        """h = m_b ell (Table 1)."""
        return self.m_b * self.ell

    @property
    def a(self) -> float:
        """a = J_w2 + m r^2 (Table 1)."""
        return self.J_w2 + self.m * self.r**2

    @property
    def b(self) -> float:
        """b = J_b2 + m_b ell^2 (Table 1)."""
        return self.J_b2 + self.m_b * self.ell**2

    @property
    def c3(self) -> float:
        """c3 = J_w2 + m r^2 / 2 (Lemma 1)."""
        return self.J_w2 + 0.5 * self.r**2 * self.m

    @property
    def c4(self) -> float:
        """c4 = J_w2 + 2 r^2 J / l^2 (Lemma 1)."""
        return self.J_w2 + 2.0 * self.r**2 / self.l**2 * self.J

    def replace(self, **changes: float) -> RobotParams:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Gains:
    """Controller gains (sec. 5.2): sigma, kappa (eq. 22), k_d, k_c (eq. 19), k_b (eq. 28), k_F (eq. 23)."""

    sigma: float = _f(
        -0.2,
        "sigma (CL constant)",
        "",
        -1e3,
        -1e-3,
        ui=(-5.0, -0.01, 0.01),
        doc=(
            "the controlled-Lagrangian constant of eq. 10, negative (eq. 17): -1000 (the shaping all but "
            "vanishes) to -0.001 (the loop's fastest pole grows like 1/sigma, ~-3e4 /s there for the paper's robot)"
        ),
        explain=(
            "Shapes the energy the balance controller works with: a negative sigma turns the upright into the top "
            "of the shaped energy E_c, and only some sigmas keep it stable for the other gains (interval below)."
        ),
        eq="eqs. 10, 15-17",
    )
    kappa: float = _f(
        5.0,
        "kappa (heading gain)",
        "",
        1e-3,
        1e3,
        ui=(0.5, 20, 0.1),
        doc="the heading gain of eq. 22, 0.001 to 1000 (the paper asks kappa > 2)",
        explain=(
            "How strongly the robot turns towards the direction of its goal while it drives: larger turns sooner "
            "and straighter, at the price of more wheel torque."
        ),
        eq="eq. 22",
    )
    k_d: float = _f(
        0.8, "k_d (dissipation)", "", *_GAIN, ui=(0, 10, 0.05), doc="the dissipation gain of eq. 19, 0 to 1e4",
        explain=(
            "Damping: it drains the shaped energy so the swing of the body dies out; with 0 the body keeps "
            "swinging for ever."
        ),
        eq="eqs. 18, 19",
    )  # fmt: skip
    k_c: float = _f(
        10.0, "k_c (CL gain)", "", *_GAIN, ui=(0, 50, 0.1), doc="the controlled-Lagrangian gain of eq. 19, 0 to 1e4",
        explain="How much of the energy-shaping torque u_c the balance law applies (the paper uses 10; Table 2 uses 1).",
        eq="eqs. 15, 19",
    )  # fmt: skip
    k_b: float = _f(
        10.0, "k_b (backstepping)", "", *_GAIN, ui=(0, 50, 0.1), doc="the backstepping gain of eq. 28, 0 to 1e4",
        explain="How quickly the wheels are made to follow the speeds the driving law asks for (backstepping).",
        eq="eq. 28",
    )  # fmt: skip
    k_F: float = _f(
        100.0, "k_F (Lyapunov weight)", "", 0.0, 1e5, ui=(0, 500, 1), doc="the weight of eq. 23, 0 to 1e5",
        explain="How much pointing away from the goal counts in F, the distance to the goal that the driving law shrinks.",
        eq="eq. 23",
    )  # fmt: skip

    def __post_init__(self) -> None:
        _validate(self)

    def replace(self, **changes: float) -> Gains:
        return dataclasses.replace(self, **changes)


ControllerMode = Literal["full", "balance", "none"]
PostureSign = Literal["working", "printed"]
Saturation = Literal["clip", "aware"]
BalanceLaw = Literal["cl", "lqr"]

CONTROLLER_MODES: tuple[str, ...] = ("full", "balance", "none")
POSTURE_SIGNS: tuple[str, ...] = ("working", "printed")
SATURATIONS: tuple[str, ...] = ("clip", "aware")
BALANCE_LAWS: tuple[str, ...] = ("cl", "lqr")


@dataclass(frozen=True)
class SimConfig:
    """How a run is simulated and how the inputs are combined.

    ``controller``: ``full`` = u_s + posture (sec. 5.2), ``balance`` = u_s only,
    ``none`` = zero input. ``posture_sign``: ``working`` uses u1 = u_s - u_b1, the
    reading that works (docs/paper-notes.md "The posture controller"); ``printed`` uses
    u1 = u_s + u_b1 exactly as in sec. 5.2, which drives the robot away.
    ``u_max``: bound on |u1| and |u2| in N m, ``None`` = unbounded. ``saturation``:
    ``clip`` clips the total inputs (as the paper does); ``aware`` is the
    saturation-aware motion layer. ``balance``: ``cl`` is the paper's u_s (eq. 19),
    ``lqr`` the linear baseline of smr_viz.control.baseline in its place. ``theta_limit``: the run stops with status
    ``fallen`` when |theta| reaches it (default pi/2: the body is horizontal).
    """

    dt: float = _f(
        1e-3,
        "time step dt",
        "s",
        1e-6,
        0.1,
        ui=(1e-4, 1e-2, 1e-4),
        doc="the fixed integration step, 1 us to 0.1 s",
        explain="The time step of the simulation (smaller is more accurate and slower).",
    )
    duration: float = _f(
        40.0,
        "duration",
        "s",
        0.0,
        1e6,
        lo_open=True,
        ui=(1, 120, 1),
        doc="the simulated time, positive and at most 1e6 s (a run is also limited in steps, see smr_viz.limits)",
        explain="How long a run lasts, in simulated seconds.",
    )
    theta_limit: float = _f(
        math.pi / 2,
        "fall angle",
        "rad",
        0.0,
        10.0,
        lo_open=True,
        ui=(0.2, 3.2, 0.01),
        doc="|theta| at which the body counts as fallen, in (0, 10] rad",
        explain="The tilt at which the body counts as fallen (pi/2: lying flat).",
    )
    u_max: float | None = None
    controller: ControllerMode = "full"
    posture_sign: PostureSign = "working"
    saturation: Saturation = "clip"
    balance: BalanceLaw = "cl"

    def __post_init__(self) -> None:
        _validate(self)
        if self.u_max is not None:
            object.__setattr__(self, "u_max", U_MAX_SPEC.check(self.u_max))
        for name, allowed in (
            ("controller", CONTROLLER_MODES),
            ("posture_sign", POSTURE_SIGNS),
            ("saturation", SATURATIONS),
            ("balance", BALANCE_LAWS),
        ):
            value = getattr(self, name)
            if not (isinstance(value, str) and value in allowed):
                raise ValueError(f"{name} = {shown(value)} is not allowed; choose one of {', '.join(allowed)}")

    def replace(self, **changes: Any) -> SimConfig:
        return dataclasses.replace(self, **changes)


PARAM_GROUPS: dict[str, type] = {"robot": RobotParams, "gains": Gains, "sim": SimConfig}


@dataclass(frozen=True)
class OptionSpec:
    """What a choice of :class:`SimConfig` means: a label, one plain sentence, and one per choice."""

    name: str
    label: str
    explain: str
    choices: dict[str, str]
    eq: str = ""


# The choices of SimConfig in words (the app's dropdowns and ``smr-viz params`` read these).
OPTION_SPECS: dict[str, OptionSpec] = {
    "controller": OptionSpec(
        "controller",
        "controller",
        "What drives the motors.",
        {
            "full": "balance and drive to the goal posture",
            "balance": "only keep the body upright (the robot may roll away)",
            "none": "no motor torque at all: the body falls",
        },
        "sec. 5.2",
    ),
    "posture_sign": OptionSpec(
        "posture_sign",
        "posture sign",
        "How the driving torque is added to the balance torque.",
        {
            "working": "the sign that reaches the goal",
            "printed": "the sign printed in the paper, which makes the robot drive away and fall",
        },
        "sec. 5.2",
    ),
    "saturation": OptionSpec(
        "saturation",
        "saturation aware",
        "What happens when the motors cannot give the torque asked for.",
        {
            "clip": "the torque is simply cut at u_max (the paper's way; the body may fall)",
            "aware": "the robot drives more slowly so that balancing always has torque to spare",
        },
    ),
    "balance": OptionSpec(
        "balance",
        "balance law",
        "Which law keeps the body upright.",
        {
            "cl": "the paper's controlled-Lagrangian law",
            "lqr": "a textbook linear (LQR) design, for comparison",
        },
        "eq. 19",
    ),
}

# An input bound is not a property of the robot: any positive bound is meaningful (one above the
# largest input the controller asks for is "unbounded" in effect, and the motion budget and the
# kernels take any finite bound; tests/test_ranges.py), so only 0, negatives, inf and nan are refused.
U_MAX_SPEC = FieldSpec(
    name="u_max",
    label="u_max (bound)",
    unit="N m",
    lo=0.0,
    hi=math.inf,
    lo_open=True,
    hi_open=True,
    ui_min=0.5,
    ui_max=300.0,
    step=0.5,
    doc="the bound on |u1| and |u2|, a positive finite number (or null for unbounded inputs)",
    explain="The largest torque the motors may give: every input is kept within -u_max and +u_max.",
    eq="sec. 5.2",
)


def sigma_interval_eq17(robot: RobotParams) -> tuple[float, float]:
    """The open interval of sigma in which the upright is stable for u1 = u_c alone.

    Eq. 17: 0 > sigma > -a (1 + h r / a)^2 / (b - h^2 r^2 / a). For the paper's robot
    this is (-3.568, 0).
    """
    a, b, h, r = robot.a, robot.b, robot.h, robot.r
    den = b - h * h * r * r / a
    if den <= 0:  # the upright cannot be stabilised by shaping alone (never for real robots)
        return (-math.inf, 0.0)
    return (-a * (1.0 + h * r / a) ** 2 / den, 0.0)
