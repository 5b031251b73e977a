"""The ``slipgait hop`` job: solve, simulate, sample and summarize, then write one directory.

The CLI parses and prints; this job runs the library (:mod:`slipgait.analysis`,
:mod:`slipgait.simulation`) and hands the results to :mod:`slipgait.io.results`, which writes
the directory (its layout is documented there) atomically.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from slipgait.analysis.periodic import (
    EQ11_LABELS,
    GAIT_VARIABLES,
    GaitSolveFailure,
    find_periodic_gait,
    floquet_multipliers,
    return_map,
)
from slipgait.analysis.summary import KEEP_HOPS, multiplier_record, run_hops
from slipgait.errors import ConfigError
from slipgait.io.config import Config
from slipgait.io.output import claim_output_directory
from slipgait.io.results import hop_directory, load_gait_problem, write_hop_files
from slipgait.simulation.hop import TouchdownState

__all__ = ["run_hop_job", "parse_perturbation", "feedback_for", "scheduled_feedback"]


def parse_perturbation(items: list[str] | None) -> dict[str, float]:
    """Parse ``NAME=VALUE`` items (NAME in theta1..3, dtheta1..3; rad, rad/s)."""
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in GAIT_VARIABLES[:6]:
            raise ConfigError(
                "--perturb", f"expected NAME=VALUE with NAME in theta1..3, dtheta1..3, got {item!r}"
            )
        try:
            v = float(value)
        except ValueError:
            raise ConfigError("--perturb", f"{name}: not a number: {value!r}") from None
        if not np.isfinite(v):
            raise ConfigError("--perturb", f"{name}: must be finite, got {value}")
        out[name] = out.get(name, 0.0) + v
    return out


def _state_vector(td: TouchdownState) -> np.ndarray:
    return np.concatenate((td.theta, td.dtheta))


def _gait_record(gait, mult, hop0) -> dict:
    plan = hop0.plan
    prof = gait.problem.profile
    record = {
        "touchdown_state": {
            "theta_rad": list(gait.touchdown.theta),
            "dtheta_rad_s": list(gait.touchdown.dtheta),
        },
        "flight_time_s": gait.flight_time,
        "flight_profile": {
            "kind": prof.resolved,
            "early_offset_rad": list(prof.early),
            "late_offset_rad": list(prof.late),
        },
        "flight_polynomials": {
            "description": "q_j(tau) = sum_k a_k tau^k, tau = time since takeoff (s), rad; "
            "coefficients of hop 0 (eq. 7 for the cubic)",
            "links": [lk.name for lk in gait.problem.chain.links[:2]],
            "coefficients": plan.coeffs.tolist(),
            "duration_s": plan.duration,
        },
        "residual": gait.residual,
        "residual_components": dict(zip(EQ11_LABELS, gait.residual_vector, strict=True)),
        "floquet_multipliers": [{"re": m.real, "im": m.imag, "abs": abs(m)} for m in mult],
        "stable": bool(np.all(np.abs(mult) < 1.0)),
        "free": list(gait.free),
        "held": [v for v in GAIT_VARIABLES if v not in gait.free],
        "solver": {
            "iterations": gait.iterations,
            "map_evaluations": gait.map_evaluations,
            "wall_time_s": gait.wall_time_s,
            "seed": gait.seed,
            "message": str(getattr(gait.raw, "message", "")),
        },
    }
    if gait.metrics is not None:
        record["metrics"] = dict(gait.metrics)
        record["binding_constraints"] = list(gait.binding)
    if gait.request is not None:
        r = gait.request
        record["request"] = {
            "speed_m_s": r.speed,
            "hop_height_m": r.hop_height,
            "criterion": r.criterion,
            "clearance_m": r.clearance,
            "friction_limit": r.friction_limit,
            "torque_limit_Nm": r.torque_limit,
        }
    return record


def feedback_for(gait, control, seed=None):
    """The loop (planned landing) and its designed feedback for ``gait``."""
    from slipgait.analysis.stabilize import stabilizing_feedback

    return stabilizing_feedback(gait, control, seed)


RAMP_RATE = 0.025
"""m/s per hop: how fast a speed schedule ramps from one speed to the next (measured: faster
ramps leave the feedback's basin)."""
SCHEDULE_STEP = 0.05
"""m/s: the gaits (and gains) of a speed schedule are designed every this much speed."""


MAX_SCHEDULE_HOPS = 10_000
"""Most hops of a speed schedule, in all: ``--hops``'s (and gait.hops') bound."""
MAX_SCHEDULE_SEGMENTS = 100
"""Most SPEED:HOPS items of a speed schedule (each speed's gaits are designed)."""


def parse_schedule(text: str, max_hops: int = MAX_SCHEDULE_HOPS) -> list[tuple[float, int]]:
    """``"0.2:20,1.0:40,0.2:20"`` -> [(0.2, 20), (1.0, 40), (0.2, 20)] (m/s, hops); at most
    ``max_hops`` hops in all."""
    if not text.strip():
        raise ConfigError("--speed-schedule", "empty: expected SPEED:HOPS items")
    items = text.split(",")
    if len(items) > MAX_SCHEDULE_SEGMENTS:
        raise ConfigError(
            "--speed-schedule", f"{len(items)} segments: at most {MAX_SCHEDULE_SEGMENTS}"
        )
    out = []
    for item in items:
        speed, sep, count = item.partition(":")
        try:
            v, n = float(speed), int(count)
        except ValueError:
            raise ConfigError(
                "--speed-schedule", f"expected SPEED:HOPS items, got {item!r}"
            ) from None
        if not sep or not (np.isfinite(v) and abs(v) <= 3.0) or not 1 <= n <= 100_000:
            raise ConfigError("--speed-schedule", f"expected SPEED:HOPS items, got {item!r}")
        out.append((v, n))
    total = sum(n for _, n in out)
    if total > max_hops:
        raise ConfigError(
            "--speed-schedule", f"{total} hops in all: at most {max_hops} (as --hops)"
        )
    return out


def check_ramp_rate(rate: float) -> float:
    """A speed schedule's ramp, m/s per hop, within (0, 1] (ConfigError ``--ramp-rate``)."""
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and 0.0 < rate <= 1.0):
        raise ConfigError("--ramp-rate", f"must be within (0, 1] m/s per hop, got {rate}")
    return float(rate)


