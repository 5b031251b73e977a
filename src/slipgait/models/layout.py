r"""Named layouts of the flat vectors the integrators carry: phase states and model parameters.

Every state vector and the compiled engine's parameter vector are plain float64 arrays (what an
ODE solver and a numba kernel need).  Their slots are declared here once, by name; code reads
``y[S.r]`` or ``p[P.kp]``, never ``y[6]`` or ``p[14]``.  A :class:`Layout` maps each name to an
``int`` (a scalar slot) or a ``slice`` (a vector slot); the module-level integer constants below
are the same offsets for the compiled kernels (numba freezes module globals as constants).

Stance (foot pinned at the foothold), for an n-link chain, :func:`stance_layout` ``(n)``::

    q (n)  rad        link angles, absolute from the vertical
    dq (n) rad/s      their rates
    r      m          SLIP leg length       phi   rad    SLIP leg angle, + forward
    dr     m/s        its rate              dphi  rad/s  its rate

Flight (foot free; the lower n - 1 angles follow the flight plan), :data:`FLIGHT`::

    q_top   rad       top link (torso) angle     dq_top  rad/s  its rate
    foot    m (2)     foot position (x, y)       foot_v  m/s (2) foot velocity

Time in flight runs from takeoff (the plan's tau).

Parameters of the compiled engine, :data:`PARAMS` (three links)::

    cmat (9)   kg m^2   c_ij of the chain (eq. 5), row-major
    w (3)      kg m     first mass moments w_i
    mtot       kg       total mass                  g      m/s^2   gravity
    kp         1/s^2    gain of eq. 24              kd     1/s     gain of eq. 24
    stiffness  N/m      SLIP stiffness k            r0     m       SLIP rest length
    length (3) m        link lengths
    max_rate   rad/s    max_joint_rate guard        sing_tol  1    singular_tolerance guard
    plan (16)  rad s^-k flight profile: power-basis coefficients a_0..a_7 of the two prescribed
                        joints, row-major (2, 8) (eq. 7 for a cubic: a_4.. = 0)
    plan_degree  1      polynomial degree of the plan (3: the paper's cubic)
    profile_kind 1      0 the cubic, 1 the quintic (control.flight.FlightProfile)
    early (2), late (2) rad  the quintic's offsets of shank and thigh at s = 1/4 and 3/4
    tf_offset  s        added to the plan's flight time (hop-to-hop feedback)
    ground     m        height of the landing ground above the takeoff ground
    r0_scale   1        SLIP rest length over the touchdown rho (fused plan-end map)
"""

from __future__ import annotations

import functools
from collections.abc import Iterable

import numpy as np

__all__ = [
    "Layout",
    "stance_layout",
    "FLIGHT",
    "PARAMS",
    "PLAN_COEFFS",
    "STANCE3",
    "METRICS",
    "touchdown_layout",
    "state_labels",
    "STATE_UNITS",
]


class Layout:
    """Named slots of a flat vector: ``layout.name`` is an ``int`` (size 1) or a ``slice``.

    Parameters
    ----------
    fields : iterable of (name, size)
        In order; a field of size 1 is a scalar slot.
    """

    def __init__(self, fields: Iterable[tuple[str, int]]) -> None:
        self.fields = tuple(fields)
        offset = 0
        slots: dict[str, int | slice] = {}
        for name, size in self.fields:
            slots[name] = offset if size == 1 else slice(offset, offset + size)
            offset += size
        self.size = offset
        self._slots = slots
        self.names = tuple(name for name, _ in self.fields)

    def __getattr__(self, name: str) -> int | slice:
        try:
            return self.__dict__["_slots"][name]
        except KeyError:
            raise AttributeError(f"layout has no slot {name!r}") from None

    def offset(self, name: str) -> int:
        """First index of slot ``name``."""
        slot = self._slots[name]
        return slot if isinstance(slot, int) else slot.start

    def labels(self, n_of: dict[str, list[str]] | None = None) -> list[str]:
        """One label per entry (``q1``.. for vectors, or the names given in ``n_of``)."""
        n_of = n_of or {}
        out = []
        for name, size in self.fields:
            if size == 1:
                out.append(name)
            else:
                out.extend(n_of.get(name, [f"{name}{i + 1}" for i in range(size)]))
        return out

    def empty(self) -> np.ndarray:
        return np.zeros(self.size)

    def __repr__(self) -> str:
        return f"Layout({', '.join(f'{n}[{s}]' for n, s in self.fields)})"


@functools.cache  # one Layout per chain size (a layout is never changed)
def stance_layout(n: int) -> Layout:
    """The stance state of an ``n``-link chain: (q, dq, r, phi, dr, dphi)."""
    return Layout((("q", n), ("dq", n), ("r", 1), ("phi", 1), ("dr", 1), ("dphi", 1)))


@functools.cache
def touchdown_layout(n: int) -> Layout:
    """The touchdown state of an ``n``-link chain (foot at rest on the ground): (q, dq)."""
    return Layout((("q", n), ("dq", n)))


STANCE3 = stance_layout(3)
"""The stance layout of the three-link biped (the compiled engine's)."""

FLIGHT = Layout((("q_top", 1), ("dq_top", 1), ("foot", 2), ("foot_v", 2)))
"""The flight state: top-link angle and rate, foot position and velocity."""

STATE_UNITS = {
    "q": "rad",
    "dq": "rad/s",
    "r": "m",
    "phi": "rad",
    "dr": "m/s",
    "dphi": "rad/s",
    "q_top": "rad",
    "dq_top": "rad/s",
    "foot": "m",
    "foot_v": "m/s",
}
"""Unit of each slot of the state layouts (stance, flight, touchdown)."""

