"""Baseline gait generators that the paper compares its method with (paper sec. 5, Figs. 9-11).

* :mod:`slipgait.baselines.kajita`: the running pattern generation of Kajita et al. (ICRA
  2002), adapted to the planar N-link biped as NOTES.md sec. 6 describes it.
"""

from slipgait.baselines.kajita import (
    KajitaDesign,
    KajitaHop,
    KajitaStance,
    VerticalForceProfile,
    design_stance,
    joint_torques_from_generalized,
    kajita_hop,
    sample_kajita_hop,
    solve_horizontal_bvp,
    stance_inverse_kinematics,
)

__all__ = [
    "KajitaDesign",
    "KajitaHop",
    "KajitaStance",
    "VerticalForceProfile",
    "design_stance",
    "joint_torques_from_generalized",
    "kajita_hop",
    "sample_kajita_hop",
    "solve_horizontal_bvp",
    "stance_inverse_kinematics",
]
