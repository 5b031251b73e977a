"""The ``slipgait validate`` job: our gaits in MuJoCo, results written.

Two controllers (``--controller``):

* ``closed-loop`` (default): :class:`~slipgait.control.hopper.HoppingController` runs on
  MuJoCo's state (:func:`slipgait.validation.closed_loop.run_closed_loop`), with the hop-to-hop
  feedback of each gait (by default the straight landing's loop,
  ``leg_impact_feedback`` of :mod:`slipgait.analysis.stabilize`; ``straight_landing=False``:
  the planned landing's, ``design_feedback``; ``stabilizer=False`` runs the same without it).
  Gaits: the default periodic gait, a gait at a requested speed (``find_gait``), a gait file,
  or a speed schedule, ramped and gain-scheduled as ``slipgait hop --speed-schedule`` does.
  ``hops.csv`` is streamed into the output's temporary folder hop by hop.
* ``feed-forward``: the torque tape of our own simulation replayed
  (:func:`slipgait.validation.mujoco_replay.validate_in_mujoco`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from slipgait.errors import ConfigError
from slipgait.io.config import Config
from slipgait.io.output import atomic_directory, claim_output_directory
from slipgait.io.results import (
    hop_stream,
    keep_finished_hops,
    load_gait,
    load_gait_problem,
    write_closed_loop_outputs,
    write_validation_directory,
)

__all__ = [
    "run_validate_job",
    "run_closed_loop_job",
    "parse_speed_schedule",
    "STRAIGHT_LANDING_SPEED",
    "STRAIGHT_LANDING_CLEARANCE",
    "STRAIGHT_LANDING_GAINS",
    "STRAIGHT_LANDING_PRELOAD_GUESS",
]

STRAIGHT_LANDING_SPEED = 0.07
"""m/s: the straight landing's downward foot speed (``straight_landing``).  Measured
2026-12-15 on MuJoCo's default contact, 200 hops at 1.0 m/s with a 0.2 mm clearance: 0.1 m/s
gave the force within 5.2 % of the SLIP's (RMS), 0.07 m/s 4.2 %; both slipped under 0.8 mm."""
STRAIGHT_LANDING_CLEARANCE = 2e-4
"""m: the straight landing's approach starts this high above the ground (at 0.07 m/s: ~3 ms).
Measured as above at 0.5 m/s and a 0.1 m/s landing: 0.1 mm let the foot arrive at -0.04 +-
0.04 m/s horizontally (slip up to 1.1 mm), 0.2 mm 0.37 mm, 0.3 mm 0.39 mm."""
STRAIGHT_LANDING_PRELOAD_GUESS = 0.015
"""The rest-length preload from which the straight loop's fixed point is solved (where no
neighbouring loop seeds it; ``leg_impact_feedback(preload_guess=...)``).  Measured 2026-12-15:
from 0 the solve finds another branch at 0.6-0.7 m/s (preload -0.013, force within 7.5 % of
the SLIP's on MuJoCo's default contact, 40 hops), from 0.015 the branch of the other speeds
(+0.015, 3.7 % at 0.6 m/s)."""
STRAIGHT_LANDING_GAINS = {"momentum_gain": 1000.0, "approach_gain": 1000.0}
"""The controller's gains the straight landing needs where they are not given: the stance's
angular momentum regulation (1/s; it takes the touchdown's impulse across the leg back) and
the approach's velocity loop (1/s; 200 1/s converged only 20-40 % within the ~2 ms
approach)."""


MAX_HOPS = 1000
"""Most hops of one MuJoCo run (``--hops``, and a ``--speed-schedule`` in all)."""
MIN_TIMESTEP = 1e-6
"""s: MuJoCo's finest step (``--timestep``); the stiffest contact needs 5e-5 s."""
MAX_MUJOCO_STEPS = 50_000_000
"""Most MuJoCo steps a run may need at worst (about 4,000 steps per second of wall time here:
3.5 hours).  1,000 hops at the feed-forward replay's 5e-5 s are 3e7 at worst; the closed
loop's default 5e-4 s, 3e6."""


