r"""What defines a hop: the touchdown state, the numerical options and the problem.

These are the immutable inputs every engine takes (:mod:`slipgait.hybrid.engine`).  Units: SI
and radians; angles absolute from the vertical, positive when the link's distal end tilts
toward +x (the direction of travel), links numbered from the foot up (docs/method.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from slipgait.control.flight import FlightProfile
from slipgait.control.sync import SyncGains
from slipgait.errors import ConfigError
from slipgait.models.chain import PlanarChain
from slipgait.schema import one_of, option, validate, within

__all__ = [
    "TouchdownState",
    "SimulationOptions",
    "HopProblem",
    "validate_touchdown",
    "state_labels",
]


def _finite_vector(name: str, values, n: int) -> tuple[float, ...]:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise ConfigError(name, f"expected {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, "values must be finite (no NaN or infinity)")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class TouchdownState:
    """Biped state at touchdown: foot on the ground at rest (no impact).

    Attributes
    ----------
    theta : tuple of float
        Absolute link angles q, rad (from the vertical, + tilts forward).
    dtheta : tuple of float
        Angular rates q', rad/s.
    """

    theta: tuple[float, ...]
    dtheta: tuple[float, ...]

    @property
    def q(self) -> np.ndarray:
        return np.array(self.theta)

    @property
    def dq(self) -> np.ndarray:
        return np.array(self.dtheta)

    @property
    def vector(self) -> np.ndarray:
        """(theta, dtheta) as one array, shape (2 n,)."""
        return np.array(tuple(self.theta) + tuple(self.dtheta))

    @classmethod
    def from_vector(cls, x) -> TouchdownState:
        x = np.asarray(x, dtype=float)
        n = x.size // 2
        return cls(tuple(float(v) for v in x[:n]), tuple(float(v) for v in x[n:]))

    @classmethod
    def table2(cls) -> TouchdownState:
        """Table 2 as printed with the signs the paper's Fig. 4 suggests: (pi/10, -pi/6, pi/8)
        rad, (16.7, -13.7, 0) rad/s.  Its stance ends in a singular zero dynamics (README)."""
        return cls((math.pi / 10, -math.pi / 6, math.pi / 8), (16.7, -13.7, 0.0))

    @classmethod
    def default(cls) -> TouchdownState:
        """The default touchdown state (README): Table 2's shank and thigh angles with the torso
        angle and rates of a near-periodic hop (a least-squares search on eq. 11)."""
        return cls(
            theta=(math.pi / 10, -math.pi / 6, 0.03136617),
            dtheta=(5.66456176, -11.64163019, 7.8880453),
        )


def state_labels(n: int, prefix: str = "") -> list[str]:
    """``theta1..n, dtheta1..n`` (with ``prefix``): names of a touchdown state's entries."""
    return [f"{prefix}theta{i + 1}" for i in range(n)] + [
        f"{prefix}dtheta{i + 1}" for i in range(n)
    ]


