"""Summary numbers of simulated hops (``summary.json``) and the comparison with the paper.

Definitions (per hop, then over all hops where there are several):

* tracking errors: max |rho - r|, |psi - phi| over the stance samples;
* ground-force error: max |F_biped - F_slip| (Euclidean, N) over the stance samples, with
  F_biped = M (a_c + g e_y) from the biped's own dynamics and F_slip = F(r) along the leg;
* angular-momentum drift: max |L(t) - L(0)| / max_t sum_i |l_i(t)|, with l_i the
  contributions of each link to L about the CoM; a relative measure that stays meaningful when
  L itself is close to zero;
* required friction coefficient: max |F_x / F_y| over stance samples with
  F_y > 1e-6 max F_y (the ratio tends to |tan psi| at both ends, where both vanish);
* step length: foot displacement from one touchdown to the next; forward speed = step / cycle;
* positive (negative) work: integral of the positive (negative) part of each joint's power
  tau_j (q_j' - q_{j-1}'), per hop.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from slipgait.analysis.trajectory import FLIGHT, STANCE, torque_names
from slipgait.simulation.hop import HopResult

__all__ = ["summarize", "PAPER_REPORTED", "KEEP_HOPS", "HopsRun", "run_hops", "multiplier_record"]

PAPER_REPORTED = {
    "cycle_time_s": 0.14,
    "stance_fraction": 2.0 / 3.0,
    "slip_r_range_m": (0.17, 0.19),
    "slip_phi_range_rad": (-0.3, 0.05),
    "peak_grf_y_N": 20.0,
    "grf_x_range_N": (-2.5, 0.5),
    "torque_range_Nm": (-66.0, 44.0),
    "grf_error_N": (0.2, 0.4),
}
"""The paper's reported numbers, read off its figures (docs/method.md sec. 5)."""


def _link_momentum_scale(chain, traj, rows) -> float:
    n = chain.n
    scale = 0.0
    for i in np.flatnonzero(rows):
        q = np.array([traj[f"theta{j + 1}"][i] for j in range(n)])
        dq = np.array([traj[f"dtheta{j + 1}"][i] for j in range(n)])
        pos = chain.link_coms(q) - chain.com(q)
        vel = chain.link_com_velocities(q, dq) - chain.com_velocity(q, dq)
        parts = chain.m * (pos[:, 0] * vel[:, 1] - pos[:, 1] * vel[:, 0]) - chain.inertia * dq
        scale = max(scale, float(np.abs(parts).sum()))
    return scale


def _joint_work(chain, traj) -> tuple[float, float]:
    """Positive and negative mechanical work of the joint motors over the trajectory, J.

    Joint j (between links j-1 and j) has power tau_j (q_j' - q_{j-1}'); its positive part is
    integrated by the trapezoid rule over the samples (the repeated event rows add nothing).
    """
    t = traj["t"]
    pos = neg = 0.0
    for j, name in enumerate(torque_names(chain)):
        rel = traj[f"dtheta{j + 2}"] - traj[f"dtheta{j + 1}"]
        power = traj[f"tau_{name}"] * rel
        pos += float(np.trapezoid(np.maximum(power, 0.0), t))
        neg += float(np.trapezoid(np.minimum(power, 0.0), t))
    return pos, neg


