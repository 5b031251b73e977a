r"""The reference engine of SLIP running: scipy's ``solve_ivp`` throughout.

Flight to touchdown and stance are both integrated with DOP853 (default rtol = atol = 1e-12,
:class:`~slipgait.slip.options.SlipToolkitOptions`): the stance on
:meth:`Slip.rhs <slipgait.slip.model.Slip.rhs>` for any spring law, the flight as
``(y, vy)' = (vy, -g)`` (an independent check of the fast engine's closed-form flight), with the
guards of :mod:`slipgait.slip.hybrid` as terminal events.  Some 40-60 times slower than the
fast engine per apex-to-apex step (benchmarks/bench_slip.py); takes any
:class:`~slipgait.slip.model.SpringLaw` and any :class:`~slipgait.slip.policies.LegPolicy` with
an ``attack_angle_at``.
"""

from __future__ import annotations

import math

import numpy as np

from slipgait.errors import ConfigError
from slipgait.slip.hybrid import (
    STANCE_GUARDS,
    StanceGuard,
    stance_time_scale,
    touchdown_guard,
    touchdown_polar,
)
from slipgait.slip.model import Slip, polar_to_cartesian
from slipgait.slip.options import SlipToolkitOptions
from slipgait.slip.policies import LegPolicy
from slipgait.slip.results import (
    INTEGRATION_FAILED,
    LEG_ANGLE_OUT_OF_RANGE,
    NO_APEX,
    NO_STANCE,
    NO_TAKEOFF,
    NO_TOUCHDOWN,
    OK,
    Cycle,
    FlightState,
    StanceRecord,
    status_code,
)

__all__ = ["ReferenceEngine"]

#: The status each stance guard's crossing ends the stance with, in STANCE_GUARDS order.
_GUARD_STATUS = tuple(OK if g.name == "takeoff" else status_code(g.name) for g in STANCE_GUARDS)


def _terminal_event(guard: StanceGuard, r0: float):
    """``guard`` as a solve_ivp terminal event with its direction.

    A downward guard that is exactly 0 counts as not yet crossed (as in the fast engine, which
    fires on ``g0 >= 0 > g1``): solve_ivp counts a guard that stays at 0 as crossing at every
    step, and a forward velocity that is exactly 0 (hopping in place) is no reversal.
    """
    value = guard.value

    if guard.direction < 0:

        def event(t, q):
            v = value(q, r0)
            return v if v != 0.0 else 1e-300

    else:

        def event(t, q):
            return value(q, r0)

    event.terminal = True
    event.direction = guard.direction
    return event