@dataclass(frozen=True)
class SimulationOptions:
    """Numerical settings of the hybrid simulation (TOML section ``[simulation]``).

    ``contact_tolerance``: a foot that lands at rest (eq. 11) touches the ground tangentially,
    at the bottom of a smooth minimum of its height, so without a tolerance an arbitrarily small
    perturbation decides between landing and flying on.  ``engine`` chooses the backend
    (:mod:`slipgait.engines`): ``"fast"``, the compiled path (numba kernels and a compiled DOP853
    taking the same steps as scipy's), or ``"reference"``, numpy kernels with scipy's
    ``solve_ivp``; the two agree to 1e-8 on every trajectory column (tests/test_fast.py).
    """

    SECTION: ClassVar[str] = "simulation"

    rtol: float = option(
        1e-11, unit="1", doc="relative tolerance of the integrator", check=within(1e-13, 1e-2)
    )
    atol: float = option(
        1e-12, unit="1", doc="absolute tolerance of the integrator", check=within(1e-16, 1e-2)
    )
    max_step: float = option(
        1e-3,
        unit="s",
        doc="largest integrator step (no event is stepped over)",
        check=within(1e-5, 0.05, "s"),
    )
    max_stance_time: float = option(
        0.5, unit="s", doc="stance time limit (no takeoff -> failure)", check=within(1e-4, 5.0)
    )
    max_flight_time: float = option(
        1.0, unit="s", doc="flight time limit (no touchdown -> failure)", check=within(1e-4, 10.0)
    )
    singular_tolerance: float = option(
        1e-3,
        unit="1",
        doc="stop when sigma_min/sigma_max of the decoupling matrix is below this (eq. 33)",
        check=within(1e-12, 1.0),
    )
    max_joint_rate: float = option(
        300.0,
        unit="rad/s",
        doc="stop when a joint rate exceeds this (diverging zero dynamics)",
        check=within(1e-3, 1e5),
    )
    contact_tolerance: float = option(
        1e-4,
        unit="m",
        doc="a foot whose lowest point in flight comes this close to the ground lands there",
        check=within(1e-12, 0.01),
    )
    method: str = option(
        "DOP853",
        unit="-",
        doc='integrator of the reference engine (scipy solve_ivp; the fast engine is "DOP853")',
        check=one_of("DOP853", "RK45", "RK23", "Radau", "BDF", "LSODA"),
    )
    engine: str = option(
        "fast",
        unit="-",
        doc='"fast" (compiled) or "reference" (numpy kernels, scipy solve_ivp)',
        check=lambda v: None if v.strip() else "must name an engine",
    )

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class HopProblem:
    """Everything that defines one hop.

    Attributes
    ----------
    chain : PlanarChain
    stiffness_per_mass : float
        k/m of the SLIP, N/(kg m) (Table 1: 3000).
    gains : SyncGains
    touchdown : TouchdownState
        Initial state of the hop (default: :meth:`TouchdownState.default`, a state that hops;
        Table 2 as printed is :meth:`TouchdownState.table2`).
    target : TouchdownState or None
        Desired next-touchdown state for the flight profile; ``None`` means ``touchdown``
        (a periodic hop).
    flight_time : float or None
        s; ``None`` derives it from the ballistic CoM (``control.flight.ballistic_flight_time``).
    options : SimulationOptions
    profile : FlightProfile
        The shape of the flight plan (the paper's cubic by default).
    flight_time_offset : float
        s, added to the flight time of the plan (a hop-to-hop feedback's adjustment).
    ground_height : float
        m, height of the ground the flight lands on above the ground it took off from (a
        step; the controller does not know it unless ``planned_ground_height`` says so).
    planned_ground_height : float
        m, the height (above the takeoff ground) that a planned landing aims the foot at: the
        perceived height of the next foothold (a robot that sees the step).  0: the takeoff
        ground, as when the step is unknown.
    rest_length_scale : float
        The SLIP's rest length over the touchdown rho (1: the spring unloaded at touchdown,
        eqs. 16-19; above 1 it starts compressed: a preload that adds energy to the stance).
    landing_vx : float
        m/s, the foot's horizontal velocity at a planned landing (with ``landing_speed``).
    landing_speed : float or None
        None: the paper's flight plan (the target posture at the ballistic flight time).  A
        number (m/s, >= 0): the planned landing: at takeoff the plan's flight time and its
        target shank and thigh rates are corrected (Newton on the flight to the plan's end) so
        that the foot reaches the takeoff ground at the plan's end moving straight down at this
        speed (0: at rest, no impact); the touchdown is then the plan's end, not a grazing
        contact (README, "Sustained hopping").
    """

    chain: PlanarChain
    stiffness_per_mass: float = 3000.0
    gains: SyncGains = SyncGains()
    touchdown: TouchdownState = field(default_factory=TouchdownState.default)
    target: TouchdownState | None = None
    flight_time: float | None = None
    options: SimulationOptions = SimulationOptions()
    profile: FlightProfile = FlightProfile()
    flight_time_offset: float = 0.0
    ground_height: float = 0.0
    planned_ground_height: float = 0.0
    landing_speed: float | None = None
    landing_vx: float = 0.0
    rest_length_scale: float = 1.0

    def __post_init__(self) -> None:
        for name, value, bound in (
            ("flight.time_offset", self.flight_time_offset, 0.2),
            ("ground_height", self.ground_height, 0.1),
            ("planned_ground_height", self.planned_ground_height, 0.1),
        ):
            if not (
                isinstance(value, (int, float)) and math.isfinite(value) and abs(value) <= bound
            ):
                raise ConfigError(name, f"must be a finite number within +-{bound}, got {value!r}")
        s = self.rest_length_scale
        if not (isinstance(s, (int, float)) and math.isfinite(s) and 0.8 <= s <= 1.2):
            raise ConfigError("slip.rest_length_scale", f"must lie in [0.8, 1.2], got {s!r}")
        if not (math.isfinite(self.landing_vx) and abs(self.landing_vx) <= 2):
            raise ConfigError(
                "control.landing_vx", f"must lie in [-2, 2] m/s, got {self.landing_vx!r}"
            )
        v = self.landing_speed
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 2):
            raise ConfigError("control.landing_speed", f"must lie in [0, 2] m/s, got {v!r}")
        if self.profile.resolved == "cubic" and any(self.profile.early + self.profile.late):
            raise ConfigError(
                "flight.early_offset",
                'only the quintic profile has offsets (flight.profile = "quintic")',
            )
        k = self.stiffness_per_mass
        if not (isinstance(k, (int, float)) and math.isfinite(k) and 0 < k <= 1e7):
            raise ConfigError(
                "slip.stiffness_per_mass",
                f"must be a positive number up to 1e7 N/(kg m), got {k!r}",
            )
        if self.flight_time is not None and not (
            math.isfinite(self.flight_time) and self.flight_time > 0
        ):
            raise ConfigError("flight.duration", f"must be positive, got {self.flight_time!r}")
        validate_touchdown(self.chain, self.touchdown, "touchdown")
        if self.target is not None:
            validate_touchdown(self.chain, self.target, "target", need_compression=False)

    @property
    def flight_target(self) -> TouchdownState:
        return self.touchdown if self.target is None else self.target


def validate_touchdown(
    chain: PlanarChain,
    td: TouchdownState,
    name: str = "touchdown",
    need_compression: bool = True,
) -> None:
    """Raise ConfigError if ``td`` is not a possible touchdown of ``chain``.

    Checks: finite values of the right length; every joint above the ground (foot at y = 0);
    and, for the start of a stance, the CoM moving toward the foot (rho' < 0) so that the SLIP
    spring compresses.
    """
    n = chain.n
    q = np.array(_finite_vector(f"{name}.theta", td.theta, n))
    dq = np.array(_finite_vector(f"{name}.dtheta", td.dtheta, n))
    heights = chain.joint_positions(q)[1:, 1]
    if np.any(heights <= 0):
        i = int(np.argmax(heights <= 0))
        raise ConfigError(
            f"{name}.theta",
            f"the body is below the ground (joint {i + 1} at height {heights[i]:.4g} m)",
        )
    if need_compression:
        _, _, drho, _ = chain.polar(q, dq)
        if not drho < 0:
            raise ConfigError(
                f"{name}.dtheta",
                f"the CoM moves away from the foot (rho' = {drho:.4g} m/s >= 0): no stance",
            )