def check_mujoco_work(config: Config, hops: int, timestep: float) -> None:
    """Refuse, before any work, a MuJoCo run whose step count could pass MAX_MUJOCO_STEPS:
    ``hops`` x (simulation.max_stance_time + max_flight_time) / ``timestep`` (a hop lasts at
    most that long, as :func:`slipgait.jobs.hop.check_work` counts it).  ConfigError naming
    ``--timestep``."""
    if not (math.isfinite(timestep) and MIN_TIMESTEP <= timestep):
        raise ConfigError("--timestep", f"must be at least {MIN_TIMESTEP:g} s, got {timestep!r}")
    opt = config.problem.options
    span = opt.max_stance_time + opt.max_flight_time
    steps = hops * span / timestep
    if steps > MAX_MUJOCO_STEPS:
        raise ConfigError(
            "--timestep",
            f"{timestep:g} s x {hops} hops of up to {span:g} s (simulation.max_stance_time + "
            f"max_flight_time) = {steps:.3g} MuJoCo steps, above the limit of "
            f"{MAX_MUJOCO_STEPS:.3g}: a larger timestep, fewer hops or shorter time limits",
        )


def run_validate_job(
    config: Config,
    out_dir: Path,
    hops: int,
    settings,
    gait_path: str | None = None,
    figures: bool = True,
    progress=None,
) -> dict:
    """Solve the gait (or read ``gait_path``), replay it in MuJoCo
    (:func:`slipgait.validation.mujoco_replay.validate_in_mujoco`, the feed-forward tape) and
    write ``out_dir``; returns the summary.  ``progress(line)`` is called as each stage starts."""
    from slipgait.validation.mujoco_replay import validate_in_mujoco

    def say(line: str) -> None:
        if progress is not None:
            progress(line)

    claim_output_directory(out_dir)
    check_mujoco_work(config, hops, min(settings.timestep, settings.stance_timestep))
    gait_source: dict = {"file": gait_path} if gait_path else {"solved": True}
    if gait_path:
        td, flight_time = load_gait(gait_path, config.problem.chain.n)
        problem = replace(config.problem, touchdown=td, target=None, flight_time=None)
        gait_source["flight_time_s"] = flight_time
    else:
        from slipgait.analysis.periodic import find_periodic_gait

        say("solving the periodic gait")
        gopt = config.gait
        gait = find_periodic_gait(config.problem, free=gopt.free, tol=gopt.tolerance)
        problem = replace(gait.problem, flight_time=None)
        gait_source.update(residual=gait.residual, flight_time_s=gait.flight_time)
    say(f"replaying the stances and {hops} hops in MuJoCo")
    result = validate_in_mujoco(problem, hops, settings)
    summary = dict(result.summary)
    summary["controller"] = "feed-forward"
    summary["gait_source"] = gait_source
    say(f"writing {out_dir}" + (" (figures)" if figures else ""))
    write_validation_directory(out_dir, summary, result, figures=figures)
    return summary


# ============================================================================ gait schedules
def parse_speed_schedule(text: str) -> list[tuple[float, int]]:
    """``"0.2:20,1.0:40,0.2:20"`` -> [(0.2, 20), (1.0, 40), (0.2, 20)] (m/s, hops), as
    ``slipgait hop --speed-schedule`` reads it."""
    from slipgait.jobs.hop import parse_schedule

    return parse_schedule(text, MAX_HOPS)


class _Cached:
    """Hop index -> NominalGait, each built once."""

    def __init__(self, build: Callable[[int], object], hops: int) -> None:
        self.build, self.hops, self.cache = build, hops, {}

    def __call__(self, k: int):
        k = min(max(k, 0), self.hops - 1)
        if k not in self.cache:
            self.cache[k] = self.build(k)
        return self.cache[k]


