"""slipgait: gait synthesis for bipedal hopping by synchronizing a multi-link biped with a SLIP.

Implements Meghdari et al., "A Novel Method of Gait Synthesis for Bipedal Fast Locomotion",
J Intell Robot Syst 53:101-118 (2008).  Layers, imported one way (top uses bottom)::

    cli  ->  io (config, results)  ->  viz, analysis  ->  simulation  ->  control  ->  slip, models

Public API::

    PlanarChain.paper()           the Table 1 biped; mass_matrix(q), bias(q, dq), com(q)
    Slip, LinearSpring            the SLIP master model (eqs. 14-15)
    SynchronizationController     the feedback-linearizing CoM synchronization (eqs. 20-33)
    HopProblem, simulate_hop      one hybrid hop: stance -> takeoff -> flight -> touchdown
"""

from slipgait.control.flight import CubicProfile, FlightDynamics
from slipgait.control.sync import SyncGains, SynchronizationController
from slipgait.errors import ConfigError, SimulationFailure
from slipgait.models.chain import Link, PlanarChain
from slipgait.simulation.hop import (
    HopProblem,
    HopResult,
    SimulationOptions,
    TouchdownState,
    simulate_hop,
)
from slipgait.slip.model import LinearSpring, Slip

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "CubicProfile",
    "FlightDynamics",
    "HopProblem",
    "HopResult",
    "LinearSpring",
    "Link",
    "PlanarChain",
    "SimulationFailure",
    "SimulationOptions",
    "Slip",
    "SyncGains",
    "SynchronizationController",
    "TouchdownState",
    "simulate_hop",
]
