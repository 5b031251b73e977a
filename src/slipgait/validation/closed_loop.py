r"""The controller itself in MuJoCo: :class:`~slipgait.control.hopper.HoppingController` on
MuJoCo's state, hop after hop, on MuJoCo's own contact.

The biped is the MJCF export of :mod:`slipgait.validation.mjcf` with the free foot (slides x,
z, then the relative hinges; a 10-micrometre sphere on the ground).  At every control instant
the runner reads MuJoCo's state and nothing else:

* link angles and rates ``q = S qpos[2:]``, ``q' = S qvel[2:]`` (absolute, ``S``
  lower-triangular ones), with optional Gaussian sensor noise (``noise_theta`` rad,
  ``noise_dtheta`` rad/s, fresh at each reading);
* the foot's position and velocity (``qpos[:2]``, ``qvel[:2]``);
* the foot's contact flag, from MuJoCo's contact force on the foot sphere (the sum of the
  normal forces of its contacts, ``mj_contactForce``) through the controller's
  :class:`~slipgait.control.hopper.ContactSensor` (a Schmitt trigger: 0.5 N on, 6 % of the
  robot's weight, so that a foot grazing the ground at the end of a flight that lands it at
  rest is not a touchdown; 0.05 N off, held 1 ms).

and writes the controller's two joint torques into the knee and hip motors.  The control rate
is every MuJoCo step by default, or ``control_rate`` Hz with the torque held in between
(zero-order hold; the rate must divide MuJoCo's); ``delay_steps`` MuJoCo steps pass between a
reading and its torque (the torque before the first one arrives is the first one);
``torque_limit`` clips each torque.  MuJoCo integrates with RK4 at ``timestep`` (5e-4 s by
default: a 2 kHz control loop; README, "Independent validation in MuJoCo", for the step's
effect) and its state after each step is brought up to date (``mj_forward``) before it is
read, so the contact force read belongs to the state read.

What is measured, per hop (hop ``k`` runs from the controller's touchdown ``k`` to touchdown
``k + 1``; the numbers are MuJoCo's, the references the controller's own):

* **stance CoM vs SLIP**: ``|c - (r sin phi, r cos phi)|`` with ``c`` MuJoCo's CoM
  (``subtree_com``) relative to the foot joint (what eqs. 18-19 control) and ``(r, phi)`` the
  controller's SLIP, at every MuJoCo step of the SLIP's stance; also relative to the foothold
  at the touchdown (the soft contact lets the foot sink and creep);
* **ground force vs SLIP spring force**: ``|F_mujoco - F_slip|`` (the contact force on the foot
  against ``k (r0 - r)`` along the SLIP's leg), RMS over the stance, relative to the SLIP's
  peak force;
* **touchdown timing**: the sensed touchdown minus the flight plan's end;
* **foot slip**: the largest displacement of the foot's contact point along the ground in
  stance from where it landed (the sphere's rolling, ``radius x`` shank rotation, removed);
* speed (step over cycle time), peak torques, the feedback's adjustments.

Failures end the run: ``fall`` (a joint of the body at or below the ground, the torso beyond
90 degrees), ``slip`` (the contact point sliding farther than ``slip_failure`` in a stance),
``stumble`` (a touchdown before ``min_flight_fraction`` of the planned flight), ``lost`` (a
phase longer than ``max_phase_factor`` times its plan), ``controller`` (the controller cannot
plan a flight or its decoupling matrix is singular), ``diverged`` (MuJoCo's state is not
finite).  Completed hops are never lost: each is handed to ``on_hop`` as soon as it ends.

Units: SI, radians; forces are those of the ground on the foot, (x, vertical).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from slipgait.control.hopper import ContactSensor, HopperGains, HoppingController, NominalGait
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.hybrid.problem import HopProblem
from slipgait.models.chain import PlanarChain
from slipgait.validation.mjcf import (
    CONTACT_PRESETS,
    ContactParameters,
    Terrain,
    chain_to_mjcf,
    relative_map,
    terrain_window,
)
from slipgait.validation.mujoco_replay import load_mujoco, to_relative

__all__ = [
    "ClosedLoopSettings",
    "ClosedLoopRun",
    "HOP_COLUMNS",
    "run_closed_loop",
    "closed_loop_summary",
    "landing_planner",
    "render_frames",
]


@dataclass(frozen=True)
class ClosedLoopSettings:
    """Settings of the closed-loop run in MuJoCo.

    Attributes
    ----------
    timestep : float
        s, MuJoCo's RK4 step (at most 1e-3 s, and at most half the contact's time constant).
    contact : ContactParameters
        Foot sphere, friction and soft-contact parameters (``CONTACT_PRESETS``: ``default``,
        MuJoCo's own, is the headline; ``stiff`` the replay's hard contact).
    contact_name : str
        The preset's name, for the records.
    control_rate : float or None
        Hz; None: every MuJoCo step.  Otherwise 1 / (rate * timestep) must be an integer.
    delay_steps : int
        MuJoCo steps between a reading and the torque computed from it.
    torque_limit : float or None
        N m, each joint torque clipped to +-limit.
    noise_theta, noise_dtheta : float
        rad, rad/s: standard deviations of the sensor noise on the angles and rates.
    seed : int
        Seed of the sensor noise.
    terrain : Terrain or None
        Tiles at different heights (``None``: flat ground).
    sensor_on, sensor_off, sensor_hold : float
        N, N, s: the contact sensor's thresholds and hold (:class:`ContactSensor`).
    slip_failure : float
        m, a stance whose contact point slides farther has slipped (failure).
    min_flight_fraction : float
        A touchdown before this fraction of the planned flight is a stumble.
    max_phase_factor : float
        A flight longer than this times its plan, or a stance this times the SLIP's, is lost.
    record_hops : int
        Hops whose time series are kept for the figures (the first ones).
    animation_seconds, animation_fps : float
        The stretch of the run (from the start) kept as frames for the animation.
    settle_landing : bool
        The planned landing also brings the foot's acceleration to zero at the plan's end
        (:func:`landing_planner` ``settle``; quintic profiles only).
    """

    timestep: float = 5e-4
    contact: ContactParameters = CONTACT_PRESETS["default"]
    contact_name: str = "default"
    control_rate: float | None = None
    delay_steps: int = 0
    torque_limit: float | None = None
    noise_theta: float = 0.0
    noise_dtheta: float = 0.0
    seed: int = 0
    terrain: Terrain | None = None
    sensor_on: float = 0.5
    sensor_off: float = 0.05
    sensor_hold: float = 1e-3
    slip_failure: float = 5e-3
    min_flight_fraction: float = 0.5
    max_phase_factor: float = 3.0
    record_hops: int = 6
    animation_seconds: float = 2.0
    animation_fps: float = 30.0
    settle_landing: bool = False

    def __post_init__(self) -> None:
        dt = self.timestep
        # 1e-6 s: 500 x finer than the default; a finer step only multiplies the work
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 1e-6 <= dt <= 1e-3):
            raise ConfigError("--timestep", f"must lie in [1e-06, 0.001] s, got {dt!r}")
        if 2 * dt > self.contact.time_constant:
            raise ConfigError(
                "--timestep",
                f"the contact's time constant {self.contact.time_constant:g} s must be at least "
                f"twice the timestep {dt:g} s (--contact {self.contact_name})",
            )
        if self.control_rate is not None:
            r = self.control_rate
            # below 10 Hz a 0.2 s hop sees two commands: no controller (and 1e-300 Hz, none)
            if not (isinstance(r, (int, float)) and math.isfinite(r) and r >= 10.0):
                raise ConfigError("--control-rate", f"must be a rate of at least 10 Hz, got {r!r}")
            m = 1.0 / (r * dt)
            if m < 1 - 1e-9 or abs(m - round(m)) > 1e-6:
                raise ConfigError(
                    "--control-rate",
                    f"{r:g} Hz must divide MuJoCo's rate {1 / dt:g} Hz (timestep {dt:g} s)",
                )
        if not (isinstance(self.delay_steps, int) and 0 <= self.delay_steps <= 1000):
            raise ConfigError(
                "--delay", f"must be an integer in [0, 1000], got {self.delay_steps!r}"
            )
        if self.torque_limit is not None and not (
            math.isfinite(self.torque_limit) and self.torque_limit > 0
        ):
            raise ConfigError("--torque-limit", f"must be positive, got {self.torque_limit!r}")
        for name in ("noise_theta", "noise_dtheta"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 <= v <= 1.0):
                raise ConfigError("--sensor-noise", f"{name}: must lie in [0, 1], got {v!r}")
        for name in ("slip_failure", "animation_fps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"mujoco.{name}", f"must be positive, got {v!r}")
        if not (0 < self.min_flight_fraction < 1):
            raise ConfigError("mujoco.min_flight_fraction", "must lie in (0, 1)")
        if not self.max_phase_factor > 1:
            raise ConfigError("mujoco.max_phase_factor", "must be > 1")

    @property
    def steps_per_control(self) -> int:
        if self.control_rate is None:
            return 1
        return int(round(1.0 / (self.control_rate * self.timestep)))

    def as_dict(self) -> dict:
        return {
            "integrator": "RK4",
            "timestep_s": self.timestep,
            "control_rate_hz": 1.0 / (self.steps_per_control * self.timestep),
            "control_every_steps": self.steps_per_control,
            "zero_order_hold": self.steps_per_control > 1,
            "delay_steps": self.delay_steps,
            "delay_s": self.delay_steps * self.timestep,
            "torque_limit_Nm": self.torque_limit,
            "sensor_noise": {"theta_rad": self.noise_theta, "dtheta_rad_s": self.noise_dtheta},
            "seed": self.seed,
            "contact": {"preset": self.contact_name, **self.contact.describe()},
            "contact_sensor": {
                "on_N": self.sensor_on,
                "off_N": self.sensor_off,
                "off_hold_s": self.sensor_hold,
            },
            "terrain": None if self.terrain is None else self.terrain.describe(),
            "slip_failure_m": self.slip_failure,
            "min_flight_fraction": self.min_flight_fraction,
            "max_phase_factor": self.max_phase_factor,
            "settle_landing": self.settle_landing,
        }


HOP_COLUMNS = (
    "hop",
    "gait_speed_m_s",
    "t_touchdown_s",
    "theta1",
    "theta2",
    "theta3",
    "dtheta1",
    "dtheta2",
    "dtheta3",
    "deviation",
    "touchdown_foot_speed_m_s",
    "stance_time_s",
    "slip_stance_time_s",
    "takeoff_cause",
    "flight_time_s",
    "planned_flight_time_s",
    "touchdown_time_error_s",
    "step_length_m",
    "speed_m_s",
    "ground_m",
    "com_vs_slip_max_m",
    "com_vs_slip_rms_m",
    "com_vs_slip_foothold_rms_m",
    "force_error_rms_N",
    "slip_force_peak_N",
    "force_error_rms_rel",
    "contact_force_peak_N",
    "foot_slip_m",
    "foot_sink_max_m",
    "peak_abs_tau_knee_Nm",
    "peak_abs_tau_hip_Nm",
    "stiffness_scale",
    "flight_time_offset_s",
    "feedback_adjustment_norm",
    "angular_momentum_touchdown",
    "angular_momentum_takeoff",
)
"""Columns of ``hops.csv``, one row per completed hop (units in the names; angles rad, rates
rad/s; ``deviation`` is the 2-norm of the touchdown state minus the gait's, the state as the
feedback saw it; the angular momenta, kg m^2/s, are about the CoM, from MuJoCo's state at the
controller's touchdown and takeoff: the synchronized stance keeps it in our model)."""


@dataclass
class ClosedLoopRun:
    """Result of :func:`run_closed_loop`.

    Attributes
    ----------
    hops_completed : int
    failure : dict or None
        ``kind``, ``time_s``, ``hop``, ``message``.
    records : list of dict
        One per completed hop, :data:`HOP_COLUMNS`.
    series : dict of ndarray
        The first ``record_hops`` hops at every MuJoCo step: ``t``, ``q`` (m, 3),
        ``q_plan`` (prescribed joints' plan in flight, NaN in stance), ``foot`` (m, 2),
        ``com_rel`` (CoM minus foot joint), ``slip_point`` (NaN in flight), ``grf``,
        ``slip_force``, ``stance`` (controller's phase), ``contact`` (the sensed flag), ``tau``.
    frames : dict
        ``t``, ``qpos`` (MuJoCo's) and ``points`` (world x-z of foot, knee, hip, head) at the
        animation's frame times.
    totals : dict
        Sums over every stance (for the RMS of the whole run) and peaks.
    sim_time_s, wall_time_s : float
    xml : str
        The model that ran.
    """

    hops_completed: int
    failure: dict | None
    records: list
    series: dict
    frames: dict
    totals: dict
    sim_time_s: float
    wall_time_s: float
    xml: str
    settings: ClosedLoopSettings
    gains: HopperGains = field(default_factory=HopperGains)
    events: list = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.nan


def landing_planner(base: HopProblem, settle: bool = False) -> Callable:
    """The planned landing of a controller that runs on a measured state: the controller's
    ``landing`` hook (:class:`~slipgait.control.hopper.HoppingController`).

    At a takeoff, from the measured state (q, q'), the foot's height above the ground it last
    touched ``h0`` and its velocity ``v0``: the flight time and the target shank and thigh
    rates such that at the plan's end the foot is on that ground moving at the commanded
    velocity (vx, -speed).  The rule of :meth:`slipgait.hybrid.engine.Engine.planned_landing`
    (the chord method on the flight to the plan's end, integrated by the configured engine, to
    1e-10 m and m/s, restarted once with a fresh Jacobian; a plan within 1e-5 is accepted),
    with the foot's measured initial state: the free chain's flight is invariant under a
    uniform velocity, so the foot at the plan's end is our model's (foot at rest at takeoff)
    plus ``h0 + v0 T``, and the conditions are ``y_model(T) = -h0 - v0_y T``,
    ``v_model(T) = (vx, -speed) - v0``.  (The engine's own method takes the foot at rest on
    the ground, as it is in our simulation; with ``h0 = v0 = 0`` this is that method.)

    ``settle``: for a quintic profile, also the foot's acceleration at the plan's end zero
    (two more conditions, ``a_f(T) = 0`` from the plan's flight dynamics, eqs. 8-10; two more
    unknowns, the shank's and thigh's late offsets of the profile): the foot then arrives at
    a constant velocity, so that a contact sensed a control step early or late meets the
    ground at the planned velocity (with the gait's plan the foot decelerates horizontally at
    ~400 m/s^2 at its end: 0.2 m/s per 0.5 ms step).  The hook then returns the profile too.
    Where no settled plan is found, or its swing meets the ground between 10 and 90 % of the
    flight (the late offsets lower the foot at three quarters of it; at takeoff the foot may
    still be in a soft ground), the plain landing is planned.
    """
    from slipgait.control.flight import FlightDynamics, plan_flight
    from slipgait.engines import get_engine
    from slipgait.hybrid.guards import GS_PLAN_END
    from slipgait.models.layout import FLIGHT, state_labels, touchdown_layout

    engine = get_engine(base.options.engine)
    chain = base.chain
    n = chain.n

    def plan(q, dq, foot_height, foot_velocity, target, offset, landing, profile, flight_time):
        vx, speed = landing
        v0 = np.asarray(foot_velocity, dtype=float)
        want_v = np.array([vx, -speed]) - v0
        y0 = FLIGHT.empty()
        y0[FLIGHT.q_top], y0[FLIGHT.dq_top] = q[-1], dq[-1]
        tq = np.asarray(target[:n], dtype=float)
        m = n

        def shape(z):
            if m == n:
                return profile
            return replace(profile, late=tuple(np.asarray(profile.late) + z[n:]))

        def trial(z):
            tdq = np.array(target[n:], dtype=float)
            tdq[: n - 1] += z[1:n]
            return tdq, offset + z[0]

        def miss(z):
            tdq, off = trial(z)
            prof = shape(z)
            problem = replace(base, profile=prof, flight_time=None)
            pl = plan_flight(chain, q, dq, tq, tdq, prof, flight_time, off)
            if pl is None:
                raise SimulationFailure(
                    "no_flight", "flight", 0.0, "no ballistic flight", np.r_[q, dq],
                    state_labels(touchdown_layout(len(q))),
                )  # fmt: skip
            raw = engine.integrate(
                problem, engine.flight_model(problem, pl), GS_PLAN_END, 0.0, y0, pl.duration
            )
            if raw.status != 0:
                raise SimulationFailure(
                    "no_landing", "flight", 0.0, "the flight to the plan's end failed", y0,
                    state_labels(FLIGHT),
                )  # fmt: skip
            if m > n:  # a reshaped swing must clear the ground (sampled on the solver's steps)
                early = (raw.t > 0.1 * pl.duration) & (raw.t < 0.9 * pl.duration)
                low = raw.y[FLIGHT.foot][1][early] + foot_height + v0[1] * raw.t[early]
                if low.size and float(np.min(low)) < 0.0:
                    raise SimulationFailure(
                        "no_landing", "flight", 0.0, "the settled swing meets the ground", y0,
                        state_labels(FLIGHT),
                    )  # fmt: skip
            y = raw.y[:, -1]
            height = y[FLIGHT.foot][1] + foot_height + v0[1] * pl.duration
            out = [[height], y[FLIGHT.foot_v] - want_v]
            if m > n:  # the foot's acceleration at the plan's end, in km/s^2 (of order 1)
                out.append(1e-3 * FlightDynamics(chain, pl).solve(pl.duration, y)[3])
            return np.concatenate(out), pl.duration

        def chord():
            z = np.zeros(m)
            f, tf = miss(z)
            h = np.array([1e-7] + [1e-6] * (n - 1) + [1e-5] * (m - n))
            for _ in range(2):  # the chord method; once more with a fresh Jacobian if it stalls
                jac = np.column_stack(
                    [(miss(z + h[k] * np.eye(m)[k])[0] - f) / h[k] for k in range(m)]
                )
                for _ in range(8):
                    if np.max(np.abs(f)) < 1e-10:
                        break
                    try:
                        z = z - np.linalg.solve(jac, f)
                    except np.linalg.LinAlgError:
                        break
                    f, tf = miss(z)
                if np.max(np.abs(f)) < 1e-10:
                    break
            # 10 micrometres and micrometres per second: below what MuJoCo's contact resolves (the
            # foot sinks 15 micrometres into the firm contact, millimetres into the default one)
            if not np.max(np.abs(f)) < 1e-5:
                raise SimulationFailure(
                    "no_landing",
                    "flight",
                    0.0,
                    f"no flight plan lands the foot at ({vx:g}, {-speed:g}) m/s (miss "
                    f"{np.max(np.abs(f)):.2g} m, m/s)",
                    np.r_[q, dq],
                    state_labels(touchdown_layout(len(q))),
                )
            tdq, _ = trial(z)
            if m > n:
                return np.concatenate((tq, tdq)), tf, shape(z)
            return np.concatenate((tq, tdq)), tf

        if settle and profile.resolved == "quintic":
            m = n + 2
            try:
                return chord()
            except (SimulationFailure, ConfigError):  # no settled plan: the plain landing
                m = n
        return chord()

    return plan


def _foot_force(mujoco, model, data, foot_geom: int, buf: np.ndarray) -> tuple[np.ndarray, float]:
    """Contact force of the ground on the foot (world x, z) and the sum of its normal
    components, N."""
    total = np.zeros(3)
    normal = 0.0
    for i in range(data.ncon):
        c = data.contact[i]
        if foot_geom != c.geom1 and foot_geom != c.geom2:
            continue
        mujoco.mj_contactForce(model, data, i, buf)
        normal += buf[0]
        f = c.frame.reshape(3, 3).T @ buf[:3]  # the force of geom1 on geom2, world frame
        total += -f if c.geom1 == foot_geom else f
    return total[[0, 2]], normal


class _HopStats:
    """Accumulators of one hop (from its touchdown)."""

    def __init__(self, foot: np.ndarray, q1: float, ground: float) -> None:
        self.foothold = foot.copy()
        self.q1 = q1
        self.ground = ground
        self.n = 0
        self.com_sq = self.com_max = self.com_foot_sq = 0.0
        self.force_sq = self.force_peak = self.slip_peak = 0.0
        self.foot_slip = self.sink = 0.0
        self.peak_tau = np.zeros(2)


def _failure(kind: str, t: float, hop: int, message: str) -> dict:
    return {"kind": kind, "time_s": t, "hop": hop, "message": message}


def run_closed_loop(
    chain: PlanarChain,
    gaits: NominalGait | Callable[[int], NominalGait],
    hops: int,
    settings: ClosedLoopSettings | None = None,
    gains: HopperGains | None = None,
    on_hop: Callable[[dict], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
    landing: Callable | None = None,
) -> ClosedLoopRun:
    """Run :class:`HoppingController` on MuJoCo's state for ``hops`` hops (module docstring).

    Starts at gait 0's touchdown state with the foot at rest on the ground at x = 0.
    ``on_hop(record)`` receives each completed hop's record (a row of ``hops.csv``) as soon
    as it ends; ``progress(done, total)`` after each hop.  ``landing``: the controller's
    landing planner (:func:`landing_planner`), needed by a feedback that plans its landings.
    """
    if hops < 1:
        raise ConfigError("--hops", f"must be at least 1, got {hops}")
    mujoco = load_mujoco()
    settings = ClosedLoopSettings() if settings is None else settings
    gains = HopperGains() if gains is None else gains
    gait_of = gaits if callable(gaits) else (lambda k, g=gaits: g)
    n = chain.n
    dt = settings.timestep
    terrain = settings.terrain
    xml = chain_to_mjcf(chain, foot="free", contact=settings.contact, timestep=dt, terrain=terrain)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    foot_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "foot")
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, chain.links[0].name)
    knee_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, chain.links[1].name)
    hip_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, chain.links[-1].name)
    top_length = float(chain.length[-1])
    radius = settings.contact.foot_radius
    s_map = relative_map(n)
    g0 = gait_of(0)
    x0 = g0.touchdown
    ground0 = 0.0 if terrain is None else terrain.height_at(0.0)
    data.qpos[:] = np.r_[0.0, ground0, to_relative(x0[:n])]
    data.qvel[:] = np.r_[0.0, 0.0, to_relative(x0[n:])]
    tiles = None
    if terrain is not None:
        tiles, data.mocap_pos[:] = terrain_window(terrain, 0.0, radius)
    mujoco.mj_forward(model, data)

    controller = HoppingController(chain, gait_of, gains, landing=landing)
    sensor = ContactSensor(settings.sensor_on, settings.sensor_off, settings.sensor_hold)
    sensor.reset(True)
    controller.reset(0.0, x0[:n], x0[n:], data.qpos[:2].copy())
    rng = np.random.default_rng(settings.seed)
    every = settings.steps_per_control
    delay = settings.delay_steps
    limit = settings.torque_limit
    queue: deque = deque()
    buf = np.zeros(6)

    records: list[dict] = []
    rec = {k: [] for k in ("t", "q", "q_plan", "foot", "com_rel", "slip_point", "grf",
                           "slip_force", "stance", "contact", "tau")}  # fmt: skip
    frames = {"t": [], "qpos": [], "mocap": [], "points": []}
    next_frame = 0.0
    frame_dt = 1.0 / settings.animation_fps
    totals = {
        "stance_samples": 0,
        "com_sq": 0.0,
        "com_max": 0.0,
        "com_foot_sq": 0.0,
        "force_sq": 0.0,
        "force_rel_sq_weighted": 0.0,
        "slip_force_peak": 0.0,
        "peak_tau": np.zeros(2),
        "foot_slip_max": 0.0,
    }
    stats = _HopStats(data.qpos[:2].copy(), float(x0[0]), ground0)
    n_events = len(controller.events)
    failure = None
    current = None
    step = 0
    wall0 = time.perf_counter()
    grf, fn = _foot_force(mujoco, model, data, foot_geom, buf)
    contact = sensor.update(data.time, fn)
    max_stance = settings.max_phase_factor * max(controller.events[0]["slip_stance_time_s"], 1e-3)
    recording = True
    while True:
        t = data.time
        # ---- the controller: MuJoCo's state (with sensor noise) and contact flag only
        if step % every == 0:
            q = s_map @ data.qpos[2:]
            dq = s_map @ data.qvel[2:]
            if settings.noise_theta:
                q = q + rng.normal(0.0, settings.noise_theta, n)
            if settings.noise_dtheta:
                dq = dq + rng.normal(0.0, settings.noise_dtheta, n)
            try:
                u = controller.torques(t, q, dq, data.qpos[:2], data.qvel[:2], contact)
            except (SimulationFailure, ConfigError, np.linalg.LinAlgError) as exc:
                failure = _failure("controller", t, controller.hop, str(exc))
                break
            queue.append((step + delay, np.asarray(u, dtype=float)))
            if current is None:
                current = queue[0][1]
        while queue and queue[0][0] <= step:
            current = queue.popleft()[1]
        tau = current if limit is None else np.clip(current, -limit, limit)
        data.ctrl[:] = tau
        # ---- events of the controller (it decides its phases from the measurement)
        if len(controller.events) > n_events:
            for ev in controller.events[n_events:]:
                if ev["kind"] == "touchdown":
                    failure = _close_hop(
                        controller, ev, stats, records, data, totals, settings, on_hop
                    )
                    if failure is not None:
                        break
                    if progress is not None:
                        progress(len(records), hops)
                    foot_now = data.qpos[:2].copy()
                    ground = 0.0 if terrain is None else terrain.height_at(foot_now[0])
                    stats = _HopStats(foot_now, float(s_map[0] @ data.qpos[2:]), ground)
                    max_stance = settings.max_phase_factor * max(ev["slip_stance_time_s"], 1e-3)
                    if len(records) >= settings.record_hops:
                        recording = False
            n_events = len(controller.events)
            if failure is not None or len(records) >= hops:
                break
        # ---- the terrain's window of tiles follows the foot (never the tile under it)
        if tiles is not None and step % 20 == 0:
            j, pos = terrain_window(terrain, float(data.qpos[0]), radius)
            moved = j != tiles
            if np.any(moved):
                data.mocap_pos[moved] = pos[moved]
                tiles = j
        # ---- one MuJoCo step, then its state brought up to date
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        step += 1
        t = data.time
        if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
            failure = _failure("diverged", t, controller.hop, "MuJoCo's state is not finite")
            break
        grf, fn = _foot_force(mujoco, model, data, foot_geom, buf)
        contact = sensor.update(t, fn)
        qm = s_map @ data.qpos[2:]
        foot = data.qpos[:2].copy()
        com_rel = data.subtree_com[root][[0, 2]] - data.xpos[root][[0, 2]]
        cur = controller.current
        slip_s = controller.slip_state(t) if controller.phase == "stance" else None
        in_stance = slip_s is not None and t - cur.touchdown_time <= _slip_duration(controller)
        stats.peak_tau = np.maximum(stats.peak_tau, np.abs(tau))
        point = f_slip = None
        if in_stance:
            point = np.array([slip_s[0] * math.sin(slip_s[1]), slip_s[0] * math.cos(slip_s[1])])
            f_slip = controller._stance.slip.leg_force(slip_s)
            e = float(np.hypot(*(com_rel - point)))
            e_foot = float(np.hypot(*(foot + com_rel - stats.foothold - point)))
            fe = float(np.hypot(*(grf - f_slip)))
            stats.n += 1
            stats.com_sq += e * e
            stats.com_max = max(stats.com_max, e)
            stats.com_foot_sq += e_foot * e_foot
            stats.force_sq += fe * fe
            stats.slip_peak = max(stats.slip_peak, float(np.hypot(*f_slip)))
            stats.force_peak = max(stats.force_peak, float(np.hypot(*grf)))
            moved = abs(foot[0] - stats.foothold[0] - radius * (qm[0] - stats.q1))
            stats.foot_slip = max(stats.foot_slip, moved)
            stats.sink = max(stats.sink, float(stats.foothold[1] - foot[1]))
            if moved > settings.slip_failure:
                failure = _failure(
                    "slip",
                    t,
                    controller.hop,
                    f"the foot's contact point slid {moved * 1e3:.3g} mm in stance "
                    f"(> {settings.slip_failure * 1e3:.3g} mm)",
                )
                break
        if recording:
            plan = controller.plan_state(t)
            rec["t"].append(t)
            rec["q"].append(qm)
            rec["q_plan"].append(np.full(n - 1, np.nan) if plan is None else plan[0])
            rec["foot"].append(foot)
            rec["com_rel"].append(com_rel)
            rec["slip_point"].append(np.full(2, np.nan) if point is None else point)
            rec["grf"].append(grf)
            rec["slip_force"].append(np.full(2, np.nan) if f_slip is None else f_slip)
            rec["stance"].append(controller.phase == "stance")
            rec["contact"].append(contact)
            rec["tau"].append(np.array(tau))
        if t >= next_frame - 1e-12 and t <= settings.animation_seconds:
            frames["t"].append(t)
            frames["qpos"].append(data.qpos.copy())
            frames["mocap"].append(data.mocap_pos.copy())
            frames["points"].append(chain.joint_positions(qm, foot))
            next_frame += frame_dt
        # ---- failures
        # the body's joints (knee, hip: MuJoCo's body origins) and the torso's tip
        knee, hip = data.xpos[knee_body], data.xpos[hip_body]
        head = (hip[0] + top_length * math.sin(qm[-1]), hip[2] + top_length * math.cos(qm[-1]))
        if terrain is None:
            low = min(knee[2], hip[2], head[1])
        else:
            low = min(knee[2] - terrain.height_at(knee[0]), hip[2] - terrain.height_at(hip[0]),
                      head[1] - terrain.height_at(head[0]))  # fmt: skip
        if low <= 0.0 or abs(qm[-1]) > 0.5 * math.pi:
            failure = _failure(
                "fall",
                t,
                controller.hop,
                "a joint of the body reached the ground"
                if low <= 0.0
                else "the torso pitched beyond 90 degrees",
            )
            break
        if controller.phase == "stance" and t - cur.touchdown_time > max_stance:
            failure = _failure(
                "lost", t, controller.hop, f"no takeoff within {max_stance:.4g} s of the touchdown"
            )
            break
        if controller.phase == "flight":
            tau_f = t - cur.takeoff_time
            if tau_f > settings.max_phase_factor * cur.planned_flight_time:
                failure = _failure(
                    "lost",
                    t,
                    controller.hop,
                    f"no touchdown within {settings.max_phase_factor:g} times the planned "
                    f"flight ({cur.planned_flight_time:.4g} s)",
                )
                break
            if (
                contact
                and controller.left_ground
                and (tau_f < settings.min_flight_fraction * cur.planned_flight_time)
            ):
                failure = _failure(
                    "stumble",
                    t,
                    controller.hop,
                    f"the foot touched the ground {tau_f * 1e3:.3g} ms into a flight planned "
                    f"for {cur.planned_flight_time * 1e3:.3g} ms",
                )
                break
    wall = time.perf_counter() - wall0
    series = {k: np.array(v, dtype=float) for k, v in rec.items()}
    for key in ("stance", "contact"):
        series[key] = series[key].astype(bool)
    return ClosedLoopRun(
        hops_completed=len(records),
        failure=failure,
        records=records,
        series=series,
        frames={k: np.array(v) for k, v in frames.items()},
        totals=totals,
        sim_time_s=float(data.time),
        wall_time_s=wall,
        xml=xml,
        settings=settings,
        gains=gains,
        events=controller.events,
    )


