r"""Replay the synthesized gait in MuJoCo, an independent physics engine.

The biped is exported by :func:`slipgait.validation.mjcf.chain_to_mjcf` (relative hinge angles; the
package's absolute angles are ``q = S q_rel``, ``S`` lower-triangular ones).  Two replays:

(a) **Stance, foot pinned** (:func:`replay_stance`).  The shank hinges on the world; our knee
    and hip torques are fed forward, nothing else.  MuJoCo integrates with RK4 at its own step
    ``dt`` and holds ``ctrl`` constant over a step, so each step gets the *mean* of our torque
    over that step (3-point Gauss-Legendre quadrature on our dense solution), which makes the
    zero-order hold second-order accurate (holding the value at the start of the step instead
    costs about 1000 times more: 0.13 mm of CoM deviation over the default stance).  Compared:
    MuJoCo's CoM (``subtree_com`` of the shank body) in polar form about the foot against our
    SLIP state ``(r, phi)``, and MuJoCo's absolute link angles against ours.

(b) **The hopping gait on MuJoCo's contact** (:func:`replay_gait`).  The foot is free (slides
    x, z) and a small sphere touches a ground plane with friction; MuJoCo decides when the foot
    lands, sticks, slips and lifts.  Torques: our feed-forward (the step mean, as in (a)) plus a
    joint-space PD on the knee and hip around our planned relative angles, in both phases::

        tau_j = u_j(t) + kp (q_rel,j^ref(t) - q_rel,j) + kd (q_rel,j'^ref(t) - q_rel,j')

    The PD is a MuJoCo position servo (``kp``, ``kv = kd``) beside each motor, so that RK4
    evaluates it at every stage; the motor carries ``u + kd q_rel'^ref``.  The reference is one
    hop of our periodic gait repeated with its period (:class:`PeriodicReference`; the gait is
    periodic to 1e-11, whereas our own multi-hop simulation leaves the unstable orbit at 2.2 per
    hop and fails after about 20 hops).  Its clock (``resync``):

    * ``"none"`` (default): the reference runs on MuJoCo's clock, ``t_ref = t``.  A foot that
      lands a little late (the plan lands it *at rest*, tangentially, so a few micrometres of
      height decide milliseconds of timing) finds the posture reference already in the next
      stance, which brings it down within a few ms.
    * ``"touchdown"``: the reference restarts at each MuJoCo touchdown (``t_ref = k T`` there);
      a late touchdown makes the reference jump back by the delay.
    * ``"replan"``: at each MuJoCo touchdown our method is run again from MuJoCo's state (the
      SLIP re-initialised from it, the flight re-planned toward the gait's touchdown state)
      and that hop becomes the reference: the hop-to-hop policy of our own multi-hop
      simulation, whose largest Floquet multiplier is 2.2.

    Phases are read from MuJoCo's contact force: touchdown when the normal force on the foot
    becomes positive after a flight, takeoff when it has stayed zero for ``takeoff_hold`` and
    the stance has lasted ``min_phase_fraction`` of its plan (a bounce at landing and the
    contact's chatter at lift-off are not hops).  Failures end the replay: ``fall`` (a joint at
    or below the ground, the torso beyond 90 degrees, a link ``fall_angle`` from its planned
    angle, a diverging state), ``slip`` (the foot's contact point moving more than
    ``slip_distance`` from where it landed, the sphere's rolling removed), ``stumble`` (the
    foot touching the ground before ``min_phase_fraction`` of the planned flight), ``lost`` (a
    phase lasting ``max_phase_factor`` times its plan).  A hop is completed at the next
    touchdown.

Units: SI, radians; forces are those of the ground on the foot, (x, vertical).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from slipgait.errors import ConfigError, SimulationFailure
from slipgait.models.chain import PlanarChain
from slipgait.simulation.hop import (
    HopProblem,
    HopResult,
    TouchdownState,
    simulate_hop,
    simulate_hops_until_failure,
)
from slipgait.validation.mjcf import ContactParameters, chain_to_mjcf, relative_map

__all__ = [
    "ReplaySettings",
    "PeriodicReference",
    "StanceReplay",
    "GaitReplay",
    "ValidationResult",
    "replay_stance",
    "replay_gait",
    "validate_in_mujoco",
    "check_dynamics",
    "load_mujoco",
    "to_relative",
    "to_absolute",
]

_GAUSS3 = (
    (0.5 - math.sqrt(15.0) / 10.0, 5.0 / 18.0),
    (0.5, 8.0 / 18.0),
    (0.5 + math.sqrt(15.0) / 10.0, 5.0 / 18.0),
)
"""3-point Gauss-Legendre nodes (fractions of the step) and weights: exact for degree 5."""


def load_mujoco():
    """Import MuJoCo (lazily, so the package works without it); ConfigError if missing.

    On a machine without a display (no ``DISPLAY``) and no ``MUJOCO_GL`` chosen, MuJoCo's
    offscreen renderer is pointed at EGL (headless OpenGL) before the first import: its
    default, GLFW, needs a window system.  Only rendering depends on it."""
    if "mujoco" not in sys.modules and not os.environ.get("DISPLAY"):
        os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError:  # pragma: no cover - depends on the environment
        raise ConfigError(
            "--engine", "MuJoCo is not installed (pip install 'mujoco>=3.1')"
        ) from None
    return mujoco


DEFAULT_CONTACT = ContactParameters(solref=(1e-4, 1.0), solimp=(0.9999, 0.9999, 1e-4, 0.5, 2.0))
"""Contact of the gait replay: hard (1e-4 s time constant, impedance 0.9999)."""


@dataclass(frozen=True)
class ReplaySettings:
    """Settings of the MuJoCo replays.

    Attributes
    ----------
    timestep : float
        s, MuJoCo's RK4 step in the gait replay (b).
    stance_timestep : float
        s, the step of the pinned stance replay (a).
    contact : ContactParameters
        Foot sphere, ground friction and MuJoCo's soft-contact parameters.
    kp : float
        N m/rad, joint PD stiffness on the knee and hip (b).
    kd : float
        N m s/rad, joint PD damping (b).
    resync : str
        ``"none"`` (reference on MuJoCo's clock), ``"touchdown"`` (restart the reference at
        each touchdown) or ``"replan"`` (re-run our method from each MuJoCo touchdown).
    takeoff_hold : float
        s, the contact force must stay zero this long for a takeoff.
    slip_distance : float
        m, a stance foot whose contact point moves farther than this from where it landed
        slipped.
    min_phase_fraction : float
        A loss of contact earlier than this fraction of the planned stance is a bounce (still
        the stance); a contact earlier than this fraction of the planned flight is a stumble.
    fall_angle : float
        rad, a link this far from its planned angle has fallen.
    max_phase_factor : float
        A stance or flight longer than this times its plan is a lost gait.
    record_every : int
        Keep every k-th step of (b) in the result's time series (figures).
    """

    timestep: float = 5e-5
    stance_timestep: float = 1e-4
    contact: ContactParameters = DEFAULT_CONTACT
    kp: float = 10.0
    kd: float = 0.2
    resync: str = "none"
    takeoff_hold: float = 2e-3
    slip_distance: float = 1e-3
    min_phase_fraction: float = 0.5
    fall_angle: float = 1.0
    max_phase_factor: float = 3.0
    record_every: int = 4

    def __post_init__(self) -> None:
        for key in ("timestep", "stance_timestep", "takeoff_hold", "slip_distance", "fall_angle"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"mujoco.{key}", f"must be a positive finite number, got {v!r}")
        for key in ("kp", "kd"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"mujoco.{key}", f"must be a finite number >= 0, got {v!r}")
        if self.timestep > 1e-4 or self.stance_timestep > 1e-4:
            raise ConfigError("mujoco.timestep", "must be 1e-4 s or finer")
        for key in ("timestep", "stance_timestep"):  # a finer step only multiplies the work
            if getattr(self, key) < 1e-6:
                raise ConfigError(
                    f"mujoco.{key}", f"must lie in [1e-06, 0.0001] s, got {getattr(self, key)!r}"
                )
        if 2 * self.timestep > self.contact.time_constant:
            raise ConfigError(
                "mujoco.contact.solref",
                f"the contact time constant {self.contact.time_constant} s must be at least twice "
                f"the timestep {self.timestep} s",
            )
        if self.resync not in ("none", "touchdown", "replan"):
            raise ConfigError(
                "mujoco.resync", f"expected none, touchdown or replan, got {self.resync!r}"
            )
        if not (0 < self.min_phase_fraction < 1):
            raise ConfigError("mujoco.min_phase_fraction", "must lie in (0, 1)")
        if not (self.max_phase_factor > 1):
            raise ConfigError("mujoco.max_phase_factor", "must be > 1")
        if not (isinstance(self.record_every, int) and self.record_every >= 1):
            raise ConfigError("mujoco.record_every", "must be an integer >= 1")

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["integrator"] = "RK4"
        return d


# --------------------------------------------------------------------------------------------
# Coordinates
# --------------------------------------------------------------------------------------------


def to_relative(q: np.ndarray) -> np.ndarray:
    """Absolute link angles (or rates) -> MuJoCo hinge coordinates: (q1, q2 - q1, ...)."""
    q = np.asarray(q, float)
    return np.r_[q[0], np.diff(q)]


def to_absolute(q_rel: np.ndarray) -> np.ndarray:
    """MuJoCo hinge coordinates -> absolute angles (or rates): cumulative sum."""
    return np.cumsum(np.asarray(q_rel, float))


def check_dynamics(
    chain: PlanarChain,
    foot: str = "pinned",
    samples: int = 10,
    seed: int = 0,
    xml: str | None = None,
) -> dict:
    """Compare MuJoCo's mass matrix and bias forces with ours at random states.

    With ``q = P q_mj`` and ``P`` constant (relative -> absolute angles, and the foot slides
    for ``foot="free"``): ``M_mj = P^T D P`` and ``bias_mj = P^T bias`` (no P' terms).  States:
    angles uniform in [-pi, pi], rates in [-15, 15] rad/s (foot position in [-1, 1] m and
    velocity in [-3, 3] m/s when free).  Returns the largest relative errors
    ``max|A - B| / max|A|`` over the samples (``mass_matrix_max_rel_error``,
    ``bias_max_rel_error``) and the number of samples.
    """
    mujoco = load_mujoco()
    n = chain.n
    xml = chain_to_mjcf(chain, foot=foot) if xml is None else xml
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    s = relative_map(n)
    if foot == "free":
        p = np.zeros((n + 2, n + 2))
        p[:n, 2:] = s
        p[n, 0] = p[n + 1, 1] = 1.0
    else:
        p = s
    if model.nv != p.shape[0]:
        raise ConfigError("mjcf", f"expected {p.shape[0]} degrees of freedom, got {model.nv}")
    rng = np.random.default_rng(seed)
    worst_m = worst_b = 0.0
    full = np.zeros((model.nv, model.nv))
    for _ in range(samples):
        q = rng.uniform(-np.pi, np.pi, n)
        dq = rng.uniform(-15.0, 15.0, n)
        if foot == "free":
            data.qpos[:] = np.r_[rng.uniform(-1, 1, 2), to_relative(q)]
            data.qvel[:] = np.r_[rng.uniform(-3, 3, 2), to_relative(dq)]
            mass, bias = chain.flight_mass_matrix(q), chain.flight_bias(q, dq)
        else:
            data.qpos[:] = to_relative(q)
            data.qvel[:] = to_relative(dq)
            mass, bias = chain.mass_matrix(q), chain.bias(q, dq)
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        ours_m = p.T @ mass @ p
        ours_b = p.T @ bias
        worst_m = max(worst_m, float(np.max(np.abs(ours_m - full)) / np.max(np.abs(ours_m))))
        worst_b = max(
            worst_b, float(np.max(np.abs(ours_b - data.qfrc_bias)) / np.max(np.abs(ours_b)))
        )
    return {
        "mass_matrix_max_rel_error": worst_m,
        "bias_max_rel_error": worst_b,
        "samples": samples,
        "foot": foot,
    }


# --------------------------------------------------------------------------------------------
# Reference
# --------------------------------------------------------------------------------------------


def _stance_sample(chain: PlanarChain, stance, t: float):
    n = chain.n
    y = stance.state(t)
    q, dq, s = y[:n], y[n : 2 * n], y[2 * n :]
    out = stance.model.control(q, dq, s)
    return q, dq, out.torque, chain.ground_force(q, dq, out.ddq), s


class _Beyond(Exception):
    """A time past the end of a one-hop reference (handled by its ``after``)."""


class PeriodicReference:
    """One hop of our simulation, tabulated, repeated with its period.

    Times are on a global clock: hop ``k`` of the reference starts at ``k * cycle_time``
    (touchdown), takes off at ``k * cycle_time + stance_time`` and lands again at
    ``(k + 1) * cycle_time``, the foothold advancing by ``step_length`` per hop.  Each phase is
    sampled on a uniform grid (``spacing``, s) including its end points and interpolated by cubic
    splines; the torque's antiderivative gives exact step means.

    Columns of the tables: q (n, rad), q' (n, rad/s), torques (n-1, N m), ground force (2, N),
    foot position relative to the stance foothold (2, m), SLIP (r, phi) (2; stance only).
    """

    def __init__(
        self, hop: HopResult, spacing: float = 2e-5, after: PeriodicReference | None = None
    ) -> None:
        self.after = after
        chain = hop.problem.chain
        n = chain.n
        self.chain = chain
        self.touchdown = TouchdownState(
            tuple(float(v) for v in hop.problem.touchdown.theta),
            tuple(float(v) for v in hop.problem.touchdown.dtheta),
        )
        st, fl = hop.stance, hop.flight
        self.stance_time = float(st.duration)
        self.flight_time = float(fl.duration)
        self.cycle_time = float(fl.t1 - st.t0)
        self.step_length = float(fl.final_state[2] - st.foot_x)
        self._n = n
        ns = max(int(math.ceil(self.stance_time / spacing)), 8)
        nf = max(int(math.ceil(self.flight_time / spacing)), 8)
        ts = np.linspace(0.0, self.stance_time, ns + 1)
        tf = np.linspace(0.0, self.flight_time, nf + 1)
        width = 3 * n + 7
        tab_s = np.empty((ts.size, width))
        for i, tau in enumerate(ts):
            q, dq, u, f, s = _stance_sample(chain, st, st.t0 + tau)
            tab_s[i] = np.concatenate((q, dq, u, f, (0.0, 0.0), s))
        tab_f = np.empty((tf.size, width))
        for i, tau in enumerate(tf):
            y = fl.state(fl.t0 + tau)
            q, dq, _, _, u = fl.model.solve(tau, y)
            tab_f[i] = np.concatenate(
                (q, dq, u, (0.0, 0.0), (y[2] - st.foot_x, y[3]), (0.0, 0.0, 0.0, 0.0))
            )
        self._stance = CubicSpline(ts, tab_s, axis=0)
        self._flight = CubicSpline(tf, tab_f, axis=0)
        sl = slice(2 * n, 3 * n - 1)
        self._stance_u = CubicSpline(ts, tab_s[:, sl], axis=0).antiderivative()
        self._flight_u = CubicSpline(tf, tab_f[:, sl], axis=0).antiderivative()
        self._u_stance_total = self._stance_u(self.stance_time)
        self._u_flight_total = self._flight_u(self.flight_time)

    def _locate(self, t: float) -> tuple[int, str, float]:
        if self.after is not None and t > self.cycle_time:
            raise _Beyond
        k = int(math.floor(t / self.cycle_time))
        tau = t - k * self.cycle_time
        if tau <= self.stance_time:
            return k, "stance", tau
        return k, "flight", tau - self.stance_time

    def sample(self, t: float) -> dict:
        """Reference at global time ``t``: phase, hop, q, dq, torque, grf, foot, slip."""
        n = self._n
        try:
            k, phase, tau = self._locate(t)
        except _Beyond:
            out = self.after.sample(t - self.cycle_time)
            out["hop"] += 1
            out["foot"] = out["foot"] + np.array([self.step_length, 0.0])
            return out
        row = (self._stance if phase == "stance" else self._flight)(tau)
        foot = row[3 * n + 1 : 3 * n + 3].copy()
        foot[0] += k * self.step_length
        return {
            "hop": k,
            "phase": phase,
            "q": row[:n],
            "dq": row[n : 2 * n],
            "torque": row[2 * n : 3 * n - 1],
            "grf": row[3 * n - 1 : 3 * n + 1] if phase == "stance" else np.zeros(2),
            "foot": foot,
            "slip": row[3 * n + 3 :] if phase == "stance" else np.full(4, np.nan),
        }

    def _torque_integral(self, t: float) -> np.ndarray:
        """Integral of the torque from 0 to global time t (N m s)."""
        try:
            k, phase, tau = self._locate(t)
        except _Beyond:
            return self._torque_integral(self.cycle_time) + self.after._torque_integral(
                t - self.cycle_time
            )
        per_cycle = self._u_stance_total + self._u_flight_total
        if phase == "stance":
            return k * per_cycle + self._stance_u(tau)
        return k * per_cycle + self._u_stance_total + self._flight_u(tau)

    def mean_torque(self, t0: float, t1: float) -> np.ndarray:
        """Mean of the reference torque over [t0, t1] (what one MuJoCo step should apply)."""
        return (self._torque_integral(t1) - self._torque_integral(t0)) / (t1 - t0)


# --------------------------------------------------------------------------------------------
# (a) stance with the foot pinned
# --------------------------------------------------------------------------------------------


@dataclass
class StanceReplay:
    """Result of the pinned-foot stance replay (a).

    Attributes
    ----------
    t : ndarray (m,)
        s, since touchdown, at the end of each MuJoCo step (t[0] = 0, the initial state).
    q_mujoco, q_ours : ndarray (m, n)
        Absolute link angles, rad.
    com_mujoco : ndarray (m, 2)
        MuJoCo's CoM relative to the foot (x, vertical), m.
    slip : ndarray (m, 2)
        Our SLIP state (r, phi), m and rad.
    slip_point : ndarray (m, 2)
        The SLIP mass relative to the foot, (r sin phi, r cos phi), m.
    com_deviation : ndarray (m,)
        m, |MuJoCo CoM - SLIP mass|.
    timestep : float
    """

    t: np.ndarray
    q_mujoco: np.ndarray
    q_ours: np.ndarray
    com_mujoco: np.ndarray
    slip: np.ndarray
    slip_point: np.ndarray
    com_deviation: np.ndarray
    timestep: float

    @property
    def max_com_deviation(self) -> float:
        return float(np.max(self.com_deviation))

    @property
    def max_joint_deviation(self) -> float:
        return float(np.max(np.abs(self.q_mujoco - self.q_ours)))

    def summary(self) -> dict:
        polar_r = np.hypot(self.com_mujoco[:, 0], self.com_mujoco[:, 1])
        polar_phi = np.arctan2(self.com_mujoco[:, 0], self.com_mujoco[:, 1])
        return {
            "com_max_deviation_m": self.max_com_deviation,
            "r_max_deviation_m": float(np.max(np.abs(polar_r - self.slip[:, 0]))),
            "phi_max_deviation_rad": float(np.max(np.abs(polar_phi - self.slip[:, 1]))),
            "joint_angle_max_deviation_rad": self.max_joint_deviation,
            "duration_s": float(self.t[-1]),
            "steps": int(self.t.size - 1),
        }


def replay_stance(hop: HopResult, timestep: float = 1e-4) -> StanceReplay:
    """Replay the stance of ``hop`` in MuJoCo, foot pinned, feed-forward torques only.

    MuJoCo starts from the hop's touchdown state and steps while a whole step fits in the
    stance; each step applies the mean of our torque over it (3-point Gauss quadrature).
    """
    mujoco = load_mujoco()
    chain = hop.problem.chain
    n = chain.n
    st = hop.stance
    model = mujoco.MjModel.from_xml_string(chain_to_mjcf(chain, foot="pinned", timestep=timestep))
    data = mujoco.MjData(model)
    q0, dq0 = hop.problem.touchdown.q, hop.problem.touchdown.dq
    data.qpos[:] = to_relative(q0)
    data.qvel[:] = to_relative(dq0)
    mujoco.mj_forward(model, data)
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, chain.links[0].name)
    steps = int(math.floor(st.duration / timestep + 1e-9))
    rows_t, rows_q, rows_qo, rows_c, rows_s = [], [], [], [], []

    def record(tau):
        y = st.state(st.t0 + tau)
        rows_t.append(tau)
        rows_q.append(to_absolute(data.qpos))
        rows_qo.append(y[:n].copy())
        rows_c.append(data.subtree_com[root][[0, 2]].copy())
        rows_s.append(y[2 * n : 2 * n + 2].copy())

    record(0.0)
    for k in range(steps):
        t0 = k * timestep
        u = np.zeros(n - 1)
        for frac, weight in _GAUSS3:
            u += weight * _stance_sample(chain, st, st.t0 + t0 + frac * timestep)[2]
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)  # subtree_com at the new state
        record((k + 1) * timestep)
    slip = np.array(rows_s)
    point = np.column_stack((slip[:, 0] * np.sin(slip[:, 1]), slip[:, 0] * np.cos(slip[:, 1])))
    com = np.array(rows_c)
    return StanceReplay(
        t=np.array(rows_t),
        q_mujoco=np.array(rows_q),
        q_ours=np.array(rows_qo),
        com_mujoco=com,
        slip=slip,
        slip_point=point,
        com_deviation=np.hypot(*(com - point).T),
        timestep=timestep,
    )


# --------------------------------------------------------------------------------------------
# (b) the gait on MuJoCo's contact
# --------------------------------------------------------------------------------------------


@dataclass
class GaitReplay:
    """Result of the gait replay (b).

    Attributes
    ----------
    hops_completed : int
        Touchdowns reached after a flight (hop k is completed at touchdown k + 1).
    failure : dict or None
        ``kind`` (fall, slip, lost), ``time_s``, ``message``; None when all hops completed.
    touchdowns : list of dict
        One per completed hop: time, time minus plan, state and its deviation from the gait's
        touchdown state, foot velocity just before contact.
    takeoffs : list of dict
        Time and time since the touchdown, per takeoff.
    series : dict of ndarray
        Every ``record_every``-th step: ``t``, ``q`` (m, n), ``q_ref``, ``foot`` (m, 2; world
        x, height of the foot joint), ``foot_ref``, ``grf`` (MuJoCo's contact force on the foot),
        ``grf_ref`` (ours), ``contact`` (bool), ``ref_phase`` (1 stance, 0 flight).
    force_error_rms : float
        N, RMS of |MuJoCo contact force - our ground force| over every step in which either is
        in stance (MuJoCo's contact or the reference's phase).
    force_error_max : float
        N, the largest such error (the landing impacts).
    force_error_rms_per_hop : list of float
        N, the same RMS hop by hop (hop k from touchdown k to touchdown k + 1).
    max_stance_slip_speed : float
        m/s, the fastest the foot's contact point slid while in contact in stance.
    settings : ReplaySettings
    wall_time_s : float
    """

    hops_completed: int
    failure: dict | None
    touchdowns: list
    takeoffs: list
    series: dict
    force_error_rms: float
    force_error_max: float
    force_error_rms_per_hop: list
    max_stance_slip_speed: float
    settings: ReplaySettings
    wall_time_s: float

    @property
    def drift(self) -> list[float]:
        """Per completed hop: 2-norm of (theta - theta*, dtheta - dtheta*) at touchdown."""
        return [float(td["deviation_norm"]) for td in self.touchdowns]


def _replan(problem: HopProblem, nominal: PeriodicReference, q, dq):
    """Our hop from MuJoCo's touchdown state toward the gait's touchdown state, or None."""
    td = TouchdownState(tuple(float(v) for v in q), tuple(float(v) for v in dq))
    try:
        hop = simulate_hop(dataclasses.replace(problem, touchdown=td, target=nominal.touchdown))
    except (SimulationFailure, ConfigError):
        return None
    return PeriodicReference(hop, spacing=5e-5, after=nominal)


def _contact_force(mujoco, model, data, foot_geom: int, buf: np.ndarray) -> np.ndarray:
    """Total contact force of the ground on the foot, world (x, z), N."""
    total = np.zeros(3)
    for i in range(data.ncon):
        c = data.contact[i]
        if foot_geom not in (c.geom1, c.geom2):
            continue
        mujoco.mj_contactForce(model, data, i, buf)
        # contact frame rows: normal (from geom1 to geom2), then the tangents; the force is
        # that of geom1 on geom2
        f = c.frame.reshape(3, 3).T @ buf[:3]
        total += -f if c.geom1 == foot_geom else f
    return total[[0, 2]]


def replay_gait(
    reference: PeriodicReference,
    hops: int,
    settings: ReplaySettings | None = None,
    problem: HopProblem | None = None,
) -> GaitReplay:
    """Run the hopping gait in MuJoCo on its own ground contact (see the module docstring).

    Starts at the reference's touchdown state, the foot at rest on the ground at x = 0, and
    runs until ``hops`` hops are completed or a failure.  ``problem`` (the hop problem of the
    gait) is needed for ``resync="replan"`` only.
    """
    mujoco = load_mujoco()
    settings = ReplaySettings() if settings is None else settings
    chain = reference.chain
    n = chain.n
    dt = settings.timestep
    kp, kd = settings.kp, settings.kd
    xml = chain_to_mjcf(
        chain, foot="free", contact=settings.contact, timestep=dt, servo_gains=(kp, kd)
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    foot_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "foot")
    radius = settings.contact.foot_radius
    td_state = np.concatenate((reference.touchdown.q, reference.touchdown.dq))
    data.qpos[:] = np.r_[0.0, 0.0, to_relative(reference.touchdown.q)]
    data.qvel[:] = np.r_[0.0, 0.0, to_relative(reference.touchdown.dq)]
    mujoco.mj_forward(model, data)
    na = n - 1
    buf = np.zeros(6)
    s_map = relative_map(n)
    wall0 = time.perf_counter()

    nominal = active = reference
    if settings.resync == "replan" and problem is None:
        raise ConfigError("resync", "replan needs the hop problem")
    mode = "stance"
    completed = 0
    shift = 0.0
    t_phase = 0.0  # time of the last touchdown / takeoff
    t_last_contact = 0.0
    failure = None
    touchdowns: list[dict] = []
    takeoffs: list[dict] = []
    rec = {k: [] for k in ("t", "q", "q_ref", "foot", "foot_ref", "grf", "grf_ref", "contact")}
    rec["ref_phase"] = []
    err_sq_sum, err_count, err_max, slip_max = 0.0, 0, 0.0, 0.0
    hop_err: list[list] = []
    max_stance = settings.max_phase_factor * reference.stance_time
    max_flight = settings.max_phase_factor * reference.flight_time
    step = 0
    prev_foot_vel = np.zeros(2)
    x_touchdown, q1_touchdown = 0.0, float(reference.touchdown.q[0])
    next_plan_ref = reference.cycle_time  # reference-clock time of the next planned touchdown
    was_in_contact = True
    while completed < hops:
        t = data.time
        tr = t + shift
        ref_mid = active.sample(tr + 0.5 * dt)
        u = active.mean_torque(tr, tr + dt)
        q_rel_ref = to_relative(ref_mid["q"])
        dq_rel_ref = to_relative(ref_mid["dq"])
        data.ctrl[:na] = u + kd * dq_rel_ref[1:]
        data.ctrl[na:] = q_rel_ref[1:]
        prev_foot_vel = data.qvel[:2].copy()
        mujoco.mj_step(model, data)
        step += 1
        t = data.time
        tr = t + shift
        grf = _contact_force(mujoco, model, data, foot_geom, buf)
        in_contact = grf[1] > 0.0
        ref = active.sample(tr)
        q = s_map @ data.qpos[2:]
        dq = s_map @ data.qvel[2:]
        if mode == "stance" or ref["phase"] == "stance":
            e = float(np.hypot(*(grf - ref["grf"])))
            err_sq_sum += e * e
            err_count += 1
            while len(hop_err) <= completed:
                hop_err.append([0.0, 0])
            hop_err[completed][0] += e * e
            hop_err[completed][1] += 1
            err_max = max(err_max, e)
        if step % settings.record_every == 0:
            rec["t"].append(t)
            rec["q"].append(q)
            rec["q_ref"].append(ref["q"])
            rec["foot"].append(data.qpos[:2].copy())
            rec["foot_ref"].append(ref["foot"])
            rec["grf"].append(grf)
            rec["grf_ref"].append(ref["grf"])
            rec["contact"].append(in_contact)
            rec["ref_phase"].append(1.0 if ref["phase"] == "stance" else 0.0)
        if in_contact:
            t_last_contact = t
        # ---- events
        if mode == "stance":
            if in_contact and not was_in_contact:  # back on the ground after a bounce
                x_touchdown, q1_touchdown = float(data.qpos[0]), float(q[0])
            if in_contact:
                slide = abs(data.qvel[0] - radius * data.qvel[2])
                slip_max = max(slip_max, slide)
                # the contact point (bottom of the sphere) moves r dq1 by rolling
                moved = abs(data.qpos[0] - x_touchdown - radius * (q[0] - q1_touchdown))
                if moved > settings.slip_distance:
                    failure = {
                        "kind": "slip",
                        "time_s": t,
                        "message": f"the foot slid {moved * 1e3:.3g} mm in stance "
                        f"(> {settings.slip_distance * 1e3:.3g} mm)",
                    }
                    break
            elif (
                t - t_last_contact >= settings.takeoff_hold
                and t_last_contact - t_phase >= settings.min_phase_fraction * reference.stance_time
            ):
                takeoffs.append(
                    {
                        "hop": completed,
                        "time_s": t_last_contact,
                        "stance_duration_s": t_last_contact - t_phase,
                        "stance_duration_minus_plan_s": t_last_contact
                        - t_phase
                        - reference.stance_time,
                    }
                )
                mode = "flight"
                t_phase = t_last_contact
            if mode == "stance" and t - t_phase > max_stance:
                failure = {
                    "kind": "lost",
                    "time_s": t,
                    "message": f"no takeoff within {max_stance:.4g} s of the touchdown",
                }
                break
        else:
            if in_contact:
                if t - t_phase < settings.min_phase_fraction * reference.flight_time:
                    failure = {
                        "kind": "stumble",
                        "time_s": t,
                        "message": f"the foot touched the ground {t - t_phase:.4g} s into a "
                        f"flight planned for {reference.flight_time:.4g} s",
                    }
                    break
                completed += 1
                dev = np.concatenate((q, dq)) - td_state
                touchdowns.append(
                    {
                        "hop": completed,
                        "time_s": t,
                        "time_minus_plan_s": t - (next_plan_ref - shift),
                        "flight_duration_s": t - t_phase,
                        "theta_rad": q.tolist(),
                        "dtheta_rad_s": dq.tolist(),
                        "theta_deviation_rad": dev[:n].tolist(),
                        "dtheta_deviation_rad_s": dev[n:].tolist(),
                        "deviation_norm": float(np.linalg.norm(dev)),
                        "foot_velocity_m_s": prev_foot_vel.tolist(),
                        "foot_x_m": float(data.qpos[0]),
                    }
                )
                mode = "stance"
                t_phase = t
                x_touchdown, q1_touchdown = float(data.qpos[0]), float(q[0])
                next_plan_ref = (completed + 1) * reference.cycle_time
                if settings.resync == "touchdown":
                    shift = completed * reference.cycle_time - t
                elif settings.resync == "replan":
                    active = _replan(problem, nominal, q, dq)
                    if active is None:
                        failure = {
                            "kind": "lost",
                            "time_s": t,
                            "message": "our method cannot start a stance from MuJoCo's "
                            "touchdown state",
                        }
                        break
                    shift = -t
                    next_plan_ref = active.cycle_time
            elif t - t_phase > max_flight:
                failure = {
                    "kind": "lost",
                    "time_s": t,
                    "message": f"no touchdown within {max_flight:.4g} s of the takeoff",
                }
                break
        was_in_contact = in_contact
        off = float(np.max(np.abs(q - ref["q"])))
        if off > settings.fall_angle:
            failure = {
                "kind": "fall",
                "time_s": t,
                "message": f"a link is {off:.3g} rad from its planned angle "
                f"(> {settings.fall_angle:g} rad)",
            }
            break
        heights = chain.joint_positions(q)[1:, 1] + data.qpos[1]
        if np.min(heights) <= 0.0 or abs(q[-1]) > 0.5 * math.pi:
            failure = {
                "kind": "fall",
                "time_s": t,
                "message": "a joint of the body reached the ground"
                if np.min(heights) <= 0.0
                else "the torso pitched beyond 90 degrees",
            }
            break
        if not np.all(np.isfinite(data.qacc)):
            failure = {"kind": "fall", "time_s": t, "message": "MuJoCo's state diverged"}
            break
    series = {k: np.array(v, dtype=float) for k, v in rec.items()}
    series["contact"] = series["contact"].astype(bool)
    return GaitReplay(
        hops_completed=completed,
        failure=failure,
        touchdowns=touchdowns,
        takeoffs=takeoffs,
        series=series,
        force_error_rms=math.sqrt(err_sq_sum / err_count) if err_count else math.nan,
        force_error_max=err_max,
        force_error_rms_per_hop=[math.sqrt(a / c) if c else math.nan for a, c in hop_err],
        max_stance_slip_speed=slip_max,
        settings=settings,
        wall_time_s=time.perf_counter() - wall0,
    )


# --------------------------------------------------------------------------------------------
# Both replays
# --------------------------------------------------------------------------------------------


@dataclass
class ValidationResult:
    """Both replays and the numbers of ``validation.json``."""

    stance: list[StanceReplay]
    gait: GaitReplay
    reference: PeriodicReference
    hops: list[HopResult] = field(repr=False)
    summary: dict


def _growth(values: list[float]) -> float | None:
    """Geometric mean of the hop-to-hop ratios of a positive sequence (None if < 2)."""
    v = np.asarray([x for x in values if x > 0], float)
    if v.size < 2:
        return None
    return float(np.exp(np.mean(np.diff(np.log(v)))))


def validate_in_mujoco(
    problem: HopProblem,
    hops: int,
    settings: ReplaySettings | None = None,
    target: TouchdownState | None = None,
) -> ValidationResult:
    """Simulate ``hops`` hops of ``problem`` with our model and replay them in MuJoCo.

    ``problem`` should start on the periodic gait (``problem.touchdown``, ballistic flight time);
    ``target`` defaults to it.  (a) replays each stance that our simulation completed; (b) runs
    the gait for ``hops`` hops.
    """
    if hops < 1:
        raise ConfigError("--hops", f"must be at least 1, got {hops}")
    settings = ReplaySettings() if settings is None else settings
    target = problem.touchdown if target is None else target
    wall0 = time.perf_counter()
    ours, failure = simulate_hops_until_failure(problem, hops, target=target)
    if not ours:
        raise failure
    reference = PeriodicReference(ours[0])
    stances = [replay_stance(h, settings.stance_timestep) for h in ours]
    gait = replay_gait(reference, hops, settings, problem)
    st = [s.summary() for s in stances]
    drift = gait.drift
    summary = {
        "engine": "mujoco",
        "mujoco_version": load_mujoco().__version__,
        "hops_requested": hops,
        # (a)
        "stance_com_max_deviation_m": max(s["com_max_deviation_m"] for s in st),
        "stance_joint_angle_max_deviation_rad": max(s["joint_angle_max_deviation_rad"] for s in st),
        "stance_com_max_deviation_per_stance_m": [s["com_max_deviation_m"] for s in st],
        "stance_r_max_deviation_m": max(s["r_max_deviation_m"] for s in st),
        "stance_phi_max_deviation_rad": max(s["phi_max_deviation_rad"] for s in st),
        "stance_replays": len(st),
        "stance_within_1mm": bool(max(s["com_max_deviation_m"] for s in st) <= 1e-3),
        # (b)
        "hops_completed": gait.hops_completed,
        "failure": gait.failure,
        "touchdown_drift_per_hop": drift,
        "touchdown_drift_growth_per_hop": _growth(drift),
        "touchdown_time_minus_plan_s": [td["time_minus_plan_s"] for td in gait.touchdowns],
        "touchdown_foot_speed_m_s": [
            float(np.hypot(*td["foot_velocity_m_s"])) for td in gait.touchdowns
        ],
        "touchdowns": gait.touchdowns,
        "takeoffs": gait.takeoffs,
        "contact_force_rms_error_N": gait.force_error_rms,
        "contact_force_max_error_N": gait.force_error_max,
        "contact_force_rms_error_per_hop_N": gait.force_error_rms_per_hop,
        "stance_max_contact_slide_speed_m_s": gait.max_stance_slip_speed,
        "ten_hops_reached": bool(gait.hops_completed >= 10),
        # context
        "reference": {
            "touchdown_theta_rad": list(reference.touchdown.theta),
            "touchdown_dtheta_rad_s": list(reference.touchdown.dtheta),
            "stance_time_s": reference.stance_time,
            "flight_time_s": reference.flight_time,
            "cycle_time_s": reference.cycle_time,
            "step_length_m": reference.step_length,
            "our_hops_simulated": len(ours),
            "our_simulation_failure": None if failure is None else str(failure),
        },
        "settings": settings.as_dict(),
        "wall_time_s": {"gait_replay": gait.wall_time_s, "total": time.perf_counter() - wall0},
    }
    return ValidationResult(
        stance=stances, gait=gait, reference=reference, hops=ours, summary=summary
    )
