"""slipgait: gait synthesis for bipedal hopping by synchronizing a multi-link biped with a SLIP.

Implements Meghdari et al., "A Novel Method of Gait Synthesis for Bipedal Fast Locomotion",
J Intell Robot Syst 53:101-118 (2008).  Layers, imported one way (each uses only those below
it; the contracts in pyproject.toml, checked by ``lint-imports``)::

    cli                      parse arguments, print
    jobs | api               what one command does: run the library, hand results to io;
                             the Python API (find_gait, simulate, load) for notebooks
    io                       configuration (TOML schema), results directories, resumable tables
    viz                      figures and animations (matplotlib); nothing below plots
    validation | baselines   MuJoCo cross-checks; Kajita's method and the comparison
    analysis                 periodic gaits, stability, families, optimisation, summaries
    simulation               simulate_hop(s): the engine named by the options, run
    engines                  the registry and the backends: reference (numpy + solve_ivp), fast
    hybrid                   the engine contract, phases, guard table, problem and result types
    control                  synchronization controller (eqs. 20-33), flight plan (eqs. 7-10)
    slip                     the SLIP template (eqs. 14-15) and its toolkit
    models                   the planar chain (eqs. 1-5, 8), geometry, state layouts

Utilities used by every layer: ``errors``, ``schema`` (declared options), ``runtime``
(worker pools, interrupts).

Public API (``README.md``, "Python API"; examples/quickstart.ipynb)::

    find_gait(speed=, hop_height=, robot=)   the periodic gait on request (analysis.library)
    simulate(gait, hops=, stabilize=, noise=) hops of it: a HopRun (api)
    load(DIR)                     a results directory of ``slipgait hop`` as a HopRun (api)
    HopRun                        .summary, .gait, .to_pandas(), .plot()
    default_config(), load_config(path)   the configuration (io.config)
    find_periodic_gait, floquet_multipliers, simulate_hops, sample_hops, summarize
    PlanarChain.paper()           the Table 1 biped; mass_matrix(q), bias(q, dq), com(q)
    Slip, LinearSpring            the SLIP master model (eqs. 14-15)
    SynchronizationController     the feedback-linearizing CoM synchronization (eqs. 20-33)
    HopProblem, simulate_hop      one hybrid hop: stance -> takeoff -> flight -> touchdown
"""

from importlib import import_module

__version__ = "0.1.0"

# The public names are imported on first use (PEP 562), so that ``import slipgait`` (and the
# console script, which installs its interrupt handler first thing) does not pay for numpy,
# scipy and numba before it needs them.
_PUBLIC = {
    "find_gait": "slipgait.analysis.library",
    "simulate": "slipgait.api",
    "load": "slipgait.api",
    "HopRun": "slipgait.api",
    "GaitRequest": "slipgait.analysis.gaits",
    "PeriodicGait": "slipgait.analysis.periodic",
    "find_periodic_gait": "slipgait.analysis.periodic",
    "floquet_multipliers": "slipgait.analysis.periodic",
    "Disturbances": "slipgait.simulation.hop",
    "simulate_hops": "slipgait.simulation.hop",
    "sample_hops": "slipgait.analysis.trajectory",
    "summarize": "slipgait.analysis.summary",
    "default_config": "slipgait.io.config",
    "load_config": "slipgait.io.config",
    "ConfigError": "slipgait.errors",
    "CubicProfile": "slipgait.control.flight",
    "FlightDynamics": "slipgait.control.flight",
    "HopProblem": "slipgait.simulation.hop",
    "HopResult": "slipgait.simulation.hop",
    "LinearSpring": "slipgait.slip.model",
    "Link": "slipgait.models.chain",
    "PlanarChain": "slipgait.models.chain",
    "SimulationFailure": "slipgait.errors",
    "SimulationOptions": "slipgait.simulation.hop",
    "Slip": "slipgait.slip.model",
    "SyncGains": "slipgait.control.sync",
    "SynchronizationController": "slipgait.control.sync",
    "TouchdownState": "slipgait.simulation.hop",
    "simulate_hop": "slipgait.simulation.hop",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'slipgait' has no attribute {name!r}")
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
