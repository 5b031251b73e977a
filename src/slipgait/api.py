"""The Python API for notebooks: find a gait, simulate it, load a results directory.

::

    import slipgait

    gait = slipgait.find_gait(speed=1.0)      # a PeriodicGait (analysis.library.find_gait)
    run = slipgait.simulate(gait, hops=5)     # a HopRun: the hops, sampled and summarized
    run.summary["forward_speed_m_s"]          # the numbers of summary.json
    run.to_pandas()                           # the trajectory (trajectory.csv), a DataFrame
    run.to_pandas("hops")                     # one row per hop (hops.csv)
    run.plot()                                # the paper's figures: name -> matplotlib Figure
    old = slipgait.load("results/hop")        # a directory of `slipgait hop`, as a HopRun

:func:`simulate` runs what ``slipgait hop`` runs (jobs.hop, without writing a directory):
``hops`` consecutive hops of the gait with every flight re-planned from its actual takeoff
toward the gait's touchdown state (:func:`~slipgait.simulation.hop.simulate_hops_until_failure`);
with ``stabilize`` the hop-to-hop feedback designed at the gait
(:func:`~slipgait.analysis.stabilize.stabilizing_feedback`: planned landing, LQR) sets each
flight's target, flight time and stiffness from the touchdown state.  The trajectory is
sampled (:func:`~slipgait.analysis.trajectory.sample_hops`) and summarized
(:func:`~slipgait.analysis.summary.summarize`) as for ``trajectory.csv`` and ``summary.json``,
so a run and the directory ``slipgait hop`` writes for the same gait hold the same columns and
the same numbers (``tests/test_api.py`` checks it).

:func:`load` reads such a directory (``config.toml``, ``summary.json``, ``trajectory.csv``,
``gait.json`` and ``hops.csv`` where present) into the same :class:`HopRun`; its ``gait`` is
the gait of ``gait.json``, so ``slipgait.simulate(slipgait.load(DIR).gait)`` runs it again.

This module sits at the level of :mod:`slipgait.jobs` (a sibling: neither imports the other)
and uses every layer below.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from slipgait.analysis.gaits import GaitRequest
from slipgait.analysis.periodic import GAIT_VARIABLES, PeriodicGait, floquet_multipliers
from slipgait.analysis.summary import KEEP_HOPS, multiplier_record, run_hops
from slipgait.errors import ConfigError
from slipgait.hybrid.problem import HopProblem, TouchdownState
from slipgait.io.config import OutputOptions, load_config
from slipgait.io.results import load_gait_problem
from slipgait.simulation.hop import Disturbances, HopResult
from slipgait.viz.html.data import read_run, read_table

__all__ = ["HopRun", "simulate", "load", "KEEP_HOPS"]


@dataclass(frozen=True, eq=False)  # compared by identity: its columns are numpy arrays
class HopRun:
    """Hops of a gait: simulated (:func:`simulate`) or read back (:func:`load`).

    Attributes
    ----------
    gait : PeriodicGait or None
        The periodic gait the hops follow (None: a HopProblem simulated as given, or a
        directory written with ``--no-solve``).
    problem : HopProblem
        The problem that was run: the robot (``problem.chain``), SLIP, gains, options, and the
        touchdown state of the first hop.
    summary : dict
        The numbers of the run (the keys of ``summary.json``: ``forward_speed_m_s``,
        ``cycle_time_s``, ``peak_abs_tau_knee_Nm``, ..., SI units); ``summary["failure"]`` is
        None or the failure that ended the run early (kind, phase, hop, time, message).
    trajectory : dict of str -> ndarray
        The sampled hops, columns of ``trajectory.csv``
        (:mod:`slipgait.analysis.trajectory`; SI units, radians).
    hop_table : dict of str -> ndarray or None
        One entry per hop, columns of ``hops.csv`` (touchdown state, deviation from the gait,
        speed, step, peak torques, tracking errors); None for a directory without hops.csv.
    hops : tuple of HopResult
        The simulated hops themselves (the solver output of every phase); empty for a loaded
        run.
    feedback : HopFeedback or None
        The hop-to-hop feedback of a stabilized simulation.
    path : Path or None
        The directory a loaded run was read from.
    """

    gait: PeriodicGait | None
    problem: HopProblem
    summary: dict = field(repr=False)
    trajectory: dict = field(repr=False)
    hop_table: dict | None = field(default=None, repr=False)
    hops: tuple[HopResult, ...] = field(default=(), repr=False)
    feedback: object = field(default=None, repr=False)
    path: Path | None = None

    @property
    def chain(self):
        """The robot (a :class:`~slipgait.models.chain.PlanarChain`)."""
        return self.problem.chain

    @property
    def failure(self) -> dict | None:
        """None, or the record of the failure that ended the run early."""
        return self.summary.get("failure")

    def __repr__(self) -> str:
        s = self.summary
        done = s.get("hops_completed", s.get("hops"))
        words = [f"{done} hops"]
        for key, fmt in (("forward_speed_m_s", "{:.3g} m/s"), ("cycle_time_s", "cycle {:.4g} s")):
            if isinstance(s.get(key), (int, float)):
                words.append(fmt.format(s[key]))
        if s.get("stabilized"):
            words.append("stabilized")
        if self.failure is not None:
            words.append(f"failed: {self.failure.get('kind')}")
        where = f", from {self.path}" if self.path is not None else ""
        return f"HopRun({', '.join(words)}{where})"

    def to_pandas(self, table: str = "trajectory"):
        """The run as a :class:`pandas.DataFrame`: ``"trajectory"`` (one row per sample, the
        columns of ``trajectory.csv``; ``phase`` is "stance" or "flight", ``hop`` counts from
        0) or ``"hops"`` (one row per hop, the columns of ``hops.csv``)."""
        import pandas as pd  # here, not at the top: pandas costs 0.5 s to import

        if table == "trajectory":
            columns = self.trajectory
        elif table == "hops":
            if self.hop_table is None:
                raise ConfigError("table", f"{self.path}: no hops.csv (written before it existed)")
            columns = self.hop_table
        else:
            raise ConfigError("table", f'expected "trajectory" or "hops", got {table!r}')
        frame = pd.DataFrame({name: np.asarray(col) for name, col in columns.items()})
        if "hop" in frame:  # read back from CSV as floats; hop numbers are integers
            frame["hop"] = frame["hop"].astype("int64")
        return frame

    def plot(self, which: str | None = None, snapshot_frames: int = 12):
        """The paper's figures of the trajectory (:func:`slipgait.viz.figures.hop_figures`:
        Figs. 4-8 and 12 and the tracking error), as matplotlib Figures (Agg, not registered
        with pyplot: in Jupyter run ``%matplotlib inline`` once and ``display`` them).

        ``which``: None for all of them, a dict name -> Figure (names as the PNG files of
        ``figures/`` without ".png": ``fig04_joint_angles``, ``fig05_slip_states``,
        ``fig06_snapshots``, ``fig07_torques``, ``fig08_ground_forces``,
        ``fig12_force_error``, ``slip_tracking_error``); or the start of one name ("fig04")
        for that Figure.
        """
        from slipgait.viz.figures import FIGURE_FILES, hop_figures

        names = [Path(f).stem for f in FIGURE_FILES]
        if which is not None:
            match = [n for n in names if n.startswith(which)]
            if len(match) != 1:
                raise ConfigError(
                    "which", f"{which!r} names {len(match)} figures; one of {', '.join(names)}"
                )
        figs = hop_figures(self.trajectory, self.chain, snapshot_frames=snapshot_frames)
        figs = {Path(name).stem: fig for name, fig in figs.items()}
        return figs if which is None else figs[match[0]]


def _noise(noise, seed: int, disturbances: Disturbances | None) -> Disturbances | None:
    if noise is None:
        return disturbances
    if disturbances is not None:
        raise ConfigError("noise", "give the noise inside disturbances= or as noise=, not both")
    try:
        sd_theta, sd_dtheta = (float(v) for v in noise)
    except (TypeError, ValueError):
        raise ConfigError(
            "noise", f"expected (sd_theta rad, sd_dtheta rad/s), got {noise!r}"
        ) from None
    try:
        return Disturbances(noise_theta=sd_theta, noise_dtheta=sd_dtheta, seed=seed)
    except ConfigError as exc:  # the command line's names (--noise, --seed): the arguments'
        raise ConfigError(exc.field.removeprefix("--"), exc.reason) from None


def _columns(records: list[dict]) -> dict[str, np.ndarray] | None:
    if not records:
        return None
    return {name: np.array([r[name] for r in records]) for name in records[0]}


def simulate(
    gait,
    hops: int = 5,
    stabilize: bool = False,
    noise=None,
    *,
    seed: int = 0,
    perturb: dict[str, float] | None = None,
    disturbances: Disturbances | None = None,
    control=None,
    feedback=None,
    sample_rate: float | None = None,
) -> HopRun:
    """Simulate ``hops`` consecutive hops of ``gait`` (``slipgait hop`` without the files).

    Parameters
    ----------
    gait : PeriodicGait, HopProblem or HopRun
        A gait (:func:`slipgait.find_gait`): every flight is re-planned from its actual
        takeoff toward the gait's touchdown state.  A HopProblem is run as given (its
        touchdown state, flight target and flight-time rule).  A HopRun: its gait.
    hops : int
        Number of hops (>= 1).
    stabilize : bool
        Run with the hop-to-hop feedback designed at the gait (planned landing and LQR,
        :func:`~slipgait.analysis.stabilize.stabilizing_feedback`; ``control``, a
        :class:`~slipgait.analysis.stabilize.ControlOptions`, configures it).  The open-loop
        gaits are unstable (multipliers above 1): without it a run drifts off the gait.
    feedback : HopFeedback, optional
        A feedback designed before (``run.feedback`` of a stabilized run of the same gait):
        the run is stabilized with it and the design (a few seconds) is skipped.
    noise : (float, float), optional
        Standard deviations (rad, rad/s) of the Gaussian noise added to the touchdown state
        at every touchdown after the first; ``seed`` seeds it.  ``disturbances``: noise,
        pushes and ground steps (:class:`~slipgait.simulation.hop.Disturbances`) instead.
    perturb : dict, optional
        Start off the gait: ``{"dtheta1": 1e-3}`` adds to the first touchdown state (names
        theta1..3, dtheta1..3; rad, rad/s).
    sample_rate : float, optional
        Hz of the trajectory (default: ``output.sample_rate_hz`` of the configuration).

    Returns
    -------
    HopRun
        Hops that end early (a failure after the first hop) are kept: ``run.failure`` says what
        failed, and a RuntimeWarning is issued.

    Raises
    ------
    ConfigError
        Bad input.
    SimulationFailure
        The first hop fails.
    """
    t_start = time.perf_counter()
    if isinstance(gait, HopRun):
        gait = gait.gait if gait.gait is not None else gait.problem
    if isinstance(gait, PeriodicGait):
        problem = replace(gait.problem, flight_time=None)  # each flight re-planned
        target = gait.touchdown
    elif isinstance(gait, HopProblem):
        problem, target, gait = gait, None, None
    else:
        raise ConfigError(
            "gait",
            "expected a PeriodicGait (slipgait.find_gait()), a HopProblem or a HopRun, "
            f"got {type(gait).__name__}",
        )
    if isinstance(hops, bool) or not isinstance(hops, (int, np.integer)) or hops < 1:
        raise ConfigError("hops", f"must be a whole number >= 1, got {hops!r}")
    hops = int(hops)
    dist = _noise(noise, seed, disturbances)
    if feedback is not None or stabilize:
        if gait is None:
            raise ConfigError("stabilize", "the feedback needs a periodic gait, not a HopProblem")
        if feedback is None:
            from slipgait.analysis.stabilize import stabilizing_feedback

            _, feedback = stabilizing_feedback(gait, control)
        elif not hasattr(feedback, "command"):
            raise ConfigError("feedback", f"expected a HopFeedback, got {type(feedback).__name__}")
        # the loop repeats its own touchdown state (after the planned landing's impact)
        problem = replace(problem, touchdown=TouchdownState.from_vector(feedback.nominal))
        target = None
    start = problem.touchdown.vector
    for name, value in (perturb or {}).items():
        if name not in GAIT_VARIABLES[:6]:
            raise ConfigError("perturb", f"expected theta1..3, dtheta1..3, got {name!r}")
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ConfigError("perturb", f"{name}: not a number: {value!r}") from None
        if not math.isfinite(value):
            raise ConfigError("perturb", f"{name}: must be finite, got {value}")
        start[GAIT_VARIABLES.index(name)] += value
    problem = replace(problem, touchdown=TouchdownState.from_vector(start))
    rate = OutputOptions().sample_rate_hz if sample_rate is None else float(sample_rate)
    OutputOptions(sample_rate_hz=rate)  # its check: ConfigError outside 2000..100000 Hz

    run = run_hops(problem, hops, target, feedback=feedback, disturbances=dist, sample_rate=rate)
    hop_list, failure, records, traj, summary = (
        run.hops, run.failure, run.records, run.trajectory, run.summary
    )  # fmt: skip
    if gait is not None:  # the open loop's stability (12 hop evaluations, ~10 ms compiled)
        mult, _ = floquet_multipliers(gait)
        summary["floquet_multipliers"] = multiplier_record(mult)
        summary["stable"] = bool(np.all(np.abs(mult) < 1.0))
        summary["gait_residual"] = gait.residual
    if feedback is not None:
        summary["feedback"] = {
            "inputs": list(feedback.inputs),
            "landing_speed_m_s": feedback.base.get("landing_vy"),
        }
    summary["failure"] = None if failure is None else failure.record()
    summary["total_wall_time_s"] = time.perf_counter() - t_start
    if failure is not None:
        warnings.warn(
            f"the run ended after {len(records)} of {hops} hops: {failure}",
            RuntimeWarning,
            stacklevel=2,
        )
    return HopRun(
        gait=gait,
        problem=problem,
        summary=summary,
        trajectory=traj,
        hop_table=_columns(records),
        hops=tuple(hop_list),
        feedback=feedback,
    )


def _gait_of(record: dict, path: Path, base: HopProblem) -> PeriodicGait:
    """The PeriodicGait of a gait.json (its numbers as recorded; nothing is re-solved)."""
    problem = load_gait_problem(path, base)
    try:
        solver = record.get("solver", {})
        request = record.get("request")
        if request is not None:
            request = GaitRequest(
                speed=request["speed_m_s"],
                hop_height=request["hop_height_m"],
                criterion=request["criterion"],
                clearance=request["clearance_m"],
                friction_limit=request["friction_limit"],
                torque_limit=request["torque_limit_Nm"],
            )
        return PeriodicGait(
            problem=problem,
            residual=float(record["residual"]),
            residual_vector=tuple(float(v) for v in record["residual_components"].values()),
            free=tuple(record.get("free", ())),
            iterations=int(solver.get("iterations", 0)),
            map_evaluations=int(solver.get("map_evaluations", 0)),
            wall_time_s=float(solver.get("wall_time_s", 0.0)),
            raw=None,
            seed=str(solver.get("seed", "file")),
            metrics=record.get("metrics"),
            request=request,
            binding=tuple(record.get("binding_constraints", ())),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ConfigError("DIR", f"{path}: not a gait record of slipgait hop ({exc!r})") from None


def load(directory: str | Path) -> HopRun:
    """Read a results directory of ``slipgait hop`` (:mod:`slipgait.io.results`) into a
    :class:`HopRun`: its robot and problem from ``config.toml``, ``summary.json``,
    ``trajectory.csv``, the gait of ``gait.json`` and the per-hop table of ``hops.csv`` (where
    present).  Raises ConfigError (field ``DIR``) for anything else or a damaged file."""
    path = Path(directory)
    if not path.is_dir():
        raise ConfigError("DIR", f"{path} is not a directory")
    missing = [
        n for n in ("config.toml", "summary.json", "trajectory.csv") if not (path / n).is_file()
    ]
    if missing:
        raise ConfigError(
            "DIR", f"{path} is not a results directory of slipgait hop (no {', '.join(missing)})"
        )
    config = load_config(path / "config.toml")
    data = read_run(path, config.problem.chain)
    gait = None
    if data.gait is not None:
        gait = _gait_of(data.gait, path / "gait.json", config.problem)
    hop_table = None
    if (path / "hops.csv").is_file():
        hop_table = read_table(path / "hops.csv")  # a partial last row (interrupted) dropped
    return HopRun(
        gait=gait,
        problem=config.problem,
        summary=data.summary,
        trajectory=data.trajectory,
        hop_table=hop_table,
        path=path,
    )