def _scheduled(config: Config, schedule, design, hops_out: list, rate: float, loop_design=None):
    """Hop -> NominalGait over a speed schedule, as ``slipgait hop --speed-schedule`` runs it:
    every hop's nominal speed ramps from one segment to the next at ``rate`` m/s per hop
    (:func:`slipgait.jobs.hop.schedule_speeds`); with the stabilizer the
    feedback is gain-scheduled over the library's gaits every
    :data:`slipgait.jobs.hop.SCHEDULE_STEP` (the hop job's schedule: nominal state, target,
    inputs and profile interpolated), without it each hop follows the library gait nearest
    its speed on that grid.  ``loop_design``: the grid gaits' designer given to
    ``scheduled_feedback`` (default: its own, :func:`slipgait.jobs.hop.feedback_for`)."""
    from slipgait.analysis.library import find_gait
    from slipgait.control.hopper import NominalGait
    from slipgait.jobs.hop import SCHEDULE_STEP, schedule_speeds, scheduled_feedback

    speeds = schedule_speeds(list(schedule), rate)
    hops_out.append(len(speeds))
    kpm = config.problem.stiffness_per_mass
    if design is not None:
        extra = {} if loop_design is None else {"design": loop_design}
        at = scheduled_feedback(config, list(schedule), None, None, rate=rate, **extra)

        def build(k):
            fb = at(k)
            return NominalGait(fb.nominal, kpm, fb.profile, None, fb, float(speeds[k]))

        return _Cached(build, len(speeds)), speeds
    lo, hi = float(speeds.min()), float(speeds.max())
    grid = np.unique(np.round(np.append(np.arange(lo, hi + 1e-9, SCHEDULE_STEP), hi), 6))
    table = {}
    for v in grid:
        gait = find_gait(base=config.problem, request=replace(config.request, speed=float(v)))
        table[float(v)] = _nominal(gait, None, float(v))
    keys = np.array(sorted(table))

    def nearest(k):
        return table[float(keys[np.argmin(np.abs(keys - speeds[k]))])]

    return _Cached(nearest, len(speeds)), speeds


def _design(stabilizer: bool, feedback_design: Callable | None, config: Config):
    """The feedback designer: the given one, or the one of ``slipgait hop --stabilize`` (the
    loop with the configured planned landing, ``[control]``, and its LQR or deadbeat gains:
    :func:`slipgait.analysis.stabilize.design_feedback`), or None (with the reason)."""
    if not stabilizer:
        return None, "off (--no-stabilizer)"
    if feedback_design is not None:
        return feedback_design, getattr(feedback_design, "__qualname__", repr(feedback_design))
    try:
        from slipgait.jobs.hop import feedback_for
    except ImportError as exc:
        return None, f"unavailable: slipgait.analysis.stabilize.design_feedback ({exc})"
    control = config.control

    def design(gait):
        return feedback_for(gait, control)[1]

    return design, (
        f"slipgait.analysis.stabilize.design_feedback ({control.method}, planned landing at "
        f"{control.landing_speed:g} m/s)"
    )


def _nominal(gait, feedback, speed: float):
    from slipgait.control.hopper import NominalGait

    p = gait.problem
    x = gait.touchdown.vector if feedback is None else np.asarray(feedback.nominal, float)
    profile = getattr(feedback, "profile", None) or p.profile
    return NominalGait(
        touchdown=x,
        stiffness_per_mass=p.stiffness_per_mass,
        profile=profile,
        flight_time=None,
        feedback=feedback,
        speed=speed,
    )


def _gait_record(gait, feedback, speed: float, hops: int, first_hop: int) -> dict:
    rec = {
        "speed_m_s": speed,
        "first_hop": first_hop,
        "hops": hops,
        "touchdown_theta_rad": list(gait.touchdown.theta),
        "touchdown_dtheta_rad_s": list(gait.touchdown.dtheta),
        "flight_time_s": gait.flight_time,
        "residual": gait.residual,
        "profile": gait.problem.profile.resolved,
        "stiffness_per_mass": gait.problem.stiffness_per_mass,
    }
    if feedback is not None:
        rec["feedback"] = {
            "inputs": list(feedback.inputs),
            "gain_max_abs": float(np.max(np.abs(feedback.gain), initial=0.0)),
            "open_loop_multipliers_abs": np.abs(feedback.open_loop).tolist(),
            "closed_loop_multipliers_abs": np.abs(feedback.closed_loop).tolist(),
            "nominal": np.asarray(feedback.nominal, float).tolist(),
        }
    return rec


def _loop_speed(gait, feedback) -> float:
    """m/s: the speed of the hop the feedback repeats (its nominal touchdown state, its planned
    landing), one hop of our simulation with the feedback; NaN where that hop fails."""
    from slipgait.errors import SimulationFailure
    from slipgait.simulation.hop import TouchdownState, simulate_hops_until_failure

    try:
        problem = replace(
            gait.problem,
            touchdown=TouchdownState.from_vector(feedback.nominal),
            flight_time=None,
        )
        hops, _ = simulate_hops_until_failure(problem, 1, feedback=feedback)
    except (SimulationFailure, ConfigError):
        return float("nan")
    if not hops:
        return float("nan")
    h = hops[0]
    return float((h.next_touchdown["foot_position"][0] - h.stance.foot_x) / h.cycle_time)


