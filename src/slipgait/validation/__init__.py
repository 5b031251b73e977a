"""Independent checks of the synthesized gait in another physics engine (MuJoCo).

:mod:`slipgait.validation.mujoco_replay` replays our torques in MuJoCo: (a) one stance with the
foot pinned by a hinge, feed-forward only; (b) the full hopping gait on MuJoCo's own ground
contact, feed-forward plus a joint-space PD.  MuJoCo is imported lazily, inside the functions,
so the rest of the package works without it.
"""

from slipgait.validation.mujoco_replay import (
    GaitReplay,
    PeriodicReference,
    ReplaySettings,
    StanceReplay,
    ValidationResult,
    replay_gait,
    replay_stance,
    validate_in_mujoco,
)

__all__ = [
    "GaitReplay",
    "PeriodicReference",
    "ReplaySettings",
    "StanceReplay",
    "ValidationResult",
    "replay_gait",
    "replay_stance",
    "validate_in_mujoco",
]