def schedule_speeds(schedule: list[tuple[float, int]], rate: float = RAMP_RATE) -> np.ndarray:
    """The nominal speed of every hop: each segment's speed, reached from the previous one at
    ``rate`` m/s per hop (default :data:`RAMP_RATE`)."""
    speeds = []
    current = schedule[0][0]
    for v, n in schedule:
        for _ in range(n):
            current += float(np.clip(v - current, -rate, rate))
            speeds.append(current)
    return np.array(speeds)


def scheduled_feedback(config, schedule, loop0, fb0, design=feedback_for, rate=RAMP_RATE):
    """Hop -> feedback of the gait at the nearest grid speed (gain scheduling over the gait
    library: find_gait, the planned-landing loop and its design at each grid speed).
    ``design(gait, control, previous) -> (loop, feedback)`` designs each grid gait's loop
    (default :func:`feedback_for`; ``previous`` the loop of the grid speed before); ``rate``:
    the ramp between the schedule's speeds, m/s per hop (:func:`schedule_speeds`)."""
    from slipgait.analysis.library import find_gait

    speeds = schedule_speeds(schedule, rate)
    lo, hi = float(speeds.min()), float(speeds.max())
    grid = np.unique(np.round(np.append(np.arange(lo, hi + 1e-9, SCHEDULE_STEP), hi), 6))
    table = {}
    previous = None
    for v in sorted(grid, key=lambda v: abs(v - schedule[0][0])):  # outward: a continuous branch
        gait = find_gait(base=config.problem, request=replace(config.request, speed=float(v)))
        try:
            previous, table[float(v)] = design(gait, config.control, previous)
        except GaitSolveFailure:
            # the branch continued from the neighbour has no loop here: the loop of the gait
            # itself (measured 2026-12-15 with the landing window of benchmarks/sustained.py:
            # continued from 0.9 m/s the 0.95 m/s loop stops at residual 0.2, its torso
            # leaning on to 0.93 rad; designed afresh it is found, torso 0.74 rad)
            previous, table[float(v)] = design(gait, config.control, None)
    keys = np.array(sorted(table))

    def at(k: int):
        # the feedback of the two grid gaits around the hop's speed, interpolated (nominal
        # state, target, inputs, profile); the gain of the nearer one
        v = float(speeds[min(k, speeds.size - 1)])
        i = int(np.clip(np.searchsorted(keys, v) - 1, 0, max(keys.size - 2, 0)))
        a = table[float(keys[i])]
        if keys.size == 1:
            return a
        b = table[float(keys[i + 1])]
        w = float(np.clip((v - keys[i]) / (keys[i + 1] - keys[i]), 0.0, 1.0))

        def mix(x, y):
            return (1.0 - w) * np.asarray(x) + w * np.asarray(y)

        near = a if w < 0.5 else b
        prof = replace(
            a.profile,
            early=tuple(mix(a.profile.early, b.profile.early)),
            late=tuple(mix(a.profile.late, b.profile.late)),
        )
        return replace(
            near,
            nominal=mix(a.nominal, b.nominal),
            target=mix(a.target, b.target),
            base={key: float(mix(a.base[key], b.base[key])) for key in a.base},
            profile=prof,
        )

    at.speeds, at.rate = speeds, rate  # for the report
    return at