def _gait_at(config: Config, speed: float | None, gait_path: str | None):
    """The periodic gait of the run: from a file, at a speed (the library), or the default."""
    if gait_path is not None:
        from slipgait.jobs.hop import given_gait

        return given_gait(load_gait_problem(gait_path, config.problem))
    if speed is not None:
        from slipgait.analysis.library import find_gait

        return find_gait(base=config.problem, request=replace(config.request, speed=speed))
    from slipgait.analysis.periodic import find_periodic_gait

    gopt = config.gait
    return find_periodic_gait(config.problem, free=gopt.free, tol=gopt.tolerance)


def _speed_of(gait) -> float:
    m = getattr(gait, "metrics", None)
    if m and "speed" in m:
        return float(m["speed"])
    from slipgait.analysis.gaits import gait_metrics_of

    return float(gait_metrics_of(gait.problem)["speed"])


def _straight_landing(config: Config, gains, stabilizer: bool):
    """The controller's gains, the loop designer ``(gait, control, previous) -> (loop,
    feedback)`` (None without the stabilizer; the signature of
    :func:`slipgait.jobs.hop.feedback_for`, so that :func:`slipgait.jobs.hop.scheduled_feedback`
    schedules it) and its description, of ``straight_landing`` (:func:`run_closed_loop_job`)."""
    from slipgait.control.hopper import HopperGains

    gains = HopperGains() if gains is None else gains
    default = HopperGains()
    over = {
        k: v for k, v in STRAIGHT_LANDING_GAINS.items() if getattr(gains, k) == getattr(default, k)
    }
    clearance = gains.landing_clearance or STRAIGHT_LANDING_CLEARANCE
    gains = replace(gains, impact_model="leg", landing_clearance=clearance, **over)
    if not stabilizer:
        return gains, None, "off (--no-stabilizer)"
    from slipgait.analysis.stabilize import leg_impact_feedback

    def loop_design(gait, control, previous=None):
        # a schedule's grid gaits: solved from the previous grid loop (one branch of fixed
        # points; leg_impact_feedback's seed)
        control = replace(control, landing_speed=STRAIGHT_LANDING_SPEED)
        return leg_impact_feedback(
            gait, control, clearance, seed=previous, preload_guess=STRAIGHT_LANDING_PRELOAD_GUESS
        )

    source = (
        f"slipgait.analysis.stabilize.leg_impact_feedback ({config.control.method}, "
        f"straight-down landing at {STRAIGHT_LANDING_SPEED:g} m/s from {clearance * 1e3:g} mm)"
    )
    return gains, loop_design, source


