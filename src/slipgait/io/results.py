"""Writing results directories: the one place each kind of output is laid out and written.

A directory is built in a temporary folder and moved into place when complete
(:func:`slipgait.io.output.atomic_directory`: only a directory slipgait wrote is ever
replaced).  ``slipgait hop`` writes::

    trajectory.csv   one row per sample (output.sample_rate_hz) plus every event instant
    summary.json     numbers of the run (analysis.summary), wall times
    gait.json        the periodic gait: touchdown state, flight time, flight cubics, residual,
                     Floquet multipliers, solver statistics (when the gait was solved)
    perturbation.csv deviation of each touchdown state from the gait (with --perturb)
    report.md        the run beside the paper's reported numbers
    report.html      the same, with interactive figures and an animation (slipgait.viz.html)
    config.toml      the configuration of the run as it stands: the solved gait's touchdown
                     state and flight profile (``--config DIR/config.toml --no-solve``
                     reproduces the run)
    config_input.toml  the configuration as given (when a gait was solved from it)
    figures/         fig04..fig12 PNGs, fig06 snapshots, hop.gif, stability_perturbation.png

``slipgait validate`` (closed loop) writes::

    validation.json  the run's numbers (slipgait.validation.closed_loop.closed_loop_summary)
    hops.csv         one row per completed hop, streamed as the run goes (HOP_COLUMNS)
    model.xml        the MJCF model that ran (contact, terrain)
    figures/         mujoco_closed_loop_*.png overlays, mujoco_run.gif (the run's first seconds)
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import time
from collections.abc import Iterator, Sequence
from dataclasses import replace
from pathlib import Path

from slipgait.analysis.report import hop_report
from slipgait.control.flight import FlightProfile
from slipgait.errors import ConfigError
from slipgait.hybrid.problem import HopProblem, TouchdownState
from slipgait.io.config import Config, config_to_toml
from slipgait.io.output import atomic_directory, write_csv, write_json

__all__ = [
    "hop_directory",
    "write_hop_directory",
    "write_hop_files",
    "write_validation_directory",
    "hop_stream",
    "keep_finished_hops",
    "write_closed_loop_outputs",
    "load_gait",
    "load_gait_problem",
]


def hop_directory(out_dir: Path, config: Config | None = None):
    """The atomic ``slipgait hop`` directory (a context yielding its temporary folder); an
    interrupted run keeps its finished hops and ``config`` (:func:`keep_finished_hops`)."""
    return atomic_directory(
        out_dir, {"command": "hop"}, on_interrupt=lambda tmp: keep_finished_hops(tmp, config)
    )


def keep_finished_hops(tmp: Path, config: Config | None = None, table: str = "hops.csv"):
    """On an interrupt (SIGINT, SIGTERM) of a run that streams ``table`` into the temporary
    folder ``tmp``: cut a half-written last line, mark ``summary.json`` ``interrupted`` (the
    one written already, or a new one with the count of hops), write ``config.toml`` (the
    run's ``config``, so that ``slipgait report`` reads the folder); returns ``hops 0..K``
    when at least one hop had finished (atomic_directory then keeps the folder), else None.
    Called with SIGINT and SIGTERM blocked (slipgait.io.output.atomic_directory)."""
    path = tmp / table
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None
    text = text[: text.rfind("\n") + 1]
    lines = text.splitlines()
    done = len(lines) - 1
    if done < 1:
        return None
    path.write_text(text, encoding="utf-8")
    if config is not None and not (tmp / "config.toml").exists():
        (tmp / "config.toml").write_text(config_to_toml(config), encoding="utf-8")
    summary_path = tmp / "summary.json"
    summary: dict = {}
    with contextlib.suppress(OSError, ValueError):
        loaded = json.loads(summary_path.read_text(encoding="utf-8"))
        if isinstance(loaded, dict):
            summary = loaded
    summary.update(
        interrupted=True,
        hops_completed=done,
        interrupted_note=f"SIGINT or SIGTERM after {done} hops: {table} holds hops 0..{done - 1}"
        " (figures, trajectory and report of a complete run are not written)",
    )
    write_json(summary_path, summary)
    return f"hops 0..{done - 1}"


def write_hop_directory(out_dir: Path, *args, **kw) -> None:
    """Write the ``slipgait hop`` directory (module docstring) atomically
    (:func:`write_hop_files` into :func:`hop_directory`)."""
    with hop_directory(out_dir) as tmp:
        write_hop_files(tmp, Path(out_dir).name, *args, **kw)


def write_hop_files(
    tmp: Path,
    name: str,
    config: Config,
    traj: dict,
    summary: dict,
    gait_record: dict | None = None,
    perturbation: dict | None = None,
    figures: bool = True,
    t_start: float | None = None,
    solved: Config | None = None,
) -> None:
    """Write the files of a ``slipgait hop`` directory into its temporary folder ``tmp``
    (``name``: the final directory's name, for the report); with ``t_start``
    (``time.perf_counter()`` at the start of the job) the summary gets the total wall time,
    figures included.  A streamed ``hops.csv`` already in ``tmp`` stays."""
    write_csv(tmp / "trajectory.csv", traj)
    (tmp / "config.toml").write_text(config_to_toml(solved or config), encoding="utf-8")
    if solved is not None:
        (tmp / "config_input.toml").write_text(config_to_toml(config), encoding="utf-8")
    (tmp / "report.md").write_text(
        hop_report(summary, config.problem.chain, gait_record), encoding="utf-8"
    )
    if gait_record is not None:
        write_json(tmp / "gait.json", gait_record)
    if perturbation is not None:
        write_csv(tmp / "perturbation.csv", perturbation)
    if figures and (config.output.figures or config.output.animation):
        fig_dir = tmp / "figures"
        fig_dir.mkdir()
        chain = config.problem.chain
        if config.output.figures:
            from slipgait.viz.figures import write_hop_figures

            write_hop_figures(traj, chain, fig_dir)
            if perturbation is not None:
                from slipgait.viz.stability import write_perturbation_figure

                write_perturbation_figure(perturbation, fig_dir / "stability_perturbation.png")
        if config.output.animation:
            from slipgait.viz.animation import write_hop_gif

            write_hop_gif(traj, chain, fig_dir / "hop.gif", fps=config.output.animation_fps)
    if t_start is not None:
        summary["total_wall_time_s"] = time.perf_counter() - t_start
    write_json(tmp / "summary.json", summary)
    from slipgait.viz.html import write_report_html

    # reads the files written above; the page names the final directory, not tmp
    write_report_html(tmp, chain=config.problem.chain, name=name)


def write_validation_directory(out_dir: Path, summary: dict, result, figures: bool = True) -> None:
    """Write ``slipgait validate``'s directory: validation.json and the overlay figures."""
    with atomic_directory(out_dir, {"command": "validate"}) as tmp:
        write_json(tmp / "validation.json", summary)
        if figures:
            from slipgait.viz.validation import write_validation_figures

            write_validation_figures(result, tmp / "figures")


@contextlib.contextmanager
def hop_stream(path: Path, columns: Sequence[str]) -> Iterator:
    """A CSV table written row by row: yields ``write(row: dict)``, which appends the row
    (15 significant digits, NaN empty), flushes and syncs it, so that the hops finished so far
    are on disk whatever ends the run."""
    from slipgait.io.tables import format_cell

    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(columns)
        fh.flush()

        def write(row: dict) -> None:
            writer.writerow([format_cell(row[c]) for c in columns])
            fh.flush()
            os.fsync(fh.fileno())

        yield write


def write_closed_loop_outputs(
    tmp: Path,
    summary: dict,
    run,
    chain,
    figures: bool = True,
    animation: bool = True,
    t_start: float | None = None,
) -> None:
    """Write the closed-loop validation's files into ``tmp`` (the atomic directory being built,
    where ``hops.csv`` has been streamed): ``model.xml``, the figures, the animation (MuJoCo's
    offscreen renderer where it works, else a stick figure from MuJoCo's state) and, last,
    ``validation.json``."""
    (tmp / "model.xml").write_text(run.xml, encoding="utf-8")
    if figures or animation:
        fig_dir = tmp / "figures"
        fig_dir.mkdir(exist_ok=True)
        if figures:
            from slipgait.viz.validation import write_closed_loop_figures

            summary["figures"] = [p.name for p in write_closed_loop_figures(run, chain, fig_dir)]
        if animation and len(run.frames["t"]):
            from slipgait.validation.closed_loop import render_frames
            from slipgait.viz.validation import write_run_animation

            images = render_frames(run.xml, run.frames["qpos"], run.frames["mocap"])
            write_run_animation(run.frames, images, fig_dir / "mujoco_run.gif", run.settings)
            summary["animation"] = {
                "file": "figures/mujoco_run.gif",
                "drawn_by": "mujoco.Renderer (offscreen)"
                if images is not None
                else "stick figure from MuJoCo's state (no OpenGL context for mujoco.Renderer)",
                "seconds": float(run.frames["t"][-1]),
            }
    if t_start is not None:
        summary["total_wall_time_s"] = time.perf_counter() - t_start
    write_json(tmp / "validation.json", summary)


def _what(value) -> str:
    """``int 3``, ``str 'a'``, ``list of 2``: what a gait.json field holds, for its error
    (no Python internals, and no megabyte of text)."""
    if isinstance(value, (list, dict)):
        kind = "list" if isinstance(value, list) else "object"
        return f"{'an' if kind == 'object' else 'a'} {kind} of {len(value)}"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"{str(value).lower()}"
    if isinstance(value, int) and abs(value) > 2**53:
        return "an integer too large for a float"
    shown = repr(value[:40]) if isinstance(value, str) else repr(value)
    return f"{type(value).__name__} {shown}"


def _finite_number(value) -> float | None:
    """``value`` as a finite float, or None (a bool, a string, an integer of 400 digits,
    NaN: none is a number of a gait)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        v = float(value)
    except OverflowError:
        return None
    return v if math.isfinite(v) else None


def _numbers(value, n: int, where: str, path: str) -> tuple[float, ...]:
    """A gait.json list of ``n`` finite numbers; ConfigError ``--gait`` naming the file, the
    field and what it holds otherwise."""
    if not isinstance(value, list) or len(value) != n:
        raise ConfigError(
            "--gait", f"{path}: {where}: expected a list of {n} numbers, got {_what(value)}"
        )
    out = []
    for i, v in enumerate(value):
        x = _finite_number(v)
        if x is None:
            raise ConfigError(
                "--gait", f"{path}: {where}[{i}]: expected a finite number, got {_what(v)}"
            )
        out.append(x)
    return tuple(out)


def _vector(data: dict, key: str, n: int, path: str) -> tuple[float, ...]:
    return _numbers(data.get(key), n, f"touchdown_state.{key}", path)


MAX_GAIT_BYTES = 1 << 20
"""A gait.json larger than 1 MiB is refused (it is a few kB), as a configuration is."""


def _read_gait_json(path) -> object:
    from slipgait.io.config import read_input_text

    if not os.path.lexists(path):
        raise ConfigError("--gait", f"no such file: {path}")
    text = read_input_text(path, "--gait", MAX_GAIT_BYTES)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError("--gait", f"cannot read {path}: {exc}") from None
    except RecursionError:
        raise ConfigError("--gait", f"{path} nests objects or arrays too deeply") from None
    except ValueError:  # int('9' * 5000): Python's limit on an integer's digits
        raise ConfigError("--gait", f"{path}: a number of more than 4300 digits") from None


def load_gait_problem(path: str | Path, base: HopProblem) -> HopProblem:
    """``base`` at the gait of a gait.json (touchdown state, flight time, flight profile)."""
    td, tf = load_gait(path, base.chain.n)
    data = _read_gait_json(path)
    prof = data.get("flight_profile")
    problem = base
    if prof is not None:
        if not isinstance(prof, dict):
            raise ConfigError(
                "--gait", f"{path}: flight_profile: expected an object, got {_what(prof)}"
            )
        kind = prof.get("kind")
        if not isinstance(kind, str):
            raise ConfigError(
                "--gait", f"{path}: flight_profile.kind: expected a name, got {_what(kind)}"
            )
        early, late = (
            _numbers(prof.get(k), 2, f"flight_profile.{k}", str(path))
            for k in ("early_offset_rad", "late_offset_rad")
        )
        try:
            profile = FlightProfile(kind, early, late)
        except ConfigError as exc:
            field = exc.field.rsplit(".", 1)[-1]  # the option's name -> gait.json's key
            field = {"profile": "kind"}.get(field, f"{field}_rad")
            raise ConfigError("--gait", f"{path}: flight_profile.{field}: {exc.reason}") from None
        problem = replace(problem, profile=profile)
    if tf is None:
        raise ConfigError("--gait", f"{path}: flight_time_s: missing")
    return replace(problem, touchdown=td, target=None, flight_time=tf)


def load_gait(path: str | Path, n: int = 3) -> tuple[TouchdownState, float | None]:
    """Read a ``gait.json`` of ``slipgait hop``: (touchdown state, flight time in s or None).

    Raises ConfigError naming the file and the field for a missing or malformed file.
    """
    path = Path(path)
    data = _read_gait_json(path)
    if not isinstance(data, dict):
        raise ConfigError("--gait", f"{path}: expected a JSON object, got {_what(data)}")
    if not isinstance(data.get("touchdown_state"), dict):
        got = "missing" if "touchdown_state" not in data else _what(data["touchdown_state"])
        raise ConfigError("--gait", f"{path}: touchdown_state: expected an object, got {got}")
    tds = data["touchdown_state"]
    td = TouchdownState(
        _vector(tds, "theta_rad", n, str(path)), _vector(tds, "dtheta_rad_s", n, str(path))
    )
    tf = data.get("flight_time_s")
    if tf is not None:
        x = _finite_number(tf)
        if x is None or not x > 0:
            raise ConfigError(
                "--gait", f"{path}: flight_time_s: expected a positive number, got {_what(tf)}"
            )
        tf = x
    return td, tf
