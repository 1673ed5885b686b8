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
from dataclasses import dataclass, field
from typing import Any, Literal

__all__ = [
    "RobotParams",
    "Gains",
    "SimConfig",
    "FieldSpec",
    "field_spec",
    "PARAM_GROUPS",
    "sigma_interval_eq17",
]


@dataclass(frozen=True)
class FieldSpec:
    """What a parameter field means and which values it may take.

    ``lo``/``hi`` bound the physically allowed values (``lo_open``/``hi_open`` say
    whether the bound itself is excluded); ``ui_min``/``ui_max``/``step`` are a
    sensible slider range for the GUI.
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

    def allowed(self) -> str:
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        return f"{left}{_fmt(self.lo)}, {_fmt(self.hi)}{right}"

    def contains(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        if value < self.lo or (self.lo_open and value == self.lo):
            return False
        return not (value > self.hi or (self.hi_open and value == self.hi))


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
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = True,
    ui: tuple[float, float, float],
    doc: str,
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
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{f.name} must be a number in {spec.allowed()}, got {value!r}")
        if not spec.contains(float(value)):
            raise ValueError(f"{f.name} = {value!r} is not allowed: {spec.doc}; allowed range {spec.allowed()}")
        object.__setattr__(obj, f.name, float(value))


_POS: dict[str, Any] = {"lo": 0.0, "lo_open": True}


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the SMR (Table 1; values of sec. 5.2)."""

    m_w: float = _f(3.5, "wheel mass m_w", "kg", **_POS, ui=(0.1, 20, 0.1), doc="mass of one wheel, must be positive")
    m_b: float = _f(15.0, "body mass m_b", "kg", **_POS, ui=(1, 100, 0.5), doc="mass of the body, must be positive")
    J_w2: float = _f(
        0.15,
        "wheel inertia J_w2 (axle)",
        "kg m^2",
        **_POS,
        ui=(0.005, 2, 0.005),
        doc="wheel inertia about its axle, must be positive",
    )
    J_w3: float = _f(
        0.1,
        "wheel inertia J_w3 (yaw)",
        "kg m^2",
        **_POS,
        ui=(0.005, 2, 0.005),
        doc="wheel inertia about the vertical, must be positive",
    )
    J_b2: float = _f(
        0.45,
        "body inertia J_b2 (pitch)",
        "kg m^2",
        **_POS,
        ui=(0.01, 5, 0.01),
        doc="body inertia about the axle, must be positive",
    )
    J_b3: float = _f(
        0.3,
        "body inertia J_b3 (yaw)",
        "kg m^2",
        **_POS,
        ui=(0.01, 5, 0.01),
        doc="body inertia about the vertical, must be positive",
    )
    l: float = _f(
        0.2,
        "wheel distance l",
        "m",
        **_POS,
        ui=(0.05, 2, 0.01),
        doc="distance between the two wheels, must be positive",
    )
    ell: float = _f(
        0.3,
        "CoM height ell",
        "m",
        **_POS,
        ui=(0.02, 2, 0.01),
        doc="distance from the axle to the body's centre of mass, must be positive",
    )
    r: float = _f(0.2, "wheel radius r", "m", **_POS, ui=(0.02, 1, 0.01), doc="wheel radius, must be positive")
    g: float = _f(
        9.81, "gravity g", "m/s^2", **_POS, ui=(1, 25, 0.01), doc="gravitational acceleration, must be positive"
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
        -math.inf,
        0.0,
        lo_open=True,
        hi_open=True,
        ui=(-5.0, -0.01, 0.01),
        doc="the controlled-Lagrangian constant of eq. 10, must be negative (eq. 17)",
    )
    kappa: float = _f(
        5.0,
        "kappa (heading gain)",
        "",
        0.0,
        **{"lo_open": True},
        ui=(0.5, 20, 0.1),
        doc="the heading gain of eq. 22, must be positive (the paper asks kappa > 2)",
    )
    k_d: float = _f(
        0.8, "k_d (dissipation)", "", 0.0, ui=(0, 10, 0.05), doc="the dissipation gain of eq. 19, must be >= 0"
    )
    k_c: float = _f(
        10.0, "k_c (CL gain)", "", 0.0, ui=(0, 50, 0.1), doc="the controlled-Lagrangian gain of eq. 19, must be >= 0"
    )
    k_b: float = _f(
        10.0, "k_b (backstepping)", "", 0.0, ui=(0, 50, 0.1), doc="the backstepping gain of eq. 28, must be >= 0"
    )
    k_F: float = _f(100.0, "k_F (Lyapunov weight)", "", 0.0, ui=(0, 500, 1), doc="the weight of eq. 23, must be >= 0")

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
        0.0,
        0.1,
        lo_open=True,
        hi_open=False,
        ui=(1e-4, 1e-2, 1e-4),
        doc="the fixed integration step, must be in (0, 0.1] s",
    )
    duration: float = _f(
        40.0,
        "duration",
        "s",
        0.0,
        1e6,
        lo_open=True,
        hi_open=False,
        ui=(1, 120, 1),
        doc="the simulated time, must be positive",
    )
    theta_limit: float = _f(
        math.pi / 2,
        "fall angle",
        "rad",
        0.0,
        10.0,
        lo_open=True,
        hi_open=False,
        ui=(0.2, 3.2, 0.01),
        doc="|theta| at which the body counts as fallen, in (0, 10] rad",
    )
    u_max: float | None = None
    controller: ControllerMode = "full"
    posture_sign: PostureSign = "working"
    saturation: Saturation = "clip"
    balance: BalanceLaw = "cl"

    def __post_init__(self) -> None:
        _validate(self)
        if self.u_max is not None:
            if isinstance(self.u_max, bool) or not isinstance(self.u_max, (int, float)):
                raise ValueError(f"u_max must be a positive number or null, got {self.u_max!r}")
            if not (math.isfinite(self.u_max) and self.u_max > 0):
                raise ValueError(
                    f"u_max = {self.u_max!r} is not allowed: the input bound must be a positive "
                    "finite number in N m, or null for unbounded inputs"
                )
            object.__setattr__(self, "u_max", float(self.u_max))
        for name, allowed in (
            ("controller", CONTROLLER_MODES),
            ("posture_sign", POSTURE_SIGNS),
            ("saturation", SATURATIONS),
            ("balance", BALANCE_LAWS),
        ):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"{name} = {value!r} is not allowed; choose one of {', '.join(allowed)}")

    def replace(self, **changes: Any) -> SimConfig:
        return dataclasses.replace(self, **changes)


PARAM_GROUPS: dict[str, type] = {"robot": RobotParams, "gains": Gains, "sim": SimConfig}

U_MAX_SPEC = FieldSpec(
    name="u_max",
    label="input bound u_max",
    unit="N m",
    lo=0.0,
    hi=math.inf,
    lo_open=True,
    hi_open=True,
    ui_min=0.5,
    ui_max=300.0,
    step=0.5,
    doc="the bound on |u1| and |u2|, must be positive (or null for unbounded)",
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