def _slip_duration(controller: HoppingController) -> float:
    st = controller._stance
    return math.inf if st is None else st.duration


def _close_hop(controller, ev, stats, records, data, totals, settings, on_hop) -> dict | None:
    """Hop ``ev["hop"] - 1`` ended at the touchdown ``ev``: its record, the run's totals."""
    k = ev["hop"] - 1
    if k < 0:
        return None
    hops_done = [e for e in controller.events if e["hop"] == k]
    td = hops_done[0]
    to = next((e for e in hops_done if e["kind"] == "takeoff"), None)
    if to is None:
        return _failure("lost", ev["time_s"], k, "a touchdown without a takeoff")
    gait = controller.gait(k)
    x = td["state"]
    n = x.size // 2
    cycle = ev["time_s"] - td["time_s"]
    step_len = float(data.qpos[0] - stats.foothold[0])
    rms = math.sqrt(stats.com_sq / stats.n) if stats.n else math.nan
    f_rms = math.sqrt(stats.force_sq / stats.n) if stats.n else math.nan
    adjust = [v for key, v in sorted(_adjustments(controller, k).items())]
    row = {
        "hop": k,
        "gait_speed_m_s": gait.speed,
        "t_touchdown_s": td["time_s"],
        **{f"theta{i + 1}": float(x[i]) for i in range(n)},
        **{f"dtheta{i + 1}": float(x[n + i]) for i in range(n)},
        "deviation": float(np.linalg.norm(x - gait.touchdown)),
        "touchdown_foot_speed_m_s": float(np.hypot(*td["foot_velocity_m_s"])),
        "stance_time_s": to["time_s"] - td["time_s"],
        "slip_stance_time_s": td["slip_stance_time_s"],
        "takeoff_cause": to["cause"],
        "flight_time_s": ev["time_s"] - to["time_s"],
        "planned_flight_time_s": to["planned_flight_time_s"],
        "touchdown_time_error_s": ev["time_s"] - to["time_s"] - to["planned_flight_time_s"],
        "step_length_m": step_len,
        "speed_m_s": step_len / cycle,
        "ground_m": stats.ground,
        "com_vs_slip_max_m": stats.com_max,
        "com_vs_slip_rms_m": rms,
        "com_vs_slip_foothold_rms_m": math.sqrt(stats.com_foot_sq / stats.n)
        if stats.n
        else math.nan,
        "force_error_rms_N": f_rms,
        "slip_force_peak_N": stats.slip_peak,
        "force_error_rms_rel": f_rms / stats.slip_peak if stats.slip_peak > 0 else math.nan,
        "contact_force_peak_N": stats.force_peak,
        "foot_slip_m": stats.foot_slip,
        "foot_sink_max_m": stats.sink,
        "peak_abs_tau_knee_Nm": float(stats.peak_tau[0]),
        "peak_abs_tau_hip_Nm": float(stats.peak_tau[1]),
        "stiffness_scale": _hop_field(controller, k, "stiffness_scale", 1.0),
        "flight_time_offset_s": _hop_field(controller, k, "flight_time_offset", 0.0),
        "feedback_adjustment_norm": float(np.linalg.norm(adjust)) if adjust else 0.0,
        "angular_momentum_touchdown": controller.chain.angular_momentum_about_com(x[:n], x[n:]),
        "angular_momentum_takeoff": controller.chain.angular_momentum_about_com(
            to["state"][:n], to["state"][n:]
        ),
    }
    records.append(row)
    totals["stance_samples"] += stats.n
    totals["com_sq"] += stats.com_sq
    totals["com_max"] = max(totals["com_max"], stats.com_max)
    totals["com_foot_sq"] += stats.com_foot_sq
    totals["force_sq"] += stats.force_sq
    totals["slip_force_peak"] = max(totals["slip_force_peak"], stats.slip_peak)
    totals["peak_tau"] = np.maximum(totals["peak_tau"], stats.peak_tau)
    totals["foot_slip_max"] = max(totals["foot_slip_max"], stats.foot_slip)
    if on_hop is not None:
        on_hop(row)
    return None