DRIFT_WARNING = 1e-3
"""Deviation of the last touchdown state from the gait (rad, rad/s; 2-norm) above which a run
of the gait warns that it drifts off (the open-loop gaits are unstable: multipliers > 1)."""


LEAN_WARNING = 0.4
"""rad: a solved gait whose torso leans more than this from the vertical at touchdown warns
(the paper's gaits lean a few hundredths of a radian; a robot change can make the solver find
one leaning 0.5 rad or more)."""
GUESS_WARNING = (0.2, 5.0)
"""(rad, rad/s): a gait solved from the configured touchdown state whose angles (rates) end up
further than this from it (largest difference) warns that it is not the gait near the guess."""


def _warnings(gait, touchdowns, perturb, speed=None, guess=None) -> list[str]:
    """Warnings about a run: drift off the gait, and a solved gait that moves backward, leans
    its torso beyond LEAN_WARNING or lands far from the guess (GUESS_WARNING), each with how to
    constrain it.  ``speed``: m/s of the run (summary); ``guess``: the configured touchdown
    state when the gait was solved from it."""
    out = []
    if gait is not None and not perturb:
        dev = float(np.linalg.norm(touchdowns[-1] - touchdowns[0]))
        if dev > DRIFT_WARNING:
            out.append(
                f"the run drifts off the periodic gait: the last touchdown state is {dev:.3g} "
                f"(rad, rad/s) from the gait after {len(touchdowns) - 1} hops (the gait is "
                "open-loop unstable; fewer hops, or hop-to-hop feedback)"
            )
    if gait is None:
        return out
    if gait.metrics is not None:
        speed = gait.metrics["speed"]
    asked = gait.request is not None and gait.request.speed is not None
    if speed is not None and speed < 0 and not (asked and gait.request.speed < 0):
        out.append(
            f"the solved gait moves backward (-x) at {speed:.3g} m/s: ask for a speed to fix the "
            "direction (--speed V with V > 0)"
        )
    lean = float(gait.touchdown.theta[-1])
    if abs(lean) > LEAN_WARNING:
        out.append(
            f"the solved gait leans the torso {lean:.3g} rad at touchdown (beyond "
            f"{LEAN_WARNING:g} rad): hold the torso angle (drop theta3 from [gait] free and set "
            "it in [touchdown] theta) or ask for a speed (--speed)"
        )
    if guess is not None and gait.request is None:
        d_angle = float(np.max(np.abs(np.subtract(gait.touchdown.theta, guess.theta))))
        d_rate = float(np.max(np.abs(np.subtract(gait.touchdown.dtheta, guess.dtheta))))
        if d_angle > GUESS_WARNING[0] or d_rate > GUESS_WARNING[1]:
            out.append(
                f"the solved gait is far from the configured touchdown state (angles differ by "
                f"up to {d_angle:.3g} rad, rates by {d_rate:.3g} rad/s; solver seed: "
                f"{gait.seed}): it is not the gait near the guess; hold more variables ([gait] "
                "free) or start from a nearer touchdown state"
            )
    return out


