"""``slipgait validate --engine mujoco``: our gaits in MuJoCo, run by the controller itself
(closed loop, the default) or replayed as a torque tape (feed-forward)."""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

from slipgait.cli.common import RAMP_RATE_DEFAULT, add_config_options, check_count, check_seed
from slipgait.errors import ConfigError
from slipgait.io.config import load_config

_FEED_FORWARD_ONLY = ("kp", "kd", "resync")
_CLOSED_LOOP_ONLY = (
    "speed",
    "speed_schedule",
    "torque_limit",
    "sensor_noise",
    "control_rate",
    "delay",
    "sync_gains",
    "flight_gains",
    "momentum_gain",
    "foot_motion",
    "landing_clearance",
    "straight_landing",
    "landing",
    "settle_landing",
    "step_height",
    "tile_length",
)


def register(sub) -> None:
    p = sub.add_parser(
        "validate",
        help="run the gait in an independent physics engine (MuJoCo): the controller on "
        "MuJoCo's state, or our torques replayed",
        description="Run our gait in MuJoCo and write validation.json, hops.csv and figures "
        "into DIR.  --controller closed-loop (default): the paper's controller (the SLIP "
        "synchronization in stance, the flight plan in flight) with the hop-to-hop feedback "
        "reads MuJoCo's state and MuJoCo's foot contact only, step by step, on MuJoCo's default "
        "soft contact; it reports hops completed, CoM against the controller's SLIP, ground "
        "force against the SLIP spring force, touchdown timing, foot slip, peak torques and "
        "the real-time factor.  --controller feed-forward: the torque tape of our own "
        "simulation replayed with a joint PD (the pinned stance and the hops on a stiff "
        "contact).  The numbers are reported whatever they are (exit status 0).",
    )
    p.add_argument("--engine", choices=("mujoco",), required=True, help="the engine: mujoco")
    p.add_argument(
        "--controller",
        choices=("closed-loop", "feed-forward"),
        default="closed-loop",
        help="closed-loop (the controller on MuJoCo's state, default) or feed-forward (our "
        "torques replayed)",
    )
    add_config_options(p)
    p.add_argument(
        "--gait",
        metavar="FILE",
        help="gait.json written by `slipgait hop` (touchdown state, flight time): skip the solve",
    )
    p.add_argument(
        "--speed", type=float, metavar="V", help="m/s: the library gait at this forward speed"
    )
    p.add_argument(
        "--speed-schedule",
        metavar="V:N,...",
        help='speeds and hops, e.g. "0.2:20,1.0:40,0.2:20": library gaits in turn, ramped at '
        "--ramp-rate between speeds and gain-scheduled, as slipgait hop --speed-schedule",
    )
    p.add_argument(
        "--ramp-rate",
        type=float,
        metavar="R",
        help="m/s per hop: how fast --speed-schedule ramps between its speeds (default "
        f"{RAMP_RATE_DEFAULT}, slipgait hop's; MuJoCo's default contact needs 0.015 or less)",
    )
    p.add_argument("--hops", type=int, metavar="N", help="hops to run (default 10)")
    p.add_argument(
        "--out",
        metavar="DIR",
        default="results/validation",
        help="output directory (default: results/validation)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--no-animation", action="store_true", help="skip the animation")
    p.add_argument(
        "--timestep",
        type=float,
        metavar="S",
        help="MuJoCo's RK4 step, s (closed loop: default 5e-4, at most 1e-3; feed-forward: "
        "default 5e-5, at most 1e-4)",
    )
    p.add_argument(
        "--contact",
        choices=("default", "firm", "stiff"),
        help="MuJoCo's default soft contact (solref 0.02 s; the closed loop's default), a firm "
        "one (solref 1e-3 s, MuJoCo's default solimp) or the stiff one (solref 1e-4 s, solimp "
        "0.9999; the feed-forward replay's default, needs --timestep 5e-5 or finer)",
    )
    p.add_argument("--friction", type=float, metavar="MU", help="ground friction (default 1)")
    p.add_argument(
        "--torque-limit", type=float, metavar="TAU", help="N m, clip each joint torque to +-TAU"
    )
    p.add_argument(
        "--sensor-noise",
        metavar="ANGLE,RATE",
        help="standard deviations of the noise on the measured angles (rad) and rates (rad/s)",
    )
    p.add_argument(
        "--control-rate",
        type=float,
        metavar="HZ",
        help="control rate with a zero-order hold (default: every MuJoCo step); must divide "
        "MuJoCo's rate, e.g. 1000",
    )
    p.add_argument(
        "--delay", type=int, metavar="STEPS", help="MuJoCo steps between a reading and its torque"
    )
    p.add_argument(
        "--terrain",
        choices=("flat", "steps"),
        default="flat",
        help="flat ground, or tiles of random height (--step-height, --tile-length)",
    )
    p.add_argument(
        "--step-height",
        type=float,
        metavar="M",
        help="terrain steps: neighbouring tiles differ by at most M (default 0.005 m)",
    )
    p.add_argument(
        "--tile-length", type=float, metavar="M", help="terrain steps: tile length (default 0.05 m)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the terrain and the sensor noise")
    p.add_argument(
        "--no-stabilizer",
        action="store_true",
        help="run without the hop-to-hop feedback (the flight aims at the gait's touchdown "
        "state every hop)",
    )
    p.add_argument(
        "--sync-gains",
        metavar="KP,KD",
        help="closed loop: gains of the stance synchronization, 1/s^2 and 1/s (default "
        "2500,100; the paper's: 8,6)",
    )
    p.add_argument(
        "--flight-gains",
        metavar="KP,KD",
        help="closed loop: PD on the flight plan's joints, 1/s^2 and 1/s (default 10000,200)",
    )
    p.add_argument(
        "--momentum-gain",
        type=float,
        metavar="K",
        help="closed loop: the stance regulates the centroidal angular momentum to its "
        "touchdown value at this rate, 1/s (default 0: off, the paper's stance)",
    )
    p.add_argument(
        "--foot-motion",
        choices=("pinned", "frame"),
        help="closed loop: the stance's foot: pinned (the paper's, default) or frame (the "
        "foot's measured acceleration in the linearization and the SLIP)",
    )
    p.add_argument(
        "--landing-clearance",
        type=float,
        metavar="M",
        help="closed loop, with the stabilizer: the planned landing ends this high above the "
        "ground (m) and the foot then approaches it in a straight line at the planned landing "
        "velocity until the contact is sensed (default 0: off, the plan's end is the touchdown)",
    )
    p.add_argument(
        "--landing",
        choices=("straight", "planned"),
        help="closed loop: the hop-to-hop loop.  straight (default): the foot lands straight "
        "down (no horizontal velocity: no slip on a soft contact) at 0.07 m/s after a straight "
        "approach from 0.2 mm (--landing-clearance), the touchdown's impulse across the leg "
        "taken back by the stance's angular momentum regulation (--momentum-gain, default then "
        "1000); planned: the loop of slipgait hop --stabilize (the planned landing at "
        "[control] landing_speed, the paper's stance)",
    )
    p.add_argument(
        "--straight-landing",
        action="store_true",
        default=None,
        help="closed loop: the same as --landing straight (the default)",
    )
    p.add_argument(
        "--settle-landing",
        action="store_true",
        default=None,
        help="closed loop: the planned landing also brings the foot's acceleration to zero at "
        "the plan's end (quintic profiles: the gaits at a requested speed)",
    )
    p.add_argument("--kp", type=float, help="feed-forward: joint PD stiffness, N m/rad (10)")
    p.add_argument("--kd", type=float, help="feed-forward: joint PD damping, N m s/rad (0.2)")
    p.add_argument(
        "--resync",
        choices=("none", "touchdown", "replan"),
        help="feed-forward: reference clock: none (MuJoCo's clock, default), touchdown (restart "
        "at each MuJoCo touchdown), replan (re-run our method from each MuJoCo touchdown)",
    )
    p.set_defaults(func=run)


