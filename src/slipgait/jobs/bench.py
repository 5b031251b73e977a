"""Speed figures of the hop synthesis beside MuJoCo (``slipgait bench``; not a test).

:func:`measure` returns one dictionary measured in one run on this machine:

* ``hop_time_s``: median wall time of :func:`~slipgait.simulation.hop.simulate_hop` for one
  hop of the default periodic gait (stance with its controller and SLIP, takeoff, flight plan,
  flight, touchdown; the dense ``HopResult`` that ``slipgait hop`` samples), at the default
  tolerances (DOP853, rtol 1e-11, atol 1e-12, max_step 1 ms);
* ``mujoco_passive_time_s``: median wall time for MuJoCo, through its Python bindings
  (``mj_step`` with ``nstep``), to simulate the same duration (the hop's cycle time) of the same
  chain with the foot pinned, zero torques, RK4 at a 1e-4 s step, from the same touchdown state;
* ``ratio``: the first over the second;
* ``gait_find_time_s``, ``gait_find_hop_evaluations``: the default fixed-point solve of
  ``slipgait hop`` (:func:`~slipgait.analysis.periodic.find_periodic_gait` from the configured
  touchdown state, which keeps Table 2's shank and thigh angles), median wall time; the same
  solve from Table 2 as printed (seeded, since its stance diverges) is in ``details``;
* ``batch_hops_per_s``: independent hop evaluations (plan-end map: stance, flight plan, flight
  to its end, eq. 11) of a grid of touchdown states around the gait through a
  ``ProcessPoolExecutor`` on all CPUs, the executor path of ``slipgait gait sweep`` and the
  multipliers (pool started and warm; its start-up is ``batch_pool_start_s``); beside it the
  same on threads (the engine's ``plan_end_residuals``; the compiled kernels release the GIL)
  and serially;
* ``cold_start_s``: from the start of a fresh ``python`` process to the end of its first hop
  (``import slipgait`` ... ``simulate_hop``), numba's caches warm; median of 3 after 2 warm-ups.

``engine`` selects the path measured ("fast" or "reference"); MuJoCo is the same either way.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from functools import partial

import numpy as np

from slipgait.engines import get_engine
from slipgait.runtime import process_pool

__all__ = ["measure", "mujoco_model_xml", "machine"]

_MJ_STEP = 1e-4


def _table2_solve(base) -> dict:
    """The same solve started from Table 2 as printed (its stance diverges, so the solver
    seeds from it, :func:`~slipgait.analysis.periodic.find_periodic_gait`): one timing."""
    from slipgait.analysis.periodic import find_periodic_gait
    from slipgait.simulation.hop import TouchdownState

    t0 = time.perf_counter()
    g = find_periodic_gait(replace(base, touchdown=TouchdownState.table2()))
    return {
        "table2_as_printed_time_s": time.perf_counter() - t0,
        "table2_as_printed_hop_evaluations": int(g.map_evaluations),
        "table2_as_printed_seed": g.seed,
    }


def machine() -> dict:
    """The machine the figures were measured on."""
    model = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    info = {
        "nproc": os.cpu_count(),
        "cpu_model": model,
        "python": platform.python_version(),
    }
    try:
        info["load_average_1min"] = os.getloadavg()[0]
    except OSError:
        pass
    for mod in ("numpy", "scipy", "numba", "mujoco"):
        try:
            info[mod] = __import__(mod).__version__
        except ImportError:
            info[mod] = None
    return info


def mujoco_model_xml(chain) -> str:
    """MJCF of ``chain`` with the foot pinned (a hinge at the origin), RK4 at 1e-4 s.

    The chain lies in the x-z plane, z up, hinges about +y: a positive hinge angle tilts the
    link's distal end toward +x as in the package; hinge angles are relative to the parent.
    Link CoMs at ``d_i`` along the link, inertia ``I_i`` about every axis (the planar motion
    sees only the y one), no actuators (zero torques), no contacts.
    """
    body = ""
    for i in reversed(range(chain.n)):
        pos = "0 0 0" if i == 0 else f"0 0 {float(chain.length[i - 1])!r}"
        inertia = float(chain.inertia[i])
        body = (
            f'<body pos="{pos}"><joint type="hinge" axis="0 1 0"/>'
            f'<inertial pos="0 0 {float(chain.d[i])!r}" mass="{float(chain.m[i])!r}" '
            f'diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>{body}</body>'
        )
    return (
        f'<mujoco><option integrator="RK4" timestep="{_MJ_STEP!r}" '
        f'gravity="0 0 {-float(chain.gravity)!r}"/>'
        f"<worldbody>{body}</worldbody></mujoco>"
    )


def _median_time(fn, repeats: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def _mujoco_passive(chain, q, dq, duration: float, repeats: int) -> dict:
    import mujoco

    model = mujoco.MjModel.from_xml_string(mujoco_model_xml(chain))
    data = mujoco.MjData(model)
    nstep = int(round(duration / _MJ_STEP))
    qrel = np.r_[q[0], np.diff(q)]
    dqrel = np.r_[dq[0], np.diff(dq)]
    times = []
    for _ in range(repeats):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = qrel
        data.qvel[:] = dqrel
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, nstep=nstep)
        times.append(time.perf_counter() - t0)
    return {"median": statistics.median(times), "steps": nstep, "all": times}


def _plan_end_row(base, tf: float, x: np.ndarray) -> float:
    from slipgait.analysis.periodic import plan_end_residual
    from slipgait.simulation.hop import TouchdownState

    res, _ = plan_end_residual(base, TouchdownState(tuple(x[:3]), tuple(x[3:])), tf)
    return float(res[0])


def _worker_warm(engine: str) -> int:
    get_engine(engine).warm_up()
    return os.getpid()


def _batch(base, gait_x, tf, engine: str, n: int) -> dict:
    rng = np.random.default_rng(0)
    xs = gait_x + rng.normal(0.0, 1e-3, (n, 6))
    workers = os.cpu_count() or 1
    out: dict = {"states": n, "workers": workers}
    t0 = time.perf_counter()
    with process_pool(workers) as pool:
        list(pool.map(_worker_warm, [engine] * workers))
        out["batch_pool_start_s"] = time.perf_counter() - t0
        fun = partial(_plan_end_row, base, tf)
        chunk = max(1, n // (4 * workers))
        times = []
        for _ in range(3):
            t1 = time.perf_counter()
            list(pool.map(fun, xs, chunksize=chunk))
            times.append(time.perf_counter() - t1)
    out["batch_hops_per_s"] = n / statistics.median(times)
    t1 = time.perf_counter()
    for x in xs[: max(1, n // 4)]:
        fun(x)
    out["batch_serial_hops_per_s"] = max(1, n // 4) / (time.perf_counter() - t1)
    repeats = 3 if n >= 1000 else 1  # the reference engine's batch is small and slow
    times = []
    for _ in range(repeats):
        t1 = time.perf_counter()
        get_engine(engine).plan_end_residuals(base, xs, tf, workers=workers)
        times.append(time.perf_counter() - t1)
    out["batch_threads_hops_per_s"] = n / statistics.median(times)
    return out


_COLD = """
import time
from dataclasses import replace
from slipgait.io.config import default_config
from slipgait.simulation.hop import simulate_hop
p = default_config().problem
simulate_hop(replace(p, options=replace(p.options, engine={engine!r})))
print(repr(time.time()))
"""


def _cold_start(engine: str, repeats: int = 3, warm: int = 2) -> dict:
    code = _COLD.format(engine=engine)
    times = []
    for k in range(warm + repeats):
        start = time.time()
        done = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        )
        if k >= warm:
            times.append(float(done.stdout.strip().splitlines()[-1]) - start)
    return {"median": statistics.median(times), "all": times}


def _repeats(once_s: float, most: int, budget_s: float) -> int:
    """How many repeats of a measurement that took ``once_s`` fit ``budget_s`` (1..most)."""
    return int(max(1, min(most, budget_s // max(once_s, 1e-9))))


def measure(
    engine: str = "fast", quick: bool = False, hop_command: bool = False, progress=None
) -> dict:
    """Measure the figures of the module docstring for ``engine``; returns a JSON-ready dict.

    ``progress(line)``, when given, is called before and after each measurement with one line
    saying what is being measured or what it measured."""
    from slipgait.analysis.periodic import find_periodic_gait
    from slipgait.io.config import default_config
    from slipgait.simulation.hop import simulate_hop

    def say(line: str) -> None:
        if progress is not None:
            progress(line)

    say(f"warming up the {engine} engine (compiles the kernels on a first run)")
    t_setup = time.perf_counter()
    get_engine(engine).warm_up()
    warm_s = time.perf_counter() - t_setup
    say(f"warm-up: {warm_s:.2f} s; timing the default gait solve")
    base = default_config().problem
    base = replace(base, options=replace(base.options, engine=engine))

    # the default fixed-point solve; repeats sized by the first one (about 10 s of solves)
    t0 = time.perf_counter()
    gait = find_periodic_gait(base)
    solve_times = [time.perf_counter() - t0]
    n_solve = _repeats(solve_times[0], 3 if quick else 7, budget_s=3.0 if quick else 10.0)
    for _ in range(n_solve - 1):
        t0 = time.perf_counter()
        gait = find_periodic_gait(base)
        solve_times.append(time.perf_counter() - t0)

    say(f"gait solve: median {statistics.median(solve_times):.3g} s over {n_solve}; timing one hop")
    # one hop of that gait, flight re-planned as in `slipgait hop`
    problem = replace(gait.problem, flight_time=None)
    t0 = time.perf_counter()
    hop = simulate_hop(problem)
    n_hop = _repeats(time.perf_counter() - t0, 50 if quick else 300, budget_s=2.0)
    hop_time, hop_all = _median_time(lambda: simulate_hop(problem), n_hop)

    say(f"one hop: median {1e3 * hop_time:.3g} ms over {n_hop}; timing MuJoCo")
    # MuJoCo, the passive pinned chain for the hop's cycle time
    q, dq = problem.touchdown.q, problem.touchdown.dq
    mj = _mujoco_passive(problem.chain, q, dq, hop.cycle_time, 30 if quick else 200)
    say(f"MuJoCo, the passive chain: median {1e3 * mj['median']:.3g} ms; timing the batch")

    gait_x = np.r_[q, dq]
    n_batch = _repeats(hop_time, 2000 if quick else 8000, budget_s=4.0 if quick else 10.0)
    batch = _batch(base, gait_x, gait.flight_time, engine, max(n_batch, 16))
    say(
        f"batch: {batch['batch_hops_per_s']:.4g} hops/s over {batch['workers']} processes; "
        "timing the cold start (fresh processes)"
    )
    cold = _cold_start(engine, repeats=2 if quick else 3, warm=1 if quick else 2)
    say(f"cold start: median {cold['median']:.3g} s")

    out = {
        "engine": engine,
        "hop_time_s": hop_time,
        "mujoco_passive_time_s": mj["median"],
        "ratio": hop_time / mj["median"],
        "gait_find_time_s": statistics.median(solve_times),
        "gait_find_hop_evaluations": int(gait.map_evaluations),
        "batch_hops_per_s": batch["batch_hops_per_s"],
        "cold_start_s": cold["median"],
        "details": {
            "hop": {
                "repeats": n_hop,
                "best_s": min(hop_all),
                "cycle_time_s": hop.cycle_time,
                "stance_steps": int(len(hop.stance.raw.t) - 1),
                "flight_steps": int(len(hop.flight.raw.t) - 1),
                "rhs_evaluations": int(hop.stance.raw.nfev + hop.flight.raw.nfev),
            },
            "mujoco": {
                "steps": mj["steps"],
                "step_s": _MJ_STEP,
                "integrator": "RK4",
                "repeats": len(mj["all"]),
                "best_s": min(mj["all"]),
                "per_step_s": mj["median"] / mj["steps"],
            },
            "gait_find": {
                "repeats": n_solve,
                "all_s": solve_times,
                "iterations": int(gait.iterations),
                "residual": float(gait.residual),
                "theta3": float(gait.touchdown.theta[2]),
                **_table2_solve(base),
            },
            "batch": batch,
            "cold_start": cold,
            "warm_up_s": warm_s,
        },
        "machine": machine(),
    }
    if hop_command:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            cfg = os.path.join(tmp, "engine.toml")
            with open(cfg, "w") as fh:
                fh.write(f'[simulation]\nengine = "{engine}"\n')
            say("timing `slipgait hop` end to end")
            start = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "slipgait", "hop", "--config", cfg, "--out",
                 os.path.join(tmp, "hop")],
                capture_output=True, check=True,
            )  # fmt: skip
            out["slipgait_hop_s"] = time.perf_counter() - start
            say(f"slipgait hop: {out['slipgait_hop_s']:.3g} s")
    return out