def _adjustments(controller, k: int) -> dict:
    return dict(controller.history[k].adjustments) if k < len(controller.history) else {}


def _hop_field(controller, k: int, name: str, default: float) -> float:
    if k < len(controller.history):
        return float(getattr(controller.history[k], name))
    return default


def render_frames(xml: str, qpos: np.ndarray, mocap=None, width: int = 480, height: int = 320):
    """MuJoCo's own pictures of the recorded states (offscreen ``mujoco.Renderer``), or None
    where the machine has no OpenGL context for it (the caller then draws a stick figure
    from the same states)."""
    import warnings

    mujoco = load_mujoco()
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # GLFW's warnings on a machine without a display
            renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception:  # noqa: BLE001 - no GL backend (EGL/OSMesa/GLFW) on this machine
        return None
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance = 0.6
    camera.elevation = -5.0
    camera.azimuth = 90.0
    images = []
    try:
        for k, qp in enumerate(qpos):
            data.qpos[:] = qp
            if mocap is not None and len(mocap[k]):
                data.mocap_pos[:] = mocap[k]
            mujoco.mj_forward(model, data)
            camera.lookat[:] = (qp[0], 0.0, 0.12)
            renderer.update_scene(data, camera=camera)
            images.append(renderer.render().copy())
    except Exception:  # noqa: BLE001 - a context that opened but cannot render
        return None
    finally:
        renderer.close()
    return np.array(images)


