r"""Hop-to-hop feedback: the event-based level of a two-level hopping controller.

The synchronization controller (eqs. 20-33) makes each stance follow a SLIP and the flight plan
brings the shank and thigh to the planned touchdown posture; a periodic gait repeats if the
touchdown state is exactly the gait's.  It never is (the gaits are open-loop unstable, their
largest Floquet multiplier about 2), so at each touchdown a :class:`HopFeedback` measures the
touchdown state ``x_k`` (the angles and rates after the foot has stopped) and sets, for the hop
that starts, a few parameters of the two lower-level controllers (the second level of
Poulakakis and Grizzle's SLIP-embedding hopper, 2009; Raibert's foot placement is the special
case of one input)::

    u_k = u* - K (x_k - x*)          clipped to the inputs' limits

with the inputs (:data:`INPUTS`): offsets of the flight plan's touchdown target (shank and
thigh angles and rates), of its flight time, and the relative change of the SLIP's k/m for the
coming stance.  ``K`` is designed on the linearization of the hop-to-hop map with those inputs
(:mod:`slipgait.analysis.stabilize`: discrete LQR or deadbeat), so that the closed loop's
multipliers ``eig(A - B K)`` lie well inside the unit circle.

Everything here works on plain arrays of the measured state: the same object drives our own
simulation (:func:`slipgait.simulation.hop.simulate_hops`) and a controller running on another
engine's state (MuJoCo).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["INPUTS", "INPUT_LIMITS", "HopCommand", "HopFeedback", "hop_command"]

INPUTS = (
    "target_theta1",
    "target_theta2",
    "target_dtheta1",
    "target_dtheta2",
    "flight_time",
    "stiffness",
    "rest_length",
    "landing_vx",
    "landing_vy",
)
"""The parameters a hop-to-hop feedback may set: the flight plan's target shank and thigh
angles (rad) and rates (rad/s), an offset of the flight time (s), and the relative change of
the coming stance's k/m (1), the relative change of its rest length (1; a preload that adds
energy), and the foot's landing velocity (m/s, horizontal and downward; with a planned landing
the impact they cause changes the energy and the centroidal angular momentum, the two
quantities the synchronized stance and a foot landing at rest conserve)."""

INPUT_LIMITS = {
    "target_theta1": 0.15,
    "target_theta2": 0.15,
    "target_dtheta1": 3.0,
    "target_dtheta2": 3.0,
    "flight_time": 0.02,
    "stiffness": 0.3,
    "rest_length": 0.03,
    "landing_vx": 0.3,
    "landing_vy": 0.3,
}
"""Largest |adjustment| per input (rad, rad/s, s, 1, m/s): beyond the linear range a larger
command would only drive the robot further from the gait.  The landing velocity's 0.3 m/s
(a foot landing at most ~0.3 m/s faster than planned, against a CoM that comes down at
0.5-0.7 m/s): with 0.1 m/s, 15 of the 18 +-10 % touchdown-rate perturbations of
``benchmarks/sustained.py`` recovered, with 0.3 m/s all 18 (2026-12-15): the impact is the only
input that removes energy (a preload only adds it), and a 10 % rate error changed the CoM's
energy by 0.03 to 0.14 J there."""


def hop_command(target, base: dict, adj: dict, profile=None) -> HopCommand:
    """The command for the nominal flight-plan ``target`` (theta, dtheta), the nominal scalar
    inputs ``base`` and the ``adj``-ustments (names of :data:`INPUTS`): the one rule by which
    a feedback's inputs become a hop's parameters (the simulation and the design's
    linearization both use it)."""
    target = np.asarray(target, dtype=float)
    n = target.size // 2
    tq = target[:n].copy()
    tdq = target[n:].copy()
    for j in range(n - 1):
        tq[j] += adj.get(f"target_theta{j + 1}", 0.0)
        tdq[j] += adj.get(f"target_dtheta{j + 1}", 0.0)

    def total(name):
        return base.get(name, 0.0) + adj.get(name, 0.0)

    planned = "landing_vy" in base
    return HopCommand(
        tq,
        tdq,
        flight_time_offset=total("flight_time"),
        stiffness_scale=1.0 + total("stiffness"),
        rest_length_scale=1.0 + total("rest_length"),
        landing_vx=total("landing_vx") if planned else 0.0,
        landing_speed=max(total("landing_vy"), 0.0) if planned else None,
        profile=profile,
        adjustments=adj,
    )


@dataclass(frozen=True)
class HopCommand:
    """What the coming hop uses: the flight plan's target posture (``target_q``,
    ``target_dq``, rad, rad/s), an offset of its flight time (s) and a factor on the SLIP's
    k/m for the coming stance."""

    target_q: np.ndarray
    target_dq: np.ndarray
    flight_time_offset: float = 0.0
    stiffness_scale: float = 1.0
    rest_length_scale: float = 1.0
    landing_vx: float = 0.0
    landing_speed: float | None = None
    profile: object = None
    adjustments: dict = field(default_factory=dict)


@dataclass(frozen=True)
class HopFeedback:
    """``u = -K (x - x*)`` at each touchdown (module docstring).

    Attributes
    ----------
    nominal : ndarray (2 n,)
        x*: the gait's touchdown state (theta, dtheta), rad, rad/s (after the impact).
    far_gain, far_threshold, scale :
        A gentler gain for large deviations: used when the deviation, divided by ``scale``
        (per state entry, rad and rad/s), has a 2-norm above ``far_threshold`` (the fast gain
        near the gait, where the linearization holds; the gentle one recovers from far).
    base : dict
        The nominal values of the scalar inputs (``flight_time``, ``stiffness``,
        ``rest_length``, ``landing_vx``, ``landing_vy``; missing: 0) to which the adjustments
        add; ``landing_vy`` present means a planned landing.
    target : ndarray (2 n,) or None
        The flight plan's nominal target (theta, dtheta); None: the nominal state (a foot that
        lands at rest).  A transversal touchdown aims at other shank and thigh rates, so that
        the foot arrives moving down and the impact brings the state to x*.
    gain : ndarray (len(inputs), 2 n)
        K.
    inputs : tuple of str
        Names from :data:`INPUTS`, the rows of ``gain``.
    open_loop, closed_loop : ndarray
        The multipliers of the linearized map without and with the feedback (diagnostics).
    """

    nominal: np.ndarray
    gain: np.ndarray
    inputs: tuple[str, ...]
    open_loop: np.ndarray = field(default_factory=lambda: np.empty(0))
    closed_loop: np.ndarray = field(default_factory=lambda: np.empty(0))
    target: np.ndarray | None = None
    base: dict = field(default_factory=dict)
    far_gain: np.ndarray | None = None
    far_threshold: float = np.inf
    scale: np.ndarray | None = None
    profile: object = None
    """The gait's flight profile (a control.flight.FlightProfile), given to every hop: a
    schedule of gaits changes it with the gait."""
    surprise_time: float = np.inf
    """s: a touchdown sensed more than this before or after its plan's end met a ground the
    plan did not know (a blind step); the stance that starts there runs on the nominal inputs
    (no adjustment: the deviation it measures comes from the ground, not from the gait, and far
    outside the linearization), and the feedback acts again from the next touchdown on."""

    def __post_init__(self) -> None:
        bad = [name for name in self.inputs if name not in INPUTS]
        if bad:
            raise ValueError(f"unknown feedback inputs {bad} (known: {', '.join(INPUTS)})")
        gain = np.asarray(self.gain, dtype=float)
        if gain.shape != (len(self.inputs), np.asarray(self.nominal).size):
            raise ValueError(f"gain shape {gain.shape} does not match the inputs and the state")

    @classmethod
    def none(cls, nominal, target=None) -> HopFeedback:
        """No feedback: the nominal target every hop (the open loop)."""
        nominal = np.asarray(nominal, dtype=float)
        return cls(nominal, np.zeros((0, nominal.size)), (), target=target)

    def adjustments(self, x: np.ndarray) -> dict[str, float]:
        """The inputs' adjustments for the touchdown state ``x``, clipped to INPUT_LIMITS."""
        dx = np.asarray(x, dtype=float) - self.nominal
        gain = self.gain
        if self.far_gain is not None:
            size = float(np.linalg.norm(dx / (self.scale if self.scale is not None else 1.0)))
            if size > self.far_threshold:
                gain = self.far_gain
        u = -np.asarray(gain) @ dx
        return {
            name: float(np.clip(v, -INPUT_LIMITS[name], INPUT_LIMITS[name]))
            for name, v in zip(self.inputs, u, strict=True)
        }

    def command(self, x: np.ndarray, touchdown_error: float = 0.0) -> HopCommand:
        """The :class:`HopCommand` for the hop that starts at touchdown state ``x``: the
        nominal target (the gait's touchdown posture) with the adjustments
        (:func:`hop_command`); none where the touchdown came ``touchdown_error`` (s, sensed
        contact time minus the plan's end) more than :attr:`surprise_time` off its plan."""
        base = self.nominal if self.target is None else self.target
        adj = {} if abs(touchdown_error) > self.surprise_time else self.adjustments(x)
        return hop_command(base, self.base, adj, self.profile)