# ============================================================================ closed loop
def run_closed_loop_job(
    config: Config,
    out_dir: Path,
    hops: int | None = None,
    settings=None,
    gains=None,
    speed: float | None = None,
    schedule: Sequence[tuple[float, int]] | None = None,
    gait_path: str | None = None,
    stabilizer: bool = True,
    feedback_design: Callable | None = None,
    figures: bool = True,
    animation: bool = True,
    progress: Callable[[int, int], None] | None = None,
    command: str = "validate",
    straight_landing: bool | None = None,
    ramp_rate: float | None = None,
) -> dict:
    """Run the closed-loop controller in MuJoCo and write ``out_dir`` (module docstring).

    ``hops`` (default 10) or ``schedule`` ([(speed, hops), ...]) say how long; ``speed`` or
    ``gait_path`` choose the gait (default: the periodic gait nearest the configured touchdown
    state).  ``feedback_design(gait) -> HopFeedback`` replaces the stabilization module's
    ``design_feedback`` (with the planned landing).  ``straight_landing`` (default: True unless
    ``feedback_design`` is given; False: the planned landing at ``[control]``'s speed, the loop
    of ``slipgait hop --stabilize``): the loop whose foot lands straight down after
    a straight approach (:func:`slipgait.analysis.stabilize.leg_impact_feedback` at
    :data:`STRAIGHT_LANDING_SPEED` from ``gains.landing_clearance`` or
    :data:`STRAIGHT_LANDING_CLEARANCE`; the controller with ``impact_model="leg"`` and
    :data:`STRAIGHT_LANDING_GAINS` where ``gains`` leaves them at their defaults; with a
    ``schedule`` that loop gain-scheduled over the library's gaits).  ``ramp_rate``: the
    schedule's ramp between speeds, m/s per hop (default ``slipgait hop``'s,
    :data:`slipgait.jobs.hop.RAMP_RATE`).  Returns the summary (validation.json).
    """
    from slipgait.validation.closed_loop import (
        HOP_COLUMNS,
        ClosedLoopSettings,
        closed_loop_summary,
        landing_planner,
        run_closed_loop,
    )

    t_start = time.perf_counter()
    claim_output_directory(out_dir)
    if schedule is not None and (speed is not None or gait_path is not None or hops is not None):
        raise ConfigError(
            "--speed-schedule", "sets the gaits and the hops: drop --speed/--gait/--hops"
        )
    if speed is not None and gait_path is not None:
        raise ConfigError("--speed", "solves for a gait: drop --gait")
    settings = ClosedLoopSettings() if settings is None else settings
    if schedule is None and hops is not None and hops < 1:
        raise ConfigError("--hops", f"must be at least 1, got {hops}")
    total = sum(n for _, n in schedule) if schedule is not None else (10 if hops is None else hops)
    check_mujoco_work(config, total, settings.timestep)  # before any gait is solved
    loop_speed = loop_design = None
    if straight_landing is None:
        straight_landing = feedback_design is None
    if straight_landing:
        if feedback_design is not None:
            raise ConfigError("feedback_design", "the straight landing designs its own loop")
        gains, loop_design, source = _straight_landing(config, gains, stabilizer)
        design = None
        if loop_design is not None:
            from slipgait.analysis.stabilize import loop_hop_speed

            loops: dict = {}

            def design(gait):
                loops[id(gait)] = loop, fb = loop_design(gait, config.control)
                return fb

            def loop_speed(gait):
                return loop_hop_speed(loops[id(gait)][0])
    else:
        design, source = _design(stabilizer, feedback_design, config)
    t_gait0 = time.perf_counter()
    if schedule is not None:
        count: list = []
        from slipgait.jobs.hop import RAMP_RATE, check_ramp_rate

        rate = check_ramp_rate(RAMP_RATE if ramp_rate is None else ramp_rate)
        sched, speeds = _scheduled(config, schedule, design, count, rate, loop_design)
        hops = count[0]
        records = [
            {
                "schedule": [list(item) for item in schedule],
                "ramp_m_s_per_hop": rate,
                "hop_speeds_m_s": speeds.tolist(),
            }
        ]
    else:
        hops = 10 if hops is None else hops
        if hops < 1:
            raise ConfigError("--hops", f"must be at least 1, got {hops}")
        gait = _gait_at(config, speed, gait_path)
        fb = design(gait) if design is not None else None
        gspeed = _speed_of(gait)
        records = [_gait_record(gait, fb, gspeed, hops, 0)]
        if fb is not None:  # the loop the feedback repeats need not be the gait itself
            gspeed = _loop_speed(gait, fb) if loop_speed is None else loop_speed(gait)
            records[0]["loop_speed_m_s"] = gspeed
        nominal = _nominal(gait, fb, gspeed)

        def sched(k, g=nominal):
            return g

    t_gait = time.perf_counter() - t_gait0
    chain = config.problem.chain
    keep = lambda tmp: keep_finished_hops(tmp, config)  # noqa: E731 - an interrupt's hops
    with atomic_directory(out_dir, {"command": command}, on_interrupt=keep) as tmp:
        with hop_stream(tmp / "hops.csv", HOP_COLUMNS) as on_hop:
            run = run_closed_loop(
                chain, sched, hops, settings, gains, on_hop=on_hop, progress=progress,
                landing=landing_planner(config.problem, settle=settings.settle_landing),
            )  # fmt: skip
        summary = closed_loop_summary(run, records, source, hops)
        summary["gait_solve_and_design_wall_time_s"] = t_gait
        summary["landing"] = "straight" if straight_landing else "planned"
        summary["gait_source"] = (
            {"file": gait_path}
            if gait_path
            else {"schedule": [list(item) for item in schedule]}
            if schedule is not None
            else {"speed_m_s": speed}
            if speed is not None
            else {"solved": "default"}
        )
        write_closed_loop_outputs(
            tmp, summary, run, chain, figures=figures, animation=animation, t_start=t_start
        )
    return summary