def given_gait(problem):
    """A gait read from a file, as a PeriodicGait (its residual and metrics evaluated)."""
    from slipgait.analysis.gaits import gait_metrics_of
    from slipgait.analysis.periodic import PeriodicGait, plan_end_residual

    res, _ = plan_end_residual(problem, problem.touchdown, problem.flight_time)
    return PeriodicGait(
        problem=problem,
        residual=float(np.linalg.norm(res)),
        residual_vector=tuple(float(v) for v in res),
        free=(),
        iterations=0,
        map_evaluations=1,
        wall_time_s=0.0,
        raw=None,
        seed="file",
        metrics=gait_metrics_of(problem),
    )


def _rate(dev: list[float]) -> float | None:
    """Geometric mean of the last (up to) 3 hop-to-hop ratios of the deviation."""
    k = min(3, len(dev) - 1)
    if k < 1 or dev[-1 - k] <= 0:
        return None
    return float((dev[-1] / dev[-1 - k]) ** (1.0 / k))


def _perturbation_study(gait, hops, x_star, start, n_hops):
    """Deviation of each touchdown from the gait: the simulated hops and the plan-end map."""
    dev_sim = [float(np.linalg.norm(start - x_star))]
    for hop in hops:
        td = hop.next_touchdown
        x = np.concatenate((td["theta"], td["dtheta_after_impact"]))
        dev_sim.append(float(np.linalg.norm(x - x_star)))
    dev_map = [dev_sim[0]]
    x = start.copy()
    for _ in range(n_hops):
        try:
            x = return_map(gait, x[:3], x[3:])
        except Exception:  # noqa: BLE001 - a diverged map ends the comparison
            break
        dev_map.append(float(np.linalg.norm(x - x_star)))
    return dev_sim, dev_map


MAX_TRAJECTORY_ROWS = 5_000_000
"""Most trajectory.csv rows a run may need at worst (about 2 GB of samples in memory, 5 GB of
CSV): every row is sampled in memory before it is written."""
MAX_INTEGRATOR_STEPS = 2_000_000
"""Most integrator steps over the hops a run keeps, at worst (each keeps its dense output,
about 100 numbers per step: 1.6 GB)."""


def check_work(config: Config, hops: int) -> None:
    """Refuse, before any work, a run whose size from the configuration is too large.

    At worst a hop lasts ``max_stance_time + max_flight_time`` (the failures stop it there),
    so the trajectory of the kept hops (all of them, or 2 KEEP_HOPS of a long run) has at most
    ``sample_rate_hz`` times that many rows per hop, and the integrator takes at most that time
    over ``max_step`` steps per hop.  ConfigError naming the option and the limit.
    """
    opt = config.problem.options
    kept = 2 * KEEP_HOPS if hops > 4 * KEEP_HOPS else hops
    span = opt.max_stance_time + opt.max_flight_time
    rows = config.output.sample_rate_hz * span * kept
    if rows > MAX_TRAJECTORY_ROWS:
        raise ConfigError(
            "output.sample_rate_hz",
            f"{config.output.sample_rate_hz:g} Hz x up to {span:g} s per hop "
            f"(simulation.max_stance_time + max_flight_time) x {kept} hops in the trajectory "
            f"= {rows:.3g} rows, above the limit of {MAX_TRAJECTORY_ROWS:.3g}: lower the rate, "
            "the time limits or the hops",
        )
    steps = span / opt.max_step * kept
    if steps > MAX_INTEGRATOR_STEPS:
        raise ConfigError(
            "simulation.max_step",
            f"{opt.max_step:g} s allows up to {steps:.3g} integrator steps over {kept} hops of "
            f"up to {span:g} s, above the limit of {MAX_INTEGRATOR_STEPS:.3g}: a larger "
            "max_step, shorter time limits or fewer hops",
        )