def _stats(values) -> dict:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return {"max": None, "mean": None, "min": None}
    return {"max": float(v.max()), "mean": float(v.mean()), "min": float(v.min())}


def closed_loop_summary(
    run: ClosedLoopRun, gaits: list, stabilizer: str, hops_requested: int
) -> dict:
    """The numbers of ``validation.json`` for a closed-loop run: settings, hops completed and
    the failure, per-hop touchdown timing error and speed, stance CoM vs SLIP (max, RMS over
    every stance sample of the run), ground force vs the SLIP spring force (RMS over every
    stance sample, relative to the largest SLIP force), peak torques, foot slip per stance,
    wall time and real-time factor."""
    mujoco = load_mujoco()
    rec = run.records
    tot = run.totals
    count = tot["stance_samples"]
    gains = run.gains
    com_rms = math.sqrt(tot["com_sq"] / count) if count else None
    force_rms = math.sqrt(tot["force_sq"] / count) if count else None
    peak = tot["slip_force_peak"]
    slips = [r["foot_slip_m"] for r in rec]
    causes = [e.get("cause") for e in run.events if e["kind"] == "touchdown"][1:]
    return {
        "engine": "mujoco",
        "mujoco_version": mujoco.__version__,
        "controller": "closed-loop",
        "controller_settings": {
            "class": "slipgait.control.hopper.HoppingController",
            "stance_gains": {"kp_1_s2": gains.stance.kp, "kd_1_s": gains.stance.kd},
            "flight_pd": {"kp_1_s2": gains.flight_kp, "kd_1_s": gains.flight_kd},
            "impact_estimate": gains.impact_estimate,
            "foot_motion": gains.foot_motion,
            "momentum_gain_1_s": gains.momentum_gain,
            "landing_clearance_m": gains.landing_clearance,
            "approach_gain_1_s": gains.approach_gain,
            "impact_model": gains.impact_model,
            "slip_integration": "solve_ivp DOP853 rtol 1e-10 atol 1e-12, touchdown to takeoff",
            "touchdown": "sensed contact"
            if gains.landing_clearance > 0
            else "sensed contact, or the end of the flight plan",
        },
        "stabilizer": stabilizer,
        "control_rate_hz": 1.0 / (run.settings.steps_per_control * run.settings.timestep),
        "settings": run.settings.as_dict(),
        "hops_requested": hops_requested,
        "hops_completed": run.hops_completed,
        "failure": run.failure,
        "touchdown_time_error_s": [r["touchdown_time_error_s"] for r in rec],
        "touchdown_time_error_stats_s": _stats([abs(r["touchdown_time_error_s"]) for r in rec]),
        "touchdown_causes": {c: causes.count(c) for c in sorted(set(causes))},
        "speed_m_s": [r["speed_m_s"] for r in rec],
        "gait_speed_m_s": [r["gait_speed_m_s"] for r in rec],
        "touchdown_deviation": [r["deviation"] for r in rec],
        "stance_com_vs_slip_max_m": tot["com_max"] if count else None,
        "stance_com_vs_slip_rms_m": com_rms,
        "stance_com_vs_slip_about_foothold_rms_m": math.sqrt(tot["com_foot_sq"] / count)
        if count
        else None,
        "ground_force_vs_slip_rms_N": force_rms,
        "slip_force_peak_N": peak,
        "ground_force_vs_slip_rms_relative": force_rms / peak if count and peak > 0 else None,
        "ground_force_vs_slip_rms_relative_per_stance": _stats(
            [r["force_error_rms_rel"] for r in rec]
        ),
        "peak_abs_tau_knee_Nm": float(tot["peak_tau"][0]),
        "peak_abs_tau_hip_Nm": float(tot["peak_tau"][1]),
        "foot_slip_per_stance_m": _stats(slips),
        "foot_sink_max_m": max((r["foot_sink_max_m"] for r in rec), default=None),
        "stance_samples": count,
        "simulated_time_s": run.sim_time_s,
        "wall_time_s": run.wall_time_s,
        "real_time_factor": run.real_time_factor,
        "gaits": gaits,
        "targets": {
            "hops_at_least_200": run.hops_completed >= 200,
            "no_fall": run.failure is None,
            "foot_slip_below_1mm": bool(slips) and bool(max(slips) < 1e-3),
            "stance_com_rms_at_most_1mm": com_rms is not None and com_rms <= 1e-3,
            "ground_force_rms_at_most_5pct": bool(
                force_rms is not None and peak > 0 and force_rms / peak <= 0.05
            ),
            "faster_than_real_time": bool(run.real_time_factor > 1.0),
        },
    }