def summarize(hops: Sequence[HopResult], traj: dict[str, np.ndarray]) -> dict:
    """Summary dictionary of consecutive hops and their sampled trajectory."""
    chain = hops[0].problem.chain
    names = torque_names(chain)
    stance = traj["phase"] == STANCE
    flight = traj["phase"] == FLIGHT
    t_total = hops[-1].flight.t1 - hops[0].stance.t0
    t_stance = sum(h.stance.duration for h in hops)
    t_flight = sum(h.flight.duration for h in hops)
    step = hops[-1].next_touchdown["foot_position"][0] - hops[0].stance.foot_x
    fy = traj["grf_y"]
    fx = traj["grf_x"]
    loaded = stance & (fy > 1e-6 * np.max(fy[stance]))
    grf_err = np.hypot(fx - traj["slip_grf_x"], fy - traj["slip_grf_y"])
    L = traj["angular_momentum"]
    drift = float(
        np.max(np.abs(L - L[0])) / _link_momentum_scale(chain, traj, np.ones_like(stance))
    )
    last = hops[-1]
    out = {
        "hops": len(hops),
        "cycle_time_s": t_total / len(hops),
        "stance_time_s": t_stance / len(hops),
        "flight_time_s": t_flight / len(hops),
        "stance_fraction": t_stance / t_total,
        "planned_flight_time_s": float(np.mean([h.plan.duration for h in hops])),
        "step_length_m": step / len(hops),
        "forward_speed_m_s": step / t_total,
        "peak_grf_y_N": float(np.max(fy)),
        "min_stance_grf_y_N": float(np.min(fy[stance])),
        "grf_x_range_N": [float(np.min(fx[stance])), float(np.max(fx[stance]))],
        "slip_r_range_m": [
            float(np.nanmin(traj["slip_r"])),
            float(np.nanmax(traj["slip_r"])),
        ],
        "slip_phi_range_rad": [
            float(np.nanmin(traj["slip_phi"])),
            float(np.nanmax(traj["slip_phi"])),
        ],
        "max_rho_error_m": float(np.max(np.abs(traj["rho"] - traj["slip_r"])[stance])),
        "max_psi_error_rad": float(np.max(np.abs(traj["psi"] - traj["slip_phi"])[stance])),
        "max_grf_error_N": float(np.max(grf_err[stance])),
        "angular_momentum_about_com": float(L[0]),
        "angular_momentum_drift": drift,
        "required_friction_coefficient": float(np.max(np.abs(fx[loaded] / fy[loaded]))),
        "periodicity_residual": last.residual["eq11_norm"],
        "periodicity_residual_components": dict(
            zip(last.residual["eq11_labels"], last.residual["eq11"], strict=True)
        ),
        "touchdown_mismatch_norm": last.residual["full_norm"],
        "touchdown_time_minus_plan_s": last.residual["touchdown_time_minus_plan_s"],
        "touchdown_state": {
            "theta_rad": list(hops[0].problem.touchdown.theta),
            "dtheta_rad_s": list(hops[0].problem.touchdown.dtheta),
        },
        "takeoff_state": {
            "theta_rad": last.takeoff["theta"],
            "dtheta_rad_s": last.takeoff["dtheta"],
        },
        "next_touchdown_state": {
            "theta_rad": last.next_touchdown["theta"],
            "dtheta_rad_s": last.next_touchdown["dtheta"],
            "foot_position_m": last.next_touchdown["foot_position"],
            "foot_velocity_m_s": last.next_touchdown["foot_velocity"],
        },
        "slip_rest_length_m": hops[0].slip.rest_length,
        "slip_stiffness_N_m": hops[0].slip.spring.stiffness,
        "solver_rhs_evaluations": int(sum(h.stance.raw.nfev + h.flight.raw.nfev for h in hops)),
    }
    work_pos, work_neg = _joint_work(chain, traj)
    out["positive_work_J"] = work_pos / len(hops)
    out["negative_work_J"] = work_neg / len(hops)
    for name in names:
        tau = traj[f"tau_{name}"]
        out[f"peak_abs_tau_{name}_Nm"] = float(np.max(np.abs(tau)))
        out[f"peak_abs_tau_{name}_stance_Nm"] = float(np.max(np.abs(tau[stance])))
        out[f"peak_abs_tau_{name}_flight_Nm"] = float(np.max(np.abs(tau[flight])))
        out[f"tau_{name}_range_Nm"] = [float(np.min(tau)), float(np.max(tau))]
    return out


KEEP_HOPS = 5
"""A run of more than 4 KEEP_HOPS hops keeps the first and the last KEEP_HOPS of them for the
trajectory and the figures, and summarizes the first KEEP_HOPS (the per-hop table has every
hop)."""


def multiplier_record(mult) -> list[dict]:
    """Multipliers as JSON records (re, im, abs)."""
    return [{"re": float(m.real), "im": float(m.imag), "abs": float(abs(m))} for m in mult]