def run_hop_job(
    config: Config,
    out_dir: Path,
    figures: bool = True,
    hops: int | None = None,
    solve: bool | None = None,
    perturb: dict[str, float] | None = None,
    gait_file: str | None = None,
    stabilize: bool | None = None,
    disturbances=None,
    schedule: list[tuple[float, int]] | None = None,
    ramp_rate: float = RAMP_RATE,
) -> dict:
    """Run ``slipgait hop`` for ``config`` and write the results directory ``out_dir``.

    With ``solve`` (default from ``config.gait``) the periodic gait nearest the configured
    touchdown state is found first (:func:`~slipgait.analysis.periodic.find_periodic_gait`), its
    Floquet multipliers computed, and ``hops`` consecutive hops of it simulated, each flight
    re-planned from its actual takeoff toward the gait's touchdown state.  ``perturb`` starts
    the hops off the gait by the given amounts.  ``schedule`` ([(speed, hops), ...]) runs
    the stabilized hopper through those speeds, ramped at ``ramp_rate`` m/s per hop and
    gain-scheduled over the gait library (:func:`scheduled_feedback`).  Returns the summary
    dictionary.
    """
    t_start = time.perf_counter()
    claim_output_directory(out_dir)  # a destination that may not be replaced: before any work
    gopt = config.gait
    stabilize = config.control.stabilize if stabilize is None else stabilize
    ramp_rate = check_ramp_rate(ramp_rate)
    if schedule:
        stabilize = True
        hops = sum(n for _, n in schedule)
        if hops > MAX_SCHEDULE_HOPS:
            raise ConfigError(
                "--speed-schedule", f"{hops} hops in all: at most {MAX_SCHEDULE_HOPS}"
            )
        config = replace(config, request=replace(config.request, speed=schedule[0][0]))
    hops = gopt.hops if hops is None else hops
    check_work(config, hops)
    solve = gopt.solve if solve is None else solve
    perturb = perturb or {}
    if perturb and not solve:
        raise ConfigError("--perturb", "a perturbation needs the periodic gait: drop --no-solve")
    gait = mult = None
    request = config.request
    if gait_file is not None:
        gait = given_gait(load_gait_problem(gait_file, config.problem))
    elif solve and (request.speed is not None or request.hop_height is not None):
        from slipgait.analysis.library import find_gait

        gait = find_gait(base=config.problem, request=request)
    elif solve:
        gait = find_periodic_gait(config.problem, free=gopt.free, tol=gopt.tolerance)
    feedback = loop = None
    if stabilize and gait is None:
        raise ConfigError("--stabilize", "the feedback needs the periodic gait: drop --no-solve")
    if gait is not None:
        mult, _ = floquet_multipliers(gait)
        run_problem = replace(gait.problem, flight_time=None)  # each flight re-planned
        target = gait.touchdown
        if stabilize:
            loop, feedback = feedback_for(gait, config.control)
            if schedule:
                feedback = scheduled_feedback(config, schedule, loop, feedback, rate=ramp_rate)
            run_problem = replace(run_problem, touchdown=TouchdownState.from_vector(loop.nominal))
            target = None
    else:
        run_problem, target = config.problem, None
    t_gait = time.perf_counter() - t_start

    start = _state_vector(run_problem.touchdown)
    for name, value in perturb.items():
        start[GAIT_VARIABLES.index(name)] += value
    start_td = TouchdownState(tuple(start[:3]), tuple(start[3:]))
    with hop_directory(out_dir, config) as tmp:
        summary, failure = _run_and_write(
            tmp, out_dir, config, run_problem, start_td, hops, target, feedback, disturbances,
            gait, mult, loop, perturb, start, figures, t_start, t_gait,
        )  # fmt: skip
    if failure is not None:  # the completed hops are on disk (--perturb too): now exit 3
        done = summary["hops_completed"]
        failure.args = (f"{failure.args[0]} (hops 0..{done - 1} written to {out_dir})",)
        raise failure
    return summary