class ReferenceEngine:
    """The solve_ivp engine for one (SLIP, leg policy, options).

    Parameters
    ----------
    slip : Slip
        Any spring law.
    policy : LegPolicy or None
        None for a stance alone (:meth:`stance`).
    options : SlipToolkitOptions
    require_gravity : bool
        ConfigError ``gravity`` unless g > 0 (a gait's flight is ballistic).
    """

    name = "reference"

    @staticmethod
    def supports(slip: Slip) -> bool:
        """Every spring law."""
        return True

    def __init__(
        self,
        slip: Slip,
        policy: LegPolicy | None,
        options: SlipToolkitOptions,
        *,
        require_gravity: bool = True,
    ) -> None:
        if require_gravity and slip.gravity <= 0:
            raise ConfigError("gravity", "a running gait needs gravity > 0 (flight is ballistic)")
        self.slip = slip
        self.policy = policy
        scale = stance_time_scale(slip)
        self.rtol, self.atol = options.tolerances("reference")
        self.h_max = float(options.h_max) if options.h_max is not None else scale / 16.0
        self.t_max = (
            float(options.max_stance_time) if options.max_stance_time is not None else 10.0 * scale
        )
        # scipy has no step budget: a stance may take max_stance_time / h_max steps (h_max
        # 1e-9 s: 1e9 steps, days); that many beyond max_steps is refused before any stance
        if self.t_max / self.h_max > options.max_steps:
            raise ConfigError(
                "slip_toolkit.h_max",
                f"{self.h_max:g} s allows up to {self.t_max / self.h_max:.3g} steps per stance "
                f"(max_stance_time {self.t_max:g} s), above slip_toolkit.max_steps = "
                f"{options.max_steps}: a larger h_max, a shorter max_stance_time or more "
                "max_steps",
            )
        self._events = tuple(_terminal_event(g, slip.rest_length) for g in STANCE_GUARDS)

    def stance(self, s0: np.ndarray) -> tuple[int, float, np.ndarray, StanceRecord]:
        """One stance from the polar state s0 to its first event: (status, duration s, final
        polar state, record with the raw ``OdeResult``)."""
        from scipy.integrate import solve_ivp  # here: its import takes ~0.5 s that the fast
        # engine's users need not pay

        st = solve_ivp(
            self.slip.rhs,
            (0.0, self.t_max),
            np.asarray(s0, dtype=float),
            method="DOP853",
            rtol=self.rtol,
            atol=self.atol,
            max_step=self.h_max,
            events=self._events,
        )
        status = INTEGRATION_FAILED if not st.success else NO_TAKEOFF
        if st.status == 1:  # a terminal event: the earliest one ends the stance
            events = zip(st.t_events, _GUARD_STATUS, strict=True)
            fired = [(te[0], code) for te, code in events if len(te)]
            status = min(fired)[1]
        record = StanceRecord(
            st.t.copy(), st.y.T.copy(), 0.0, 0.0, self.name, int(st.t.size - 1), int(st.nfev), st
        )
        return status, float(st.t[-1]), st.y[:, -1].copy(), record

    def cycle(self, y0: float, vx0: float, vy0: float, record: bool = True) -> Cycle:
        """Flight from (y0, vx0, vy0) -> touchdown -> stance -> takeoff.  The stance is always
        recorded (``record`` is for the interface)."""
        from scipy.integrate import solve_ivp  # here: see stance()

        slip, policy = self.slip, self.policy
        g, l0 = slip.gravity, slip.rest_length
        tau_apex = vy0 / g
        s = max(tau_apex, 0.0)

        def alpha(t: float) -> float:
            return policy.attack_angle_at(t - tau_apex, vx0, l0)

        y_s = y0 + vy0 * s - 0.5 * g * s * s
        a_s = alpha(s)
        if not (0.0 < a_s < math.pi):
            return Cycle(LEG_ANGLE_OUT_OF_RANGE, tau_apex, s, a_s, vy0 - g * s)
        if touchdown_guard(y_s, a_s, l0) <= 0.0:
            return Cycle(NO_TOUCHDOWN, tau_apex, s, a_s, vy0 - g * s)

        def flight_rhs(t, q):
            return np.array([q[1], -g])

        def td_event(t, q):
            return touchdown_guard(q[0], alpha(t), l0)

        td_event.terminal = True
        td_event.direction = -1.0

        def ground_event(t, q):
            return q[0]

        ground_event.terminal = True
        ground_event.direction = -1.0
        t_ground = tau_apex + math.sqrt(2.0 * (y0 + 0.5 * vy0 * vy0 / g) / g)
        # integrate from the start of the descent (the foot height rises before the apex)
        fl = solve_ivp(
            flight_rhs,
            (s, t_ground + 1.0),
            np.array([y_s, vy0 - g * s]),
            method="DOP853",
            rtol=self.rtol,
            atol=self.atol,
            events=(td_event, ground_event),
        )
        if len(fl.t_events[0]) == 0:
            return Cycle(LEG_ANGLE_OUT_OF_RANGE, tau_apex, fl.t[-1], a_s, fl.y[1, -1])
        tau_td = float(fl.t_events[0][0])
        vy_td = float(fl.y_events[0][0][1])
        a_td = alpha(tau_td)
        if not (0.0 < a_td < math.pi):
            return Cycle(LEG_ANGLE_OUT_OF_RANGE, tau_apex, tau_td, a_td, vy_td)
        s0 = touchdown_polar(vx0, vy_td, a_td, l0)
        if s0[2] >= 0.0:
            return Cycle(NO_STANCE, tau_apex, tau_td, a_td, vy_td, polar_end=s0)
        status, t_end, s_end, rec = self.stance(s0)
        stance = (rec.t, rec.states, rec.n_steps, rec.nfev, rec.solution)
        return Cycle(status, tau_apex, tau_td, a_td, vy_td, t_end, s_end, stance)

    def apex_step(self, height: float, speed: float) -> tuple[int, float, float]:
        """Apex (height m, speed m/s) -> (status, next apex height m, next speed m/s); the
        numbers of :func:`~slipgait.slip.running.simulate` over one step."""
        start = FlightState.apex(height, speed)  # ConfigError on a height <= 0 or speed < 0
        c = self.cycle(start.y, start.vx, start.vy, record=False)
        if c.status != OK:
            return c.status, math.nan, math.nan
        _, y, vx, vy = polar_to_cartesian(c.polar_end)
        if vy <= 0.0:
            return NO_APEX, math.nan, math.nan
        return OK, float(y + 0.5 * vy * vy / self.slip.gravity), float(vx)

    def apex_batch(
        self, heights: np.ndarray, speeds: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`apex_step` over arrays, in a Python loop."""
        n = heights.size
        status = np.zeros(n, dtype=np.int64)
        y1 = np.full(n, math.nan)
        v1 = np.full(n, math.nan)
        for i in range(n):
            status[i], y1[i], v1[i] = self.apex_step(heights[i], speeds[i])
        return status, y1, v1