def _pair(text: str, field: str) -> tuple[float, float]:
    parts = str(text).split(",")
    try:
        a, b = (float(v) for v in parts)
    except ValueError:
        raise ConfigError(field, f"expected two numbers A,B, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b) and a >= 0 and b >= 0):
        raise ConfigError(field, f"expected two finite numbers >= 0, got {text!r}")
    return a, b


def _with_friction(contact, friction: float):
    """The contact with ``--friction`` (its error names the option, not contact.friction)."""
    try:
        return replace(contact, friction=friction)
    except ConfigError as exc:
        raise ConfigError("--friction", exc.reason) from None


def _given(args, names) -> list[str]:
    return [n for n in names if getattr(args, n) is not None]


def _feed_forward_settings(args):
    from slipgait.validation.mjcf import CONTACT_PRESETS
    from slipgait.validation.mujoco_replay import DEFAULT_CONTACT, ReplaySettings

    over = {}
    for key in ("timestep", "kp", "kd", "resync"):
        if getattr(args, key) is not None:
            over[key] = getattr(args, key)
    contact = DEFAULT_CONTACT if args.contact in (None, "stiff") else CONTACT_PRESETS[args.contact]
    if args.friction is not None:
        contact = _with_friction(contact, args.friction)
    over["contact"] = contact
    try:
        return ReplaySettings(**over)
    except ConfigError as exc:  # a value from the command line: name its option
        key = exc.field.removeprefix("mujoco.")
        if key in over and key != "contact":
            raise ConfigError(f"--{key}", exc.reason) from None
        raise


def closed_loop_settings(args):
    """ClosedLoopSettings and HopperGains from the command line."""
    from slipgait.control.hopper import HopperGains
    from slipgait.control.sync import SyncGains
    from slipgait.validation.closed_loop import ClosedLoopSettings
    from slipgait.validation.mjcf import CONTACT_PRESETS, Terrain

    name = args.contact or "default"
    contact = CONTACT_PRESETS[name]
    if args.friction is not None:
        contact = _with_friction(contact, args.friction)
    over = {"contact": contact, "contact_name": name, "seed": args.seed}
    if args.timestep is not None:
        over["timestep"] = args.timestep
    for key in ("torque_limit", "control_rate"):
        if getattr(args, key) is not None:
            over[key] = getattr(args, key)
    if args.delay is not None:
        over["delay_steps"] = args.delay
    if args.settle_landing:
        over["settle_landing"] = True
    if args.sensor_noise is not None:
        over["noise_theta"], over["noise_dtheta"] = _pair(args.sensor_noise, "--sensor-noise")
    if args.terrain == "steps":
        over["terrain"] = Terrain(
            step_height=0.005 if args.step_height is None else args.step_height,
            tile_length=0.05 if args.tile_length is None else args.tile_length,
            seed=args.seed,
        )
    elif args.step_height is not None or args.tile_length is not None:
        raise ConfigError("--step-height", "only with --terrain steps")
    gains = HopperGains()
    if args.sync_gains is not None:
        kp, kd = _pair(args.sync_gains, "--sync-gains")
        gains = replace(gains, stance=SyncGains(kp=kp, kd=kd))
    if args.flight_gains is not None:
        kp, kd = _pair(args.flight_gains, "--flight-gains")
        gains = replace(gains, flight_kp=kp, flight_kd=kd)
    if args.momentum_gain is not None:
        k = args.momentum_gain
        if not (math.isfinite(k) and k >= 0):
            raise ConfigError("--momentum-gain", f"expected a finite rate >= 0 1/s, got {k!r}")
        gains = replace(gains, momentum_gain=k)
    if args.foot_motion is not None:
        gains = replace(gains, foot_motion=args.foot_motion)
    if args.landing_clearance is not None:
        c = args.landing_clearance
        if not (math.isfinite(c) and 0 <= c <= 0.01):
            raise ConfigError("--landing-clearance", f"expected a height in [0, 0.01] m, got {c!r}")
        gains = replace(gains, landing_clearance=c)
    settings = ClosedLoopSettings(**over)
    return settings, gains


def _progress_bar(total_hint: int | None):
    """A rich progress bar on stderr: (context, tick(done, total))."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    bar = Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=False,
    )
    task = bar.add_task("MuJoCo closed loop, hops", total=total_hint)

    def tick(done: int, total: int) -> None:
        bar.update(task, completed=done, total=total)

    return bar, tick


def run(args: argparse.Namespace) -> int:
    from slipgait.validation.mujoco_replay import load_mujoco

    load_mujoco()  # a missing engine is bad input (exit 2), before any work
    check_count(args.hops, "--hops", 1, 1000)
    check_seed(args.seed)  # of the terrain and the sensor noise, drawn after the gait solve
    if args.speed is not None and not (math.isfinite(args.speed) and abs(args.speed) <= 10.0):
        raise ConfigError("--speed", f"must lie within [-10, 10] m/s, got {args.speed}")
    if args.controller == "feed-forward":
        bad = _given(args, _CLOSED_LOOP_ONLY)
        if args.no_stabilizer or args.terrain != "flat":
            bad.append("no_stabilizer" if args.no_stabilizer else "terrain")
        if bad:
            raise ConfigError("--" + bad[0].replace("_", "-"), "only with --controller closed-loop")
        return _run_feed_forward(args)
    bad = _given(args, _FEED_FORWARD_ONLY)
    if bad:
        raise ConfigError("--" + bad[0], "only with --controller feed-forward")
    return _run_closed_loop(args)


def _run_feed_forward(args) -> int:
    from slipgait.jobs.validate import run_validate_job

    config = load_config(args.config, args.set)
    settings = _feed_forward_settings(args)
    hops = 10 if args.hops is None else args.hops
    summary = run_validate_job(
        config,
        Path(args.out),
        hops=hops,
        settings=settings,
        gait_path=args.gait,
        figures=not args.no_figures,
        progress=lambda line: print(f"slipgait validate: {line}...", file=sys.stderr, flush=True),
    )
    s = summary
    fail = s["failure"]
    drift = s["touchdown_drift_per_hop"]
    print(
        f"MuJoCo (a): stance CoM deviation from the SLIP {s['stance_com_max_deviation_m']:.2e} m "
        f"(joint angles {s['stance_joint_angle_max_deviation_rad']:.2e} rad) over "
        f"{s['stance_replays']} stances"
    )
    print(
        f"MuJoCo (b): {s['hops_completed']} of {hops} hops"
        + ("" if fail is None else f", then {fail['kind']}: {fail['message']}")
        + (f"; touchdown drift {drift[0]:.2e} -> {drift[-1]:.2e}" if drift else "")
        + f"; contact force RMS error {s['contact_force_rms_error_N']:.3g} N; wrote {args.out}"
    )
    return 0


def _landing(args) -> str:
    """The closed loop's landing: --landing, or --straight-landing, default straight."""
    if args.straight_landing and args.landing == "planned":
        raise ConfigError("--straight-landing", "is --landing straight: drop one")
    return args.landing or "straight"


def _run_closed_loop(args) -> int:
    from slipgait.jobs.validate import parse_speed_schedule, run_closed_loop_job

    schedule = None if args.speed_schedule is None else parse_speed_schedule(args.speed_schedule)
    if schedule is not None and _given(args, ("speed", "gait", "hops")):
        raise ConfigError(
            "--speed-schedule", "sets the gaits and the hops: drop --speed/--gait/--hops"
        )
    if args.speed is not None and args.gait is not None:
        raise ConfigError("--speed", "solves for a gait: drop --gait")
    if args.ramp_rate is not None and schedule is None:
        raise ConfigError("--ramp-rate", "ramps a --speed-schedule: give one or drop it")
    _landing(args)
    settings, gains = closed_loop_settings(args)
    config = load_config(args.config, args.set)
    # the input files and the output path before the progress bar: a bad one is one line
    from slipgait.io.output import claim_output_directory
    from slipgait.io.results import load_gait_problem

    claim_output_directory(args.out)
    if args.gait is not None:  # every field, the flight profile's too, as the job reads it
        load_gait_problem(args.gait, config.problem)
    total = sum(k for _, k in schedule) if schedule else (args.hops or 10)
    from slipgait.jobs.validate import check_mujoco_work

    check_mujoco_work(config, total, settings.timestep)  # before the progress bar
    bar, tick = _progress_bar(total)
    with bar:
        summary = run_closed_loop_job(
            config,
            Path(args.out),
            hops=args.hops,
            settings=settings,
            gains=gains,
            speed=args.speed,
            schedule=schedule,
            gait_path=args.gait,
            stabilizer=not args.no_stabilizer,
            figures=not args.no_figures,
            animation=not args.no_animation,
            progress=tick,
            straight_landing=_landing(args) == "straight",
            **({} if args.ramp_rate is None else {"ramp_rate": args.ramp_rate}),
        )
    s = summary
    fail = s["failure"]

    def mm(v):
        return "n/a" if v is None else f"{v * 1e3:.3g} mm"

    rel = s["ground_force_vs_slip_rms_relative"]
    print(
        f"MuJoCo closed loop ({s['settings']['contact']['preset']} contact, "
        f"{s['control_rate_hz']:.4g} Hz, {s['landing']} landing, stabilizer {s['stabilizer']}): "
        f"{s['hops_completed']} of {s['hops_requested']} hops"
        + ("" if fail is None else f", then {fail['kind']} in hop {fail['hop']}: {fail['message']}")
    )
    print(
        f"stance CoM vs SLIP RMS {mm(s['stance_com_vs_slip_rms_m'])} (max "
        f"{mm(s['stance_com_vs_slip_max_m'])}); ground force vs SLIP RMS "
        + (
            "n/a"
            if rel is None
            else f"{100 * rel:.3g} % of the {s['slip_force_peak_N']:.3g} N peak"
        )
        + f"; foot slip per stance up to {mm(s['foot_slip_per_stance_m']['max'])}; real-time "
        f"factor {s['real_time_factor']:.3g}; wrote {args.out}"
    )
    return 0