def _run_and_write(
    tmp, out_dir, config, run_problem, start_td, hops, target, feedback, disturbances, gait,
    mult, loop, perturb, start, figures, t_start, t_gait,
):  # fmt: skip
    from slipgait.io.tables import format_cell

    stream = (tmp / "hops.csv").open("w", encoding="utf-8", newline="")
    columns: list[str] = []

    def on_record(record):
        if not columns:
            columns.extend(record)
            stream.write(",".join(columns) + "\n")
        stream.write(",".join(format_cell(record[c]) for c in columns) + "\n")
        stream.flush()

    try:
        run = run_hops(
            replace(run_problem, touchdown=start_td), hops, target, feedback=feedback,
            disturbances=disturbances, sample_rate=config.output.sample_rate_hz,
            on_record=on_record, table="hops.csv",
        )  # fmt: skip
    finally:
        stream.close()
    hop_list, failure, traj, summary = run.hops, run.failure, run.trajectory, run.summary
    touchdowns = run.touchdowns
    if feedback is not None:
        fb = feedback(0) if callable(feedback) and not hasattr(feedback, "command") else feedback
        summary["feedback"] = {
            "inputs": list(fb.inputs),
            "method": config.control.method,
            "landing_speed_m_s": loop.landing_speed,
            "landing_vx_m_s": loop.base.get("landing_vx"),
            "rest_length_preload": loop.base.get("rest_length"),
            "impact_energy_loss_J": loop.impact_energy_loss_J,
            "open_loop_multipliers_of_the_controlled_map": multiplier_record(fb.open_loop),
        }
        if hasattr(feedback, "speeds"):  # a speed schedule (scheduled_feedback)
            summary["speed_schedule"] = {
                "ramp_m_s_per_hop": feedback.rate,
                "hop_speeds_m_s": feedback.speeds.tolist(),
            }
    if disturbances is not None:
        d = disturbances
        summary["disturbances"] = {
            "noise_theta_rad": d.noise_theta, "noise_dtheta_rad_s": d.noise_dtheta,
            "seed": d.seed, "pushes_m_s": {str(k): list(v) for k, v in sorted(d.pushes.items())},
            "ground_steps_m": {str(k): v for k, v in sorted(d.steps.items())},
            "known_steps": d.known_steps,
        }  # fmt: skip
    summary["failure"] = None if failure is None else failure.record()
    from_guess = gait is not None and gait.seed not in ("file", "request")
    summary["warnings"] = _warnings(
        gait, touchdowns, perturb or feedback is not None, speed=summary.get("forward_speed_m_s"),
        guess=config.problem.touchdown if from_guess else None,
    )  # fmt: skip
    gait_rec = None
    if gait is not None:
        gait_rec = _gait_record(gait, mult, hop_list[0])
        summary["floquet_multipliers"] = gait_rec["floquet_multipliers"]
        summary["stable"] = gait_rec["stable"]
        summary["gait_residual"] = gait.residual
        summary["gait_solve_time_s"] = t_gait
        summary["gait_map_evaluations"] = gait.map_evaluations
    perturbation = None
    if perturb:
        x_star = _state_vector(gait.touchdown)
        dev_sim, dev_map = _perturbation_study(gait, hop_list, x_star, start, hops)
        lam = float(np.max(np.abs(mult)))
        perturbation = {
            "hop": np.arange(len(dev_sim)),
            "deviation_simulated": np.array(dev_sim),
            "deviation_return_map": np.array(dev_map + [np.nan] * (len(dev_sim) - len(dev_map))),
            # the slope of the largest multiplier, drawn through the last hop (the start also
            # excites the faster modes, which die out)
            "predicted": dev_sim[-1] * lam ** (np.arange(len(dev_sim)) - (len(dev_sim) - 1)),
        }
        summary["perturbation"] = {
            "applied": perturb,
            "deviation_per_hop": dev_sim,
            "return_map_deviation_per_hop": dev_map,
            "largest_multiplier_abs": lam,
            "observed_rate_last_3_hops": _rate(dev_sim),
            "failure": None if failure is None else str(failure),
        }
    if gait_rec is not None and feedback is not None:
        gait_rec["closed_loop_multipliers"] = summary["closed_loop_multipliers"]
        gait_rec["stable_closed_loop"] = summary["stable_closed_loop"]
        gait_rec["feedback"] = summary["feedback"]
    write_hop_files(
        tmp,
        Path(out_dir).name,
        config,
        traj,
        summary,
        gait_record=gait_rec,
        perturbation=perturbation,
        figures=figures,
        t_start=t_start,
        solved=None if gait is None else replace(config, problem=run_problem),
    )
    return summary, failure