@dataclass
class HopsRun:
    """A run of consecutive hops, as :func:`run_hops` leaves it.

    ``hops``: the kept hops (all of a short run; the first and last KEEP_HOPS of a long one),
    ``kept``: their numbers; ``records``: one :func:`~slipgait.simulation.hop.hop_record` per
    completed hop; ``failure``: the SimulationFailure that ended the run, or None;
    ``trajectory``: the kept hops sampled; ``summary``: the numbers every run reports;
    ``touchdowns``: the touchdown states (start, then after each kept hop's impact);
    ``seconds``: wall time of the simulation."""

    hops: list
    kept: list[int]
    records: list[dict]
    failure: object
    trajectory: dict
    summary: dict
    touchdowns: list[np.ndarray]
    seconds: float


def run_hops(
    problem,
    hops: int,
    target=None,
    feedback=None,
    disturbances=None,
    sample_rate: float = 4000.0,
    on_record=None,
    table: str = "the hops table",
) -> HopsRun:
    """Simulate ``hops`` hops from ``problem.touchdown``
    (:func:`~slipgait.simulation.hop.simulate_hops_until_failure` with ``target``,
    ``feedback``, ``disturbances``), keep and sample them (KEEP_HOPS), and summarize: the
    per-hop numbers (:func:`summarize`, of the first KEEP_HOPS of a long run), the wall times,
    the touchdown states and their spread, the hops requested/completed/kept, the worst
    deviation from the gait and the worst physics checks over every hop, and the closed loop's
    multipliers with a feedback.  ``on_record(record)`` sees each hop's record as it comes (to
    stream it); ``table`` names where every hop is (for ``summary_hops``).  Raises the failure
    when not even the first hop completes."""
    import time

    from slipgait.analysis.trajectory import sample_hops
    from slipgait.simulation.hop import simulate_hops_until_failure

    long_run = hops > 4 * KEEP_HOPS
    kept: list[int] = []
    records: list[dict] = []

    def keep(k: int) -> bool:
        ok = not long_run or k < KEEP_HOPS or k >= hops - KEEP_HOPS
        if ok:
            kept.append(k)
        return ok

    def on_hop(k, hop, record):
        if on_record is not None:
            on_record(record)
        records.append(record)

    t0 = time.perf_counter()
    hop_list, failure = simulate_hops_until_failure(
        problem, hops, target, feedback=feedback, disturbances=disturbances, on_hop=on_hop,
        keep=keep,
    )  # fmt: skip
    seconds = time.perf_counter() - t0
    if not hop_list:
        raise failure
    traj = sample_hops(hop_list, sample_rate, numbers=kept)
    if long_run:  # the per-hop numbers: the first block of consecutive hops
        first = hop_list[:KEEP_HOPS]
        summary = summarize(first, sample_hops(first, sample_rate))
        summary["summary_hops"] = f"0..{KEEP_HOPS - 1} (every hop: {table})"
    else:
        summary = summarize(hop_list, traj)
    summary["wall_time_s"] = seconds / len(records)
    summary["wall_time_all_hops_s"] = seconds
    touchdowns = [problem.touchdown.vector] + [
        np.concatenate((h.next_touchdown["theta"], h.next_touchdown["dtheta_after_impact"]))
        for h in hop_list
    ]
    summary["touchdown_states"] = [x.tolist() for x in touchdowns]
    summary["touchdown_state_spread"] = float(np.max(np.ptp(np.array(touchdowns), axis=0)))
    summary["hops_requested"] = hops
    summary["hops_completed"] = len(records)
    summary["hops_in_trajectory"] = kept
    summary["max_deviation_from_gait"] = max(
        (r["deviation"] for r in records if np.isfinite(r["deviation"])), default=None
    )
    for key in ("max_tracking_error_m", "max_tracking_error_rad", "max_grf_error_N"):
        summary[f"all_hops_{key}"] = max(r[key] for r in records)
    summary["all_hops_angular_momentum_drift"] = max(r["angular_momentum_drift"] for r in records)
    summary["stabilized"] = feedback is not None
    if feedback is not None:
        fb = feedback(0) if callable(feedback) and not hasattr(feedback, "command") else feedback
        summary["closed_loop_multipliers"] = multiplier_record(fb.closed_loop)
        summary["stable_closed_loop"] = bool(np.all(np.abs(fb.closed_loop) < 1.0))
    return HopsRun(hop_list, kept, records, failure, traj, summary, touchdowns, seconds)