_STATE_NAMES = {
    "q": "theta{}",
    "dq": "dtheta{}",
    "q_top": "theta_top",
    "dq_top": "dtheta_top",
    "foot": ("foot_x", "foot_y"),
    "foot_v": ("foot_vx", "foot_vy"),
}


def state_labels(layout: Layout) -> tuple[tuple[str, str], ...]:
    """``(name, unit)`` of every entry of a state of ``layout`` (stance, flight or touchdown),
    in the names of the messages and the README: ``theta1..n`` and ``dtheta1..n`` (rad,
    rad/s), ``r, phi, dr, dphi`` (the SLIP), ``theta_top, dtheta_top, foot_x, foot_y, foot_vx,
    foot_vy`` (flight)."""
    out = []
    for name, size in layout.fields:
        unit = STATE_UNITS[name]
        pattern = _STATE_NAMES.get(name, name)
        if isinstance(pattern, tuple):
            out.extend((p, unit) for p in pattern)
        elif size == 1:
            out.append((pattern.format(1), unit))
        else:
            out.extend((pattern.format(i + 1), unit) for i in range(size))
    return tuple(out)


PLAN_COEFFS = 8
"""Coefficients per prescribed joint in the packed flight plan (degree <= 7)."""

PARAMS = Layout(
    (
        ("cmat", 9),
        ("w", 3),
        ("mtot", 1),
        ("g", 1),
        ("kp", 1),
        ("kd", 1),
        ("stiffness", 1),
        ("r0", 1),
        ("length", 3),
        ("max_rate", 1),
        ("sing_tol", 1),
        ("plan", 2 * PLAN_COEFFS),
        ("plan_degree", 1),
        ("profile_kind", 1),
        ("early", 2),
        ("late", 2),
        ("tf_offset", 1),
        ("ground", 1),
        ("r0_scale", 1),
        ("plan_duration", 1),
        ("hold", 1),
        ("window_start", 1),
        ("window", 2 * PLAN_COEFFS),
    )
)
"""The compiled engine's parameter vector (module docstring)."""

# ---- the same offsets as plain integers, for the compiled kernels -------------------------
S_Q = STANCE3.offset("q")
S_DQ = STANCE3.offset("dq")
S_R = STANCE3.offset("r")
S_PHI = STANCE3.offset("phi")
S_DR = STANCE3.offset("dr")
S_DPHI = STANCE3.offset("dphi")
S_SIZE = STANCE3.size

F_QTOP = FLIGHT.offset("q_top")
F_DQTOP = FLIGHT.offset("dq_top")
F_X = FLIGHT.offset("foot")
F_Y = F_X + 1
F_VX = FLIGHT.offset("foot_v")
F_VY = F_VX + 1
F_SIZE = FLIGHT.size

P_CMAT = PARAMS.offset("cmat")
P_W = PARAMS.offset("w")
P_MTOT = PARAMS.offset("mtot")
P_G = PARAMS.offset("g")
P_KP = PARAMS.offset("kp")
P_KD = PARAMS.offset("kd")
P_STIFF = PARAMS.offset("stiffness")
P_R0 = PARAMS.offset("r0")
P_LEN = PARAMS.offset("length")
P_MAX_RATE = PARAMS.offset("max_rate")
P_SING_TOL = PARAMS.offset("sing_tol")
P_PLAN = PARAMS.offset("plan")
P_PLAN_DEGREE = PARAMS.offset("plan_degree")
P_PROFILE_KIND = PARAMS.offset("profile_kind")
P_EARLY = PARAMS.offset("early")
P_LATE = PARAMS.offset("late")
P_TF_OFFSET = PARAMS.offset("tf_offset")
P_GROUND = PARAMS.offset("ground")
P_R0_SCALE = PARAMS.offset("r0_scale")
P_PLAN_DURATION = PARAMS.offset("plan_duration")
P_HOLD = PARAMS.offset("hold")
P_WINDOW_START = PARAMS.offset("window_start")
P_WINDOW = PARAMS.offset("window")
P_SIZE = PARAMS.size

METRICS = Layout(
    (
        ("speed", 1),  # m/s, step length / cycle time
        ("step_length", 1),  # m, foot displacement over the hop
        ("stance_time", 1),  # s
        ("cycle_time", 1),  # s, stance + flight time of the plan
        ("apex_rise", 1),  # m, rise of the CoM in flight above its takeoff height
        ("takeoff_vx", 1),  # m/s, CoM velocity at takeoff
        ("takeoff_vy", 1),  # m/s
        ("peak_tau_knee", 1),  # N m, max |tau| over the samples of stance and flight
        ("peak_tau_hip", 1),  # N m
        ("smooth_peak_tau", 1),  # N m, the 20-norm of every |tau| sample (a smooth peak)
        ("effort", 1),  # N^2 m^2 s, integral of tau_knee^2 + tau_hip^2 over the hop
        ("positive_work", 1),  # J, integral of the positive joint powers over the hop
        ("friction", 1),  # 1, max |F_x / F_y| over the loaded stance samples
        ("min_grf_y", 1),  # N, lowest vertical ground force inside the stance
        ("min_clearance", 1),  # m, lowest foot height strictly inside the flight
        ("clearance_margin", 1),  # m, min over the flight of foot height minus the required
        ("mid_clearance", 1),  # m, foot height at mid-flight
        ("min_body_height", 1),  # m, lowest joint above the ground over the hop
    )
)
"""Numbers of one hop that the gait solvers constrain and optimise (one fused evaluation of
the compiled engine, or the reference's phase-wise one: ``Engine.evaluate_gait``).  The
required clearance is ``margin * 16 s^2 (1 - s)^2``, s = tau / T_f: ``margin`` at mid-flight,
vanishing with its slope at takeoff and touchdown, where a foot that lands at rest is on the
ground."""
M_SIZE = METRICS.size
