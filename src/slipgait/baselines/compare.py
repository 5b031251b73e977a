r"""The paper's comparison (sec. 5-6, Figs. 9-11) on equal terms: the SLIP method beside Kajita's.

The SLIP method's periodic gait is the *target*: its forward speed, apex rise (rise of the CoM
in flight above its takeoff height), stance and cycle time and touchdown CoM height are measured
(:func:`gait_target`), and Kajita's pattern is designed to them
(:func:`slipgait.baselines.kajita.kajita_hop`).  Both hops are sampled into the trajectory
columns of :mod:`slipgait.analysis.trajectory` plus ``tau_ankle`` and ``cop_x`` (zero for the
SLIP method's point foot) and measured with the same definitions (:func:`method_metrics`):

* step length: foot displacement from touchdown to the next touchdown; forward speed = step /
  cycle time; apex rise ``v_y^2 / (2 g)`` at takeoff;
* peak |tau| and RMS torque ``sqrt(int tau^2 dt / T_cycle)`` per joint, ankle included;
* positive (negative) mechanical work per hop: the integral of the positive (negative) part of
  each joint's power ``tau_j (q_j' - q_{j-1}')``, the ankle's ``tau_ankle q_1'`` (the foot is
  flat on the ground in stance; the ankle torque is zero in flight);
* the jumps of the vertical ground force at touchdown and takeoff (it is 0 in flight), and the
  impulse of the plastic impact that would stop the foot at the next touchdown
  (:meth:`~slipgait.models.chain.PlanarChain.foot_impact`);
* the CoP ``-tau_ankle / F_y`` and the foot bound ``|tau_ankle| <= F_y l / 2``;
* wall times, each the median of ``repeats`` runs with its quartiles and extremes
  (:func:`timing_stats`).

:data:`CLAIMS` is the table claim -> metric -> threshold -> rule: each of the paper's findings
(docs/method.md sec. 6) gets a verdict computed from the measured numbers by :func:`verdict`.

Where our gaits come from: :func:`gait_at_speed`, one small provider around
:func:`slipgait.analysis.library.find_gait` (gaits at any requested speed, seeded from the shipped
gait library; their flight profile is the quintic).  Kajita's pattern flies with the target
gait's own flight profile and offsets (:mod:`slipgait.baselines.kajita`, step 7), so the two
methods plan their flights by the same rule.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from slipgait.analysis.library import find_gait
from slipgait.analysis.periodic import PeriodicGait
from slipgait.analysis.trajectory import FLIGHT, STANCE, sample_hops, torque_names
from slipgait.baselines.kajita import (
    ZERO_FORCE_FRACTION,
    GaitTarget,
    KajitaDesign,
    KajitaHop,
    design_horizontal,
    kajita_hop,
    kajita_pattern,
    sample_kajita_hop,
)
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.models.chain import PlanarChain
from slipgait.simulation.hop import HopProblem, HopResult, simulate_hop, simulate_stance

__all__ = [
    "SHORT_REASON_CHARS",
    "gait_at_speed",
    "gait_target",
    "MethodRun",
    "Comparison",
    "compare_at",
    "method_metrics",
    "timing_stats",
    "inverse_dynamics_residual",
    "Claim",
    "CLAIMS",
    "CONFIRMED",
    "NOT_REPRODUCED",
    "INCONCLUSIVE",
    "verdict",
    "claim_measures",
    "evaluate_claims",
    "comparison_record",
    "comparison_report",
    "MethodFailure",
    "speed_summary",
    "speeds_report",
    "METHOD_LABELS",
    "EQUAL_TERMS_TOLERANCE",
]

METHOD_LABELS = {
    "meghdari": "SLIP synchronization (Meghdari et al. 2008)",
    "kajita": "Kajita et al. 2002 (resolved momentum, foot)",
}

EQUAL_TERMS_TOLERANCE = 0.01
"""Largest relative difference of speed, apex rise and cycle time from the target, both
methods (the issue's 1 %)."""


class MethodFailure(SimulationFailure):
    """One method could not produce its hop at a target (exit status 3 in the CLI).

    ``method`` is ``meghdari`` or ``kajita``; the other attributes are the cause's.
    """

    def __init__(self, method: str, cause: SimulationFailure) -> None:
        self.method = method
        super().__init__(
            cause.kind,
            cause.phase,
            cause.time,
            f"{METHOD_LABELS[method]}: {cause.message}",
            cause.state,
            cause.labels,
        )


# --------------------------------------------------------------------------------------------
# Our gait at a requested speed (the provider)
# --------------------------------------------------------------------------------------------

SHORT_REASON_CHARS = 160
"""Length of the one-line reason an unreached speed gets in the index table."""


def gait_at_speed(config, speed: float) -> PeriodicGait:
    """The SLIP method's periodic gait at forward speed ``speed`` (m/s).

    The one place the comparison gets our gaits from:
    ``find_gait(base=config.problem, request=replace(config.request, speed=speed))``
    (:func:`slipgait.analysis.library.find_gait`: SLSQP over the 11 gait variables, seeded from
    the gait library shipped for the paper's robot, or a continuation from a robot's own
    default gait; the configured request's hop height, criterion, clearance, friction and
    torque limit hold).  Its flight profile is the quintic with the gait's own offsets
    (``gait.problem.profile``), which Kajita's pattern then flies with too.

    Raises
    ------
    ConfigError
        A non-finite speed.
    SimulationFailure
        ``no_periodic_gait`` (exit status 3) when no gait meets the request; ``short`` is a
        one-line reason for the index table.
    """
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not math.isfinite(speed):
        raise ConfigError("--speed", f"must be a finite number, got {speed!r}")
    request = replace(config.request, speed=float(speed))
    try:
        return find_gait(base=config.problem, request=request)
    except SimulationFailure as exc:
        message = str(getattr(exc, "message", exc))
        failure = SimulationFailure(
            "no_periodic_gait", "solver", 0.0, f"no periodic SLIP gait at {speed:g} m/s: {message}"
        )
        # one line for the table: find_gait's innermost reason (after its repeated "no gait at
        # V m/s: " prefixes, before the solver's state vector) and the nearest speed it reached
        why = re.split(r"no gait at [^:;]*: ", message.split(" (solver at", 1)[0])[-1]
        near = re.search(r"the nearest found on the way: (\S+) m/s", message)
        reached = f" (find_gait reached {near.group(1)} m/s)" if near else ""
        short = f"no periodic SLIP gait at {speed:g} m/s{reached}: {why}"
        if len(short) > SHORT_REASON_CHARS:
            short = short[: SHORT_REASON_CHARS - 3] + "..."
        failure.short = short
        raise failure from exc


def gait_target(problem: HopProblem) -> tuple[GaitTarget, HopResult]:
    """Measure the SLIP method's hop of ``problem`` into a :class:`GaitTarget` (and the hop)."""
    hop = simulate_hop(problem)
    ch = problem.chain
    step = hop.next_touchdown["foot_position"][0] - hop.stance.foot_x
    vy = hop.takeoff["com_velocity"][1]
    target = GaitTarget(
        problem=problem,
        speed=step / hop.cycle_time,
        apex_rise=vy * vy / (2.0 * ch.gravity),
        stance_time=hop.stance.duration,
        cycle_time=hop.cycle_time,
        touchdown_com_height=float(ch.com(problem.touchdown.q)[1]),
    )
    return target, hop


# --------------------------------------------------------------------------------------------
# Both methods at one target
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MethodRun:
    """One method's hop, sampled trajectory and wall times.

    Attributes
    ----------
    name : str
        ``meghdari`` or ``kajita``.
    hop : HopResult or KajitaHop
    trajectory : dict of str -> ndarray
        Trajectory columns plus ``tau_ankle`` and ``cop_x``.
    """

    name: str
    hop: HopResult | KajitaHop
    trajectory: dict = field(repr=False)


@dataclass(frozen=True)
class Comparison:
    """Both methods designed to one target."""

    target: GaitTarget
    design: KajitaDesign
    meghdari: MethodRun
    kajita: MethodRun
    timings: dict

    @property
    def runs(self) -> tuple[MethodRun, MethodRun]:
        return (self.meghdari, self.kajita)


def timing_stats(runs: Sequence[float]) -> dict:
    """Median, quartiles, extremes of wall times (s), and the runs themselves."""
    arr = np.asarray(runs, float)
    q25, med, q75 = np.percentile(arr, [25, 50, 75])
    return {
        "median_s": float(med),
        "q25_s": float(q25),
        "q75_s": float(q75),
        "min_s": float(arr.min()),
        "max_s": float(arr.max()),
        "runs": int(arr.size),
        "runs_s": arr.tolist(),
    }


def _timed(fn: Callable, repeats: int) -> dict:
    fn()  # warm-up: imports, caches, compiled kernels loaded
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return timing_stats(runs)


def _reference(problem: HopProblem) -> HopProblem:
    return replace(problem, options=replace(problem.options, engine="reference"))


def compare_at(
    problem: HopProblem,
    design: KajitaDesign | None = None,
    sample_rate: float = 4_000.0,
    repeats: int = 5,
) -> Comparison:
    """Both methods at the target of ``problem`` (the SLIP method's periodic hop).

    The SLIP hop is simulated and measured into a :class:`GaitTarget`, Kajita's periodic pattern
    designed to it; both are sampled at ``sample_rate``.  Timings (``repeats`` runs each, after
    one warm-up): one hop of each method from its periodic design on scipy's integrators
    (``pattern_hop``: the SLIP method's reference engine; Kajita's BVP, resolved-momentum stance
    and flight on the reference engine) and on the compiled engine where there is one
    (``pattern_hop_fast``); the stance alone (the SLIP method's integration; Kajita's BVP); and
    Kajita's whole design (BVP and periodicity solve).
    """
    design = KajitaDesign() if design is None else design
    if not (isinstance(repeats, int) and repeats >= 1):
        raise ConfigError("--repeats", f"must be an integer >= 1, got {repeats!r}")
    try:
        target, hop = gait_target(problem)
    except SimulationFailure as exc:
        raise MethodFailure("meghdari", exc) from exc
    traj = sample_hops([hop], sample_rate)
    stance_rows = traj["phase"] == STANCE
    traj["tau_ankle"] = np.zeros_like(traj["t"])
    traj["cop_x"] = np.where(stance_rows, 0.0, np.nan)  # a point foot: the CoP is the foot
    try:
        khop = kajita_hop(target, design)
    except SimulationFailure as exc:
        raise MethodFailure("kajita", exc) from exc
    ktraj = sample_kajita_hop(khop, sample_rate)
    torso0, lref = khop.stance.torso0, khop.stance.momentum
    ref = _reference(problem)
    ref_options = ref.options
    timings = {
        "pattern_hop": {
            "meghdari": _timed(lambda: simulate_hop(ref), repeats),
            "kajita": _timed(
                lambda: kajita_pattern(target, design, torso0, lref, options=ref_options), repeats
            ),
        },
        "pattern_hop_fast": {
            "meghdari": _timed(lambda: simulate_hop(problem), repeats),
            "kajita": _timed(lambda: kajita_pattern(target, design, torso0, lref), repeats),
        },
        "stance_only": {
            "meghdari": _timed(lambda: simulate_stance(ref), repeats),
            "kajita": _timed(lambda: design_horizontal(target, design), repeats),
        },
        "design": {"kajita": _timed(lambda: kajita_hop(target, design), repeats)},
    }
    return Comparison(
        target,
        design,
        MethodRun("meghdari", hop, traj),
        MethodRun("kajita", khop, ktraj),
        timings,
    )


# --------------------------------------------------------------------------------------------
# Checks and metrics on a sampled trajectory
# --------------------------------------------------------------------------------------------


def _angles(traj, chain: PlanarChain, prefix: str, rows) -> np.ndarray:
    return np.column_stack(
        [np.asarray(traj[f"{prefix}{i + 1}"], float)[rows] for i in range(chain.n)]
    )


def inverse_dynamics_residual(traj: dict, chain: PlanarChain) -> float:
    """max |D q'' + bias - (tau_ankle - tau_knee, tau_knee - tau_hip, tau_hip)| over stance, N m.

    Recomputed from the columns (``theta*``, ``dtheta*``, ``ddtheta*``, ``tau_*``).
    """
    rows = np.asarray(traj["phase"]).astype(str) == STANCE
    q = _angles(traj, chain, "theta", rows)
    dq = _angles(traj, chain, "dtheta", rows)
    ddq = _angles(traj, chain, "ddtheta", rows)
    names = ["ankle", *torque_names(chain)]
    tau = np.column_stack([np.asarray(traj[f"tau_{k}"], float)[rows] for k in names])
    above = np.column_stack((tau[:, 1:], np.zeros(tau.shape[0])))
    expected = tau - above
    worst = 0.0
    for i in range(q.shape[0]):
        gen = chain.mass_matrix(q[i]) @ ddq[i] + chain.bias(q[i], dq[i])
        worst = max(worst, float(np.max(np.abs(gen - expected[i]))))
    return worst


def _integral(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.trapezoid(y, t))


def method_metrics(run: MethodRun, chain: PlanarChain, half_foot: float) -> dict:
    """The comparison's numbers for one method (module docstring for the definitions).

    ``half_foot``: m, l / 2 of the foot the ankle torque is bounded by (0 for a point foot).
    """
    traj = run.trajectory
    hop = run.hop
    t = np.asarray(traj["t"], float)
    phase = np.asarray(traj["phase"]).astype(str)
    stance, flight = phase == STANCE, phase == FLIGHT
    t_cycle = float(t[-1] - t[0])
    t_stance = float(t[stance][-1] - t[stance][0])
    td = hop.next_touchdown
    step = float(td["foot_position"][0] - traj["foot_x"][0])
    fy = np.asarray(traj["grf_y"], float)
    fx = np.asarray(traj["grf_x"], float)
    i_first, i_last = int(np.flatnonzero(stance)[0]), int(np.flatnonzero(stance)[-1])
    peak_fy = float(np.max(fy))
    jump_td = abs(float(fy[i_first]))
    jump_to = abs(float(fy[i_last]))
    v_foot = np.asarray(td["foot_velocity"], float)
    q_td, dq_td = np.array(td["theta"]), np.array(td["dtheta"])
    _, impulse = chain.foot_impact(q_td, dq_td, v_foot)
    v_com_td = chain.com_velocity(q_td, dq_td) + v_foot
    vy_to = hop.takeoff["com_velocity"][1]
    t_fl = t[flight]
    foot_y_fl = np.asarray(traj["foot_y"], float)[flight]
    fys = fy[stance]
    loaded = fys > 1e-6 * peak_fy
    tau_a = np.asarray(traj["tau_ankle"], float)[stance]
    zero_force = fys <= ZERO_FORCE_FRACTION * peak_fy
    cop = np.asarray(traj["cop_x"], float)[stance]
    carried = ~zero_force
    if half_foot > 0:
        ratio = np.abs(tau_a[carried]) / (fys[carried] * half_foot)
    else:  # a point foot carries no ankle torque at all
        ratio = np.where(tau_a[carried] == 0, 0.0, np.inf)
    out = {
        "method": METHOD_LABELS[run.name],
        "cycle_time_s": t_cycle,
        "stance_time_s": t_stance,
        "flight_time_s": t_cycle - t_stance,
        "stance_fraction": t_stance / t_cycle,
        "step_length_m": step,
        "forward_speed_m_s": step / t_cycle,
        "apex_rise_m": vy_to * vy_to / (2.0 * chain.gravity),
        "peak_grf_y_N": peak_fy,
        "min_stance_grf_y_N": float(np.min(fys)),
        "grf_x_range_N": [float(np.min(fx[stance])), float(np.max(fx[stance]))],
        "required_friction_coefficient": float(np.max(np.abs(fx[stance][loaded] / fys[loaded]))),
        "grf_y_jump_touchdown_N": jump_td,
        "grf_y_jump_takeoff_N": jump_to,
        "grf_y_max_jump_relative": max(jump_td, jump_to) / peak_fy,
        "foot_velocity_at_touchdown_m_s": v_foot.tolist(),
        "foot_speed_at_touchdown_m_s": float(np.hypot(*v_foot)),
        "mid_flight_foot_height_m": float(np.interp(0.5 * (t_fl[0] + t_fl[-1]), t_fl, foot_y_fl)),
        "peak_foot_height_m": float(np.max(foot_y_fl)),
        "impact_impulse_N_s": float(np.hypot(*impulse)),
        "impact_impulse_relative": float(
            np.hypot(*impulse) / (chain.total_mass * np.hypot(*v_com_td))
        ),
        "periodicity_residual": hop.residual["eq11_norm"],
        "touchdown_mismatch_norm": hop.residual["full_norm"],
        "angular_momentum_about_com": float(np.asarray(traj["angular_momentum"])[0]),
        "angular_momentum_change_in_stance": float(
            np.ptp(np.asarray(traj["angular_momentum"], float)[stance])
        ),
        "foot_half_length_m": half_foot,
        "cop_range_m": [float(np.nanmin(cop)), float(np.nanmax(cop))],
        "cop_max_abs_m": float(np.nanmax(np.abs(cop))),
        "foot_bound_ratio_max": float(np.max(ratio)) if ratio.size else 0.0,
        "ankle_torque_where_force_vanishes_Nm": float(np.max(np.abs(tau_a[zero_force])))
        if np.any(zero_force)
        else None,
        "takeoff_state": {"theta_rad": hop.takeoff["theta"], "dtheta_rad_s": hop.takeoff["dtheta"]},
    }
    names = ["ankle", *torque_names(chain)]
    pos = neg = 0.0
    joints = {}
    for j, name in enumerate(names):
        tau = np.asarray(traj[f"tau_{name}"], float)
        rate = np.asarray(traj[f"dtheta{j + 1}"], float)
        rel = rate if j == 0 else rate - np.asarray(traj[f"dtheta{j}"], float)
        power = tau * rel
        p_pos = _integral(np.maximum(power, 0.0), t)
        p_neg = _integral(np.minimum(power, 0.0), t)
        pos += p_pos
        neg += p_neg
        joints[name] = {
            "peak_abs_Nm": float(np.max(np.abs(tau))),
            "peak_abs_stance_Nm": float(np.max(np.abs(tau[stance]))),
            "peak_abs_flight_Nm": float(np.max(np.abs(tau[flight]))),
            "rms_Nm": float(np.sqrt(_integral(tau * tau, t) / t_cycle)),
            "range_Nm": [float(np.min(tau)), float(np.max(tau))],
            "positive_work_J": p_pos,
        }
    out["torques"] = joints
    out["peak_abs_torque_knee_hip_Nm"] = max(
        v["peak_abs_Nm"] for k, v in joints.items() if k != "ankle"
    )
    out["positive_work_J"] = pos
    out["negative_work_J"] = neg
    return out


# --------------------------------------------------------------------------------------------
# The paper's claims: claim -> metric -> threshold -> rule
# --------------------------------------------------------------------------------------------

CONFIRMED = "confirmed"
NOT_REPRODUCED = "not reproduced"
INCONCLUSIVE = "inconclusive"


@dataclass(frozen=True)
class Claim:
    """One of the paper's findings and how a run decides it.

    Attributes
    ----------
    key : str
    claim : str
        The paper's statement (docs/method.md sec. 6, Meghdari et al. sec. 5-6).
    metric : str
        What is measured (the keys of :func:`claim_measures` it reads).
    thresholds : dict of str -> float
        The stated thresholds.
    rule : str
        The decision rule in words.
    decide : callable (measures, thresholds) -> str
        The rule in code.
    """

    key: str
    claim: str
    metric: str
    thresholds: Mapping[str, float]
    rule: str
    decide: Callable[[Mapping[str, float], Mapping[str, float]], str] = field(repr=False)


def _ankle(m, th):
    return CONFIRMED if m["kajita_ankle_torque_ratio"] >= th["ratio"] else NOT_REPRODUCED


def _force_jump(m, th):
    k, s = m["kajita_force_jump_relative"], m["meghdari_force_jump_relative"]
    return CONFIRMED if k >= th["relative_jump"] > s else NOT_REPRODUCED


def _impact(m, th):
    k, s = m["kajita_impact_relative"], m["meghdari_impact_relative"]
    return CONFIRMED if k >= th["relative_impulse"] > s else NOT_REPRODUCED


def _step(m, th):
    ok = m["kajita_step_length_m"] > th["step_m"] and m["step_length_ratio"] >= th["ratio"]
    return CONFIRMED if ok else NOT_REPRODUCED


def _load(m, th):
    if m["time_ratio_low"] >= th["ratio"]:
        return CONFIRMED
    if m["time_ratio_high"] < th["ratio"]:
        return NOT_REPRODUCED
    return INCONCLUSIVE


def _torques(m, th):
    return CONFIRMED if m["torque_ratio"] >= th["ratio"] else NOT_REPRODUCED


def _energy(m, th):
    return CONFIRMED if m["work_ratio"] >= th["ratio"] else NOT_REPRODUCED


CLAIMS: tuple[Claim, ...] = (
    Claim(
        "ankle_torque",
        "Kajita's pattern needs a non-zero ankle torque (Fig. 11: about -1 .. 1.5 N m); the SLIP "
        "method needs none",
        "kajita_ankle_torque_ratio = peak |tau_ankle| / peak |tau| of knee and hip (Kajita); "
        "the SLIP method's point foot has none by construction",
        {"ratio": 0.05},
        "confirmed if the ratio >= 0.05 (an ankle torque of at least 5 % of the leg torques), "
        "otherwise not reproduced",
        _ankle,
    ),
    Claim(
        "force_discontinuity",
        "the vertical ground force is discontinuous for Kajita's method, continuous for the SLIP "
        "method",
        "*_force_jump_relative = max(|F_y| at touchdown, |F_y| at takeoff) / peak F_y (F_y is 0 "
        "in flight)",
        {"relative_jump": 0.01},
        "confirmed if Kajita's jump >= 1 % of its peak and the SLIP method's < 1 %, otherwise "
        "not reproduced",
        _force_jump,
    ),
    Claim(
        "impact",
        "Kajita's method has considerable impacts, the SLIP method none",
        "*_impact_relative = impulse of the plastic impact that stops the foot at the next "
        "touchdown / (M |v_CoM| there)",
        {"relative_impulse": 0.01},
        "confirmed if Kajita's >= 1 % and the SLIP method's < 1 %, otherwise not reproduced",
        _impact,
    ),
    Claim(
        "step_length",
        "Kajita's step is over 12 cm (Fig. 9), longer than the SLIP method's, at a higher speed",
        "kajita_step_length_m; step_length_ratio = Kajita's step / the SLIP method's (at the "
        "speed of the run; on equal terms both have the target's step)",
        {"step_m": 0.12, "ratio": 1.05},
        "confirmed if Kajita's step > 0.12 m and the ratio >= 1.05, otherwise not reproduced",
        _step,
    ),
    Claim(
        "processing_load",
        "Kajita's boundary value problem greatly increases the processing load",
        "wall time of one hop from its periodic design, both on scipy's integrators (Kajita: "
        "BVP, resolved-momentum stance, flight; SLIP: the synchronized stance and the flight), "
        "repeated: time_ratio_low = Kajita's 25th percentile / the SLIP method's 75th, "
        "time_ratio_high = Kajita's 75th / the SLIP method's 25th",
        {"ratio": 2.0},
        "confirmed if time_ratio_low >= 2 (at least twice as slow even at the quartiles least "
        "favourable to the claim); not reproduced if time_ratio_high < 2; inconclusive otherwise "
        "(the timing noise straddles the threshold)",
        _load,
    ),
    Claim(
        "joint_torques",
        "the SLIP method needs high joint torques (Fig. 7: -66 .. 44 N m), Kajita's reasonable "
        "ones",
        "torque_ratio = peak |tau| of knee and hip, SLIP method / Kajita",
        {"ratio": 2.0},
        "confirmed if the ratio >= 2, otherwise not reproduced",
        _torques,
    ),
    Claim(
        "energy_per_hop",
        "Kajita's reasonable input torques (sec. 6) make it the cheaper pattern to actuate",
        "work_ratio = positive joint work per hop (ankle included), SLIP method / Kajita",
        {"ratio": 1.25},
        "confirmed if the ratio >= 1.25 (the SLIP method costs at least 25 % more), otherwise "
        "not reproduced",
        _energy,
    ),
)
"""The claim -> metric -> threshold -> rule table (README "The comparison with Kajita's
method" prints it)."""

_CLAIMS_BY_KEY = {c.key: c for c in CLAIMS}


def verdict(key: str, measures: Mapping[str, float], thresholds: Mapping | None = None) -> str:
    """The verdict of claim ``key`` on ``measures`` (:func:`claim_measures`' keys).

    ``thresholds`` overrides the claim's stated ones (for studies; the reports use the stated).
    """
    claim = _CLAIMS_BY_KEY[key]
    return claim.decide(measures, dict(claim.thresholds) if thresholds is None else thresholds)


def claim_measures(record: dict) -> dict:
    """The numbers the claims read, from a :func:`comparison_record` (before its claims)."""
    m = record["methods"]["meghdari"]
    k = record["methods"]["kajita"]
    hop_t = record["timings"]["pattern_hop"]
    tk, tm = hop_t["kajita"], hop_t["meghdari"]
    return {
        "kajita_ankle_torque_ratio": k["torques"]["ankle"]["peak_abs_Nm"]
        / k["peak_abs_torque_knee_hip_Nm"],
        "meghdari_ankle_torque_Nm": m["torques"]["ankle"]["peak_abs_Nm"],
        "kajita_force_jump_relative": k["grf_y_max_jump_relative"],
        "meghdari_force_jump_relative": m["grf_y_max_jump_relative"],
        "kajita_impact_relative": k["impact_impulse_relative"],
        "meghdari_impact_relative": m["impact_impulse_relative"],
        "kajita_step_length_m": k["step_length_m"],
        "meghdari_step_length_m": m["step_length_m"],
        "step_length_ratio": k["step_length_m"] / m["step_length_m"],
        "time_ratio": tk["median_s"] / tm["median_s"],
        "time_ratio_low": tk["q25_s"] / tm["q75_s"],
        "time_ratio_high": tk["q75_s"] / tm["q25_s"],
        "torque_ratio": m["peak_abs_torque_knee_hip_Nm"] / k["peak_abs_torque_knee_hip_Nm"],
        "work_ratio": m["positive_work_J"] / k["positive_work_J"],
    }


def evaluate_claims(measures: Mapping[str, float]) -> list[dict]:
    """Every claim of :data:`CLAIMS` with its thresholds, rule and verdict on ``measures``."""
    return [
        {
            "key": c.key,
            "claim": c.claim,
            "metric": c.metric,
            "thresholds": dict(c.thresholds),
            "rule": c.rule,
            "verdict": c.decide(measures, c.thresholds),
        }
        for c in CLAIMS
    ]


# --------------------------------------------------------------------------------------------
# The record and the report
# --------------------------------------------------------------------------------------------


def _relative(value: float, reference: float) -> float:
    return abs(value - reference) / abs(reference)


def comparison_record(comp: Comparison, speed: float | None = None) -> dict:
    """``comparison.json``: target, design, both methods' numbers, equal terms, checks, timings,
    claims.  ``speed``: the requested speed (m/s), if any."""
    tgt = comp.target
    ch = tgt.problem.chain
    half = comp.design.foot.half_length
    main = method_metrics(comp.meghdari, ch, 0.0)
    kaj = method_metrics(comp.kajita, ch, half)
    khop: KajitaHop = comp.kajita.hop
    st = khop.stance
    hz = st.horizontal
    requested = tgt.speed if speed is None else speed
    equal = {}
    for key, ref_value, label in (
        ("forward_speed_m_s", requested, "requested speed"),
        ("apex_rise_m", tgt.apex_rise, "the SLIP gait's apex rise"),
        ("cycle_time_s", tgt.cycle_time, "the SLIP gait's cycle time"),
    ):
        equal[key] = {
            "reference": ref_value,
            "reference_is": label,
            "meghdari": main[key],
            "kajita": kaj[key],
            "meghdari_relative_difference": _relative(main[key], ref_value),
            "kajita_relative_difference": _relative(kaj[key], ref_value),
        }
    equal_ok = all(
        max(v["meghdari_relative_difference"], v["kajita_relative_difference"])
        <= EQUAL_TERMS_TOLERANCE
        for v in equal.values()
    )
    kaj["design"] = {
        "foot_length_m": comp.design.foot.length,
        "vertical_force": "F_y = A [(1 - eps) sin(pi t / T) + eps]",
        "force_floor_eps": comp.design.force_floor,
        "amplitude_N": st.vertical.amplitude,
        "stance_duration_s": st.duration,
        "cop_plan": "p = c_p (l / 2) (2 t / T - 1)",
        "cop_travel": comp.design.cop_travel,
        "half_excursion_m": hz.half_excursion,
        "angular_momentum_reference_kg_m2_s": st.momentum,
        "torso_angle_at_touchdown_rad": st.torso0,
        "touchdown_state": {
            "theta_rad": list(khop.problem.touchdown.theta),
            "dtheta_rad_s": list(khop.problem.touchdown.dtheta),
        },
        "bvp": {
            "equations": "x'' = F_y (x - p) / (M y); x(0) = -a, x(T) = a, 2 a + x'(0) T_f = S",
            "boundary_residual": hz.boundary_residual().tolist(),
            "max_rms_residual": float(np.max(hz.raw.rms_residuals)),
            "mesh_nodes": int(hz.raw.x.size),
            "iterations": int(hz.raw.niter),
            "tol": comp.design.bvp_tol,
        },
        "periodicity_solve": None
        if khop.solve is None
        else {k: v for k, v in khop.solve.items() if k != "raw"},
    }
    profile = khop.flight_profile
    same_profile = profile == comp.meghdari.hop.problem.profile
    flight_profile = {
        "kind": profile.resolved,
        "early_offsets_rad": list(profile.early),
        "late_offsets_rad": list(profile.late),
        "kajita_plan_degree": int(khop.plan.degree),
        "meghdari_plan_degree": int(comp.meghdari.hop.plan.degree),
        "same_for_both": bool(same_profile),
    }
    stance = np.asarray(comp.kajita.trajectory["phase"]).astype(str) == STANCE
    checks = {
        "kajita_inverse_dynamics_residual_Nm": inverse_dynamics_residual(
            comp.kajita.trajectory, ch
        ),
        "kajita_cop_minus_plan_max_m": float(
            np.nanmax(
                np.abs(
                    comp.kajita.trajectory["cop_x"][stance]
                    - hz.cop.position(comp.kajita.trajectory["t"][stance])
                )
            )
        ),
        "kajita_foot_bound_ratio_max": kaj["foot_bound_ratio_max"],
        "kajita_bvp_boundary_residual_max": float(np.max(np.abs(hz.boundary_residual()))),
        "kajita_angular_momentum_change_in_stance": kaj["angular_momentum_change_in_stance"],
        "same_flight_profile": bool(same_profile),
        "equal_terms_tolerance": EQUAL_TERMS_TOLERANCE,
        "equal_terms_ok": bool(equal_ok),
    }
    record = {
        "speed_requested_m_s": speed,
        "target": {
            "speed_m_s": tgt.speed,
            "apex_rise_m": tgt.apex_rise,
            "stance_time_s": tgt.stance_time,
            "cycle_time_s": tgt.cycle_time,
            "flight_time_s": tgt.flight_time,
            "step_length_m": tgt.step_length,
            "touchdown_com_height_m": tgt.touchdown_com_height,
            "touchdown_state": {
                "theta_rad": list(tgt.problem.touchdown.theta),
                "dtheta_rad_s": list(tgt.problem.touchdown.dtheta),
            },
        },
        "total_mass_kg": ch.total_mass,
        "flight_profile": flight_profile,
        "methods": {"meghdari": main, "kajita": kaj},
        "equal_terms": equal,
        "checks": checks,
        "timings": comp.timings,
    }
    record["claim_measures"] = claim_measures(record)
    record["claims"] = evaluate_claims(record["claim_measures"])
    return record


def _cell(text: str) -> str:
    """Markdown table cell: a literal ``|`` (as in ``|tau|``) escaped."""
    return str(text).replace("|", "\\|")


def _t(stats: dict) -> str:
    return (
        f"{1e3 * stats['median_s']:.3g} ms (IQR {1e3 * stats['q25_s']:.3g}-"
        f"{1e3 * stats['q75_s']:.3g}, range {1e3 * stats['min_s']:.3g}-"
        f"{1e3 * stats['max_s']:.3g}, {stats['runs']} runs)"
    )


def _claim_numbers(key: str, m: Mapping[str, float], rec: dict) -> str:
    k = rec["methods"]["kajita"]
    s = rec["methods"]["meghdari"]
    if key == "ankle_torque":
        return (
            f"ratio {m['kajita_ankle_torque_ratio']:.3g} (peak |tau_ankle| "
            f"{k['torques']['ankle']['peak_abs_Nm']:.3g} N m, CoP within "
            f"{1e3 * k['cop_range_m'][0]:.3g} .. {1e3 * k['cop_range_m'][1]:.3g} mm)"
        )
    if key == "force_discontinuity":
        return (
            f"Kajita {m['kajita_force_jump_relative']:.3g}, SLIP "
            f"{m['meghdari_force_jump_relative']:.2g} of the peak F_y"
        )
    if key == "impact":
        return (
            f"Kajita {m['kajita_impact_relative']:.2g}, SLIP {m['meghdari_impact_relative']:.2g} "
            f"(foot speed at touchdown {k['foot_speed_at_touchdown_m_s']:.2g} / "
            f"{s['foot_speed_at_touchdown_m_s']:.2g} m/s)"
        )
    if key == "step_length":
        return (
            f"{100 * m['kajita_step_length_m']:.3g} cm (Kajita) / "
            f"{100 * m['meghdari_step_length_m']:.3g} cm (SLIP), ratio "
            f"{m['step_length_ratio']:.4g}"
        )
    if key == "processing_load":
        return (
            f"median ratio {m['time_ratio']:.3g}, quartile bounds {m['time_ratio_low']:.3g} .. "
            f"{m['time_ratio_high']:.3g}"
        )
    if key == "joint_torques":
        return (
            f"ratio {m['torque_ratio']:.3g} (peak {s['peak_abs_torque_knee_hip_Nm']:.3g} / "
            f"{k['peak_abs_torque_knee_hip_Nm']:.3g} N m)"
        )
    if key == "energy_per_hop":
        return (
            f"ratio {m['work_ratio']:.3g} ({s['positive_work_J']:.3g} / "
            f"{k['positive_work_J']:.3g} J)"
        )
    raise KeyError(key)


def _flight_sentence(prof: dict) -> str:
    if prof["kind"] == "cubic":
        shape = "the paper's cubic (eq. 7)"
    else:
        early = ", ".join(f"{v:.4g}" for v in prof["early_offsets_rad"])
        late = ", ".join(f"{v:.4g}" for v in prof["late_offsets_rad"])
        shape = f"the {prof['kind']} with the gait's offsets ({early}) and ({late}) rad"
    both = "both methods" if prof["same_for_both"] else "NOT both methods"
    return f"Flight: {both} plan shank and thigh on {shape}."


def comparison_report(record: dict) -> str:
    """Markdown of :func:`comparison_record`: equal terms, the numbers, the claims, the checks."""
    m = record["methods"]["meghdari"]
    k = record["methods"]["kajita"]
    tgt = record["target"]
    kd = k["design"]
    speed = record["speed_requested_m_s"]
    lines = [
        "# The SLIP method beside Kajita's running pattern generation, on equal terms",
        "",
        (f"Requested speed {speed:g} m/s. " if speed is not None else "")
        + f"Target (the SLIP method's periodic gait): speed {tgt['speed_m_s']:.6g} m/s, apex "
        f"rise {1e3 * tgt['apex_rise_m']:.5g} mm, stance {tgt['stance_time_s']:.6g} s, cycle "
        f"{tgt['cycle_time_s']:.6g} s, CoM height at touchdown "
        f"{1e3 * tgt['touchdown_com_height_m']:.5g} mm.  Kajita's pattern: foot "
        f"{100 * kd['foot_length_m']:.3g} cm, force floor eps = {kd['force_floor_eps']:g}, CoP "
        f"travel c_p = {kd['cop_travel']:g}, L_ref = {kd['angular_momentum_reference_kg_m2_s']:.4g}"
        " kg m^2/s (solved for periodicity), torso at touchdown "
        f"{kd['torso_angle_at_touchdown_rad']:.5g} rad.  "
        + _flight_sentence(record["flight_profile"]),
        "",
        "## Equal terms",
        "",
        "| quantity | reference | SLIP method | Kajita | largest relative difference |",
        "|---|---|---|---|---|",
    ]
    for key, v in record["equal_terms"].items():
        worst = max(v["meghdari_relative_difference"], v["kajita_relative_difference"])
        lines.append(
            f"| {key} | {v['reference']:.6g} ({v['reference_is']}) | {v['meghdari']:.6g} | "
            f"{v['kajita']:.6g} | {worst:.2g} |"
        )
    lines += [
        "",
        "## Side by side",
        "",
        f"| quantity | {METHOD_LABELS['meghdari']} | {METHOD_LABELS['kajita']} |",
        "|---|---|---|",
    ]

    def row(label, key, fmt="{:.4g}", scale=1.0):
        lines.append(
            f"| {_cell(label)} | {fmt.format(scale * m[key])} | {fmt.format(scale * k[key])} |"
        )

    row("step length (cm)", "step_length_m", scale=100.0)
    row("forward speed (m/s)", "forward_speed_m_s")
    row("apex rise (mm)", "apex_rise_m", scale=1000.0)
    row("cycle time (s)", "cycle_time_s")
    row("stance time (s)", "stance_time_s")
    for joint in m["torques"]:
        for key, label in (("peak_abs_Nm", "peak |tau|"), ("rms_Nm", "RMS tau")):
            lines.append(
                f"| {_cell(label)} {joint} (N m) | {m['torques'][joint][key]:.4g} | "
                f"{k['torques'][joint][key]:.4g} |"
            )
    row("positive work per hop (J)", "positive_work_J")
    row("negative work per hop (J)", "negative_work_J")
    row("peak vertical ground force (N)", "peak_grf_y_N")
    row("F_y jump at touchdown (N)", "grf_y_jump_touchdown_N", "{:.3g}")
    row("F_y jump at takeoff (N)", "grf_y_jump_takeoff_N", "{:.3g}")
    row("required friction coefficient", "required_friction_coefficient", "{:.3g}")
    row("foot speed at touchdown (m/s)", "foot_speed_at_touchdown_m_s", "{:.3g}")
    row("foot height at mid-flight (mm)", "mid_flight_foot_height_m", "{:.4g}", 1000.0)
    row("highest foot in flight (mm)", "peak_foot_height_m", "{:.4g}", 1000.0)
    row("impact impulse (N s)", "impact_impulse_N_s", "{:.3g}")
    row("CoP, largest distance from the ankle (mm)", "cop_max_abs_m", "{:.3g}", 1000.0)
    row("angular momentum about the CoM (kg m^2/s)", "angular_momentum_about_com", "{:.4g}")
    row(
        "its change over the stance (kg m^2/s)",
        "angular_momentum_change_in_stance",
        "{:.3g}",
    )
    row("periodicity residual (eq. 11)", "periodicity_residual", "{:.3g}")
    tim = record["timings"]
    for key, label in (
        ("pattern_hop", "one hop from the periodic design, scipy integrators"),
        ("pattern_hop_fast", "one hop, compiled engine where there is one"),
        ("stance_only", "the stance pattern alone (SLIP: integration; Kajita: BVP)"),
    ):
        lines.append(f"| {label} | {_t(tim[key]['meghdari'])} | {_t(tim[key]['kajita'])} |")
    lines.append(
        f"| the whole design at the target | (gait solve, see gait) | "
        f"{_t(tim['design']['kajita'])} |"
    )
    meas = record["claim_measures"]
    lines += [
        "",
        "## The paper's claims",
        "",
        "| claim | metric | measured | thresholds | rule | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for c in record["claims"]:
        th = ", ".join(f"{a} = {b:g}" for a, b in c["thresholds"].items())
        lines.append(
            f"| {_cell(c['claim'])} | {_cell(c['metric'])} | "
            f"{_cell(_claim_numbers(c['key'], meas, record))} | {th} | {_cell(c['rule'])} | "
            f"**{c['verdict']}** |"
        )
    chk = record["checks"]
    lines += [
        "",
        "## Checks",
        "",
        f"- Equal terms within {100 * chk['equal_terms_tolerance']:g} %: "
        f"{'yes' if chk['equal_terms_ok'] else 'NO'}.",
        "- Both flights planned with the same profile (kind and offsets): "
        f"{'yes' if chk['same_flight_profile'] else 'NO'}.",
        "- Kajita: T = D q'' + bias against (tau_ankle - tau_knee, tau_knee - tau_hip, tau_hip), "
        f"recomputed from the sampled columns: max {chk['kajita_inverse_dynamics_residual_Nm']:.2g}"
        " N m.",
        "- Kajita: CoP = -tau_ankle / F_y against the plan p(t): max "
        f"{chk['kajita_cop_minus_plan_max_m']:.2g} m; largest |tau_ankle| / (F_y l/2) "
        f"{chk['kajita_foot_bound_ratio_max']:.4g} (<= 1: the CoP stays on the foot).",
        f"- Kajita: angular momentum about the CoM, change over the stance "
        f"{chk['kajita_angular_momentum_change_in_stance']:.2g} kg m^2/s (resolved momentum).",
        f"- Kajita: BVP boundary conditions: max residual "
        f"{chk['kajita_bvp_boundary_residual_max']:.2g}.",
        "",
        "The reading of Kajita's method and every choice: `slipgait.baselines.kajita` (module "
        'docstring) and the README section "The comparison with Kajita\'s method".',
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Several speeds: the index
# --------------------------------------------------------------------------------------------


def speed_summary(record: dict) -> dict:
    """The numbers of one speed that the index, its figure and the README table show."""
    out = {"speed_m_s": record["target"]["speed_m_s"]}
    for method in ("meghdari", "kajita"):
        m = record["methods"][method]
        out[method] = {
            "forward_speed_m_s": m["forward_speed_m_s"],
            "apex_rise_m": m["apex_rise_m"],
            "cycle_time_s": m["cycle_time_s"],
            "stance_time_s": m["stance_time_s"],
            "step_length_m": m["step_length_m"],
            "peak_abs_tau_knee_Nm": m["torques"]["knee"]["peak_abs_Nm"],
            "peak_abs_tau_hip_Nm": m["torques"]["hip"]["peak_abs_Nm"],
            "peak_abs_tau_ankle_Nm": m["torques"]["ankle"]["peak_abs_Nm"],
            "cop_max_abs_m": m["cop_max_abs_m"],
            "foot_half_length_m": m["foot_half_length_m"],
            "foot_bound_ratio_max": m["foot_bound_ratio_max"],
            "positive_work_J": m["positive_work_J"],
            "grf_y_max_jump_relative": m["grf_y_max_jump_relative"],
            "impact_impulse_N_s": m["impact_impulse_N_s"],
            "required_friction_coefficient": m["required_friction_coefficient"],
            "mid_flight_foot_height_m": m["mid_flight_foot_height_m"],
            "pattern_hop_time": record["timings"]["pattern_hop"][method],
            "pattern_hop_fast_time": record["timings"]["pattern_hop_fast"][method],
        }
    out["kajita"]["design_time"] = record["timings"]["design"]["kajita"]
    out["meghdari"]["gait_solve_once_s"] = record.get("gait", {}).get("solve_wall_time_s")
    out["verdicts"] = {c["key"]: c["verdict"] for c in record["claims"]}
    return out


def _ms(stats: dict) -> str:
    return f"{1e3 * stats['median_s']:.3g} ({1e3 * stats['q25_s']:.3g}-{1e3 * stats['q75_s']:.3g})"


def _once(seconds) -> str:
    return "-" if seconds is None else f"{1e3 * seconds:.3g}"


def speeds_report(index: dict) -> str:
    """Markdown of ``index.json`` of ``slipgait compare --speeds``: one row per speed, the
    verdicts per speed, and the claim -> metric -> threshold -> rule table.

    Timings are medians with the interquartile range in brackets; the SLIP method's gait
    design (``find_gait`` through :func:`gait_at_speed`, seeded from the shipped library: at a
    speed of the library a polish of its row, between them an SLSQP solve) is timed once.
    """
    ok = [e for e in index["entries"] if e["status"] == "ok"]
    lines = [
        "| speed (m/s) | step (cm) | apex rise (mm) | cycle (s) | peak knee / hip, SLIP (N m) "
        "| peak knee / hip, Kajita (N m) | Kajita peak ankle (N m), largest CoP (mm) | "
        "positive work, SLIP / Kajita (J) | one hop on scipy's integrators, SLIP / Kajita (ms) "
        "| one hop, compiled SLIP engine / Kajita (ms) | gait design, SLIP find_gait (once) / "
        "Kajita (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in index["entries"]:
        if e["status"] != "ok":
            why = e.get("short_reason") or e["reason"]
            lines.append(f"| {e['speed_m_s']:g} | {e['status']}: {_cell(why)} |" + " |" * 9)
            continue
        s = e["summary"]
        m, k = s["meghdari"], s["kajita"]
        lines.append(
            f"| {e['speed_m_s']:g} | {100 * k['step_length_m']:.4g} | "
            f"{1e3 * k['apex_rise_m']:.4g} | {k['cycle_time_s']:.4g} | "
            f"{m['peak_abs_tau_knee_Nm']:.3g} / {m['peak_abs_tau_hip_Nm']:.3g} | "
            f"{k['peak_abs_tau_knee_Nm']:.3g} / {k['peak_abs_tau_hip_Nm']:.3g} | "
            f"{k['peak_abs_tau_ankle_Nm']:.2g}, {1e3 * k['cop_max_abs_m']:.2g} | "
            f"{m['positive_work_J']:.3g} / {k['positive_work_J']:.3g} | "
            f"{_ms(m['pattern_hop_time'])} / {_ms(k['pattern_hop_time'])} | "
            f"{_ms(m['pattern_hop_fast_time'])} / {_ms(k['pattern_hop_fast_time'])} | "
            f"{_once(m.get('gait_solve_once_s'))} / {_ms(k['design_time'])} |"
        )
    if ok:
        keys = [c.key for c in CLAIMS]
        lines += [
            "",
            "| claim | " + " | ".join(f"{e['speed_m_s']:g} m/s" for e in ok) + " |",
            "|---|" + "---|" * len(ok),
        ]
        for key in keys:
            lines.append(
                f"| {key} | " + " | ".join(e["summary"]["verdicts"][key] for e in ok) + " |"
            )
    lines += [
        "",
        "| claim | metric | thresholds | rule |",
        "|---|---|---|---|",
    ]
    for c in CLAIMS:
        th = ", ".join(f"{a} = {b:g}" for a, b in c.thresholds.items())
        lines.append(f"| {_cell(c.claim)} | {_cell(c.metric)} | {th} | {_cell(c.rule)} |")
    return "\n".join(lines) + "\n"
