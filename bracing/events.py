"""The unilateral brace contact during a run: lift-off, release and touch-down events.

A brace point in contact pushes on its surface with f_n >= 0 (Eq. 1). When f_n would fall below
0 N the point lifts off and the arm moves on with the points still in contact (Eq. 20-22). The
controller keeps bracing a lifted point (Eq. 25 with its constraint row) until it has risen
``lift_off_gap_m`` above its surface and then releases it (the free arm of Eq. 31 for that
point). A lifted point whose gap to its surface falls below 0 touches down with a plastic impact.

:class:`ContactEvents` holds the contact and control sets of one run and gives the integrator its
right-hand side, its sampling hook and its step hook. After an accepted step it evaluates the
event functions, locates an event inside the step (regula falsi, re-integrating the step from
its start), switches the sets and re-integrates the rest of the step, re-recording the output
samples in it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from bracing.integrate import dopri5

if TYPE_CHECKING:
    from bracing.simulate import Simulation

#: a lifted brace point must rise this far [m] above its surface before a zero gap counts as a
#: touch-down; until then it touches down at this depth (1 nm, far below the 1e-6 m residuals
#: the tests accept)
TOUCH_GAP_M = 1e-9

#: the fused right-hand side of one contact set, ``(t, q, dq, i, out) -> (f_n [N], v [V])``
#: (:meth:`Simulation.rates_function`)
Rates = Callable[[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
                 tuple[np.ndarray, np.ndarray]]

#: where the output samples go: ``(k, t [s], y, points in contact, f_n [N], v [V])``
Record = Callable[[int, float, np.ndarray, tuple[int, ...], np.ndarray, np.ndarray], None]


class LiftOffStop(Exception):
    """``lift_off = "stop"``: a brace point lifted off at ``t_s`` [s]; the run ends there."""

    def __init__(self, message: str, t_s: float) -> None:
        super().__init__(message)
        self.t_s = t_s


class ContactEvents:
    """Contact and control sets of one run, their event functions and the integrator hooks.

    The state y integrated is (q [rad], dq [rad/s], i [A], running energy integrals [J]), see
    :mod:`bracing.simulate`. ``contact`` are the brace points in contact (their f_n of Eq. 1 acts
    on the arm), ``control`` those the controller braces (Eq. 25); ``contact`` lies within
    ``control``. Without braces (the free arm) the sets stay empty and :meth:`on_step` is not
    needed.

    Args:
        sim: the simulation (its rates functions, robot, surfaces and impact).
        t_out: the output times [s].
        y0: the initial state.
        record: receives every output sample with the contact set, f_n [N] and v [V] there.

    Attributes:
        contact, control: the current sets (sorted tuples of brace indices).
        rates: the fused right-hand side of the current sets.
        rhs: ``rhs(t, y) -> dy/dt`` for :func:`dopri5`; it keeps the f_n [N] of its last call
            in ``last_fn`` (after an accepted step: the step's last stage, at its end).
        armed: lifted points that have risen above TOUCH_GAP_M since their lift-off.
        events: the contact events so far ({"t_s", "type", "brace"}).
    """

    def __init__(self, sim: Simulation, t_out: np.ndarray, y0: np.ndarray,
                 record: Record) -> None:
        sc = sim.scenario
        self._sim = sim
        self._t_out = t_out
        self._n, self._p = sim.robot.n, sim.robot.p
        self._numerics = sc.numerics
        self._lift_off_gap_m = sc.lift_off_gap_m
        self._stop_at_lift_off = sc.lift_off == "stop"
        self._record = record
        self._scratch = np.empty_like(y0)
        all_points = tuple(range(self._p)) if sim.braced else ()
        self.contact: tuple[int, ...] = all_points
        self.control: tuple[int, ...] = all_points
        self.rates: Rates = sim.rates_function(all_points)
        self.last_fn: np.ndarray = np.zeros(0)
        self.armed: set[int] = set()
        self.events: list[dict[str, Any]] = []
        self._window: tuple[float, np.ndarray] = (0.0, y0.copy())  # last accepted step start
        self.rhs = self._make_rhs()

    def set_mode(self, contact: tuple[int, ...], control: tuple[int, ...]) -> None:
        """Switch to the points ``contact`` in contact and ``control`` braced by the controller."""
        self.contact, self.control = contact, control
        self.rates = self._sim.rates_function(contact, control)

    # ------------------------------------------------------------------ integrator hooks
    def _make_rhs(self) -> Callable[[float, np.ndarray], np.ndarray]:
        """The right-hand side: one call of the current fused rates, nothing more (hot path)."""
        n, nq = self._n, 3 * self._n
        state = self

        def rhs(t: float, y: np.ndarray) -> np.ndarray:
            out = np.empty(y.shape)
            state.last_fn = state.rates(t, y[:n], y[n:2 * n], y[2 * n:nq], out)[0]
            return out

        return rhs

    def on_sample(self, k: int, t: float, y: np.ndarray) -> None:
        """Output sample k at t [s]: f_n [N] and v [V] of the current sets, then record it."""
        n = self._n
        fn, v = self.rates(t, y[:n], y[n:2 * n], y[2 * n:3 * n], self._scratch)
        self._record(k, t, y, self.contact, fn, v)

    def on_step(self, t: float, y: np.ndarray) -> np.ndarray | None:
        """After an accepted step ending at (t [s], y): handle the events inside it, in turn
        (the step hook of a braced run; a free arm has no contact events).

        Returns the state at t re-integrated after the events (an impact changes dq), or None
        when the step holds none. Raises :class:`LiftOffStop` at a lift-off with
        ``lift_off = "stop"``.
        """
        n, p = self._n, self._p
        fn_end = self.last_fn                     # f_n at (t, y): the step's last stage
        if len(self.contact) == p and fn_end.min() >= 0.0:
            self._window = (t, y)
            return None                           # the usual case: every point stays down
        ta, ya = self._window
        replaced = None
        for it in range(16):                      # the events inside this step, in turn
            if not any(self.events_at(t, y, None if it else fn_end)):
                break
            contact, control = self.contact, self.control
            te, ye = self.locate(ta, ya, t, self.event_value(t, y))
            up, down, rel = self.events_at(te, ye, tol_n=1e-9, tol_m=1e-12)
            if not (up or down or rel):           # numerical corner: take the end's events
                up, down, rel = self.events_at(t, y, None if it else fn_end)
            for k in up:
                self.events.append({"t_s": float(te), "type": "lift_off", "brace": int(k)})
            if up and self._stop_at_lift_off:
                raise LiftOffStop(f"lift-off: brace {up} force went below 0 N at "
                                  f"t = {te:.6f} s", float(te))
            new = tuple(k for k in contact if k not in up)
            self.armed.difference_update(up)
            if down:
                self.armed.difference_update(down)
                new = tuple(sorted(new + tuple(down)))
                ye = ye.copy()
                ye[n:2 * n] = self._sim._impact(ye[:n], ye[n:2 * n], list(new))
                for k in down:
                    self.events.append({"t_s": float(te), "type": "touch_down",
                                        "brace": int(k)})
            for k in rel:   # risen lift_off_gap_m: the controller lets the point go
                self.events.append({"t_s": float(te), "type": "released", "brace": int(k)})
            self.set_mode(new, tuple(sorted((set(control) - set(rel)) | set(new))))
            y = self.advance(te, ye, t, record=True)
            replaced = y
            ta, ya = te, ye
        # arm the touch-down of points that have risen clear of their surface
        for k in range(p):
            if k not in self.contact and k not in self.armed and self.gap(k, y) > TOUCH_GAP_M:
                self.armed.add(k)
        self._window = (t, y)
        if replaced is not None:
            self.last_fn = self.force(t, y)
        return replaced

    # ------------------------------------------------------------------- event functions
    def force(self, t: float, y: np.ndarray) -> np.ndarray:
        """f_n [N] (Eq. 1) of the points in contact at (t [s], y)."""
        if not self.contact:
            return np.zeros(0)
        n = self._n
        return self._sim.rates(self.contact, t, y[:n], y[n:2 * n], y[2 * n:3 * n],
                               self._scratch, self.control)[0]

    def gap(self, k: int, y: np.ndarray) -> float:
        """Distance [m] of brace point k above its surface, C / |n| of Eq. 2."""
        sim = self._sim
        r = sim.robot.frame_position(y[:self._n], sim.robot.brace_fids[k])
        return sim.surfaces[k].residual(r) / float(np.linalg.norm(sim.surfaces[k].n))

    def touch_value(self, k: int, y: np.ndarray) -> float:
        """Touch-down event function [m] of lifted point k: its gap, or, until it has
        risen above TOUCH_GAP_M since its lift-off, the gap + TOUCH_GAP_M (a hysteresis
        that keeps a point leaving at zero gap from touching down at once)."""
        g = self.gap(k, y)
        return g if k in self.armed else g + TOUCH_GAP_M

    def release_value(self, k: int, y: np.ndarray) -> float:
        """Release event function [m] of a lifted point the controller still braces."""
        return self._lift_off_gap_m - self.gap(k, y)

    def event_value(self, t: float, y: np.ndarray) -> float:
        """min over the points of f_n [N] (in contact), of the touch-down function [m]
        (lifted) and of the release function [m] (lifted, still braced by the controller):
        an event happens where it crosses 0 from above."""
        contact = self.contact
        vals = [float(np.min(self.force(t, y)))] if contact else []
        vals += [self.touch_value(k, y) for k in range(self._p) if k not in contact]
        vals += [self.release_value(k, y) for k in self.control if k not in contact]
        return min(vals) if vals else np.inf

    def events_at(self, t: float, y: np.ndarray, fn: np.ndarray | None = None,
                  tol_n: float = 0.0, tol_m: float = 0.0
                  ) -> tuple[list[int], list[int], list[int]]:
        """(lift-offs, touch-downs, releases) at (t [s], y) whose event function is below the
        tolerance (``tol_n`` [N] on f_n, ``tol_m`` [m] on the gaps); ``fn`` is f_n if known."""
        contact, control = self.contact, self.control
        if fn is None:
            fn = self.force(t, y)
        up = [contact[j] for j in range(len(contact)) if fn[j] < tol_n]
        down = [k for k in range(self._p) if k not in contact and self.touch_value(k, y) < tol_m]
        rel = [k for k in control if k not in contact and k not in down
               and self.release_value(k, y) < tol_m]
        return up, down, rel

    # ------------------------------------------------------------ location, re-integration
    def advance(self, ta: float, ya: np.ndarray, tb: float, record: bool) -> np.ndarray:
        """Integrate with the current sets from (ta [s], ya) to tb [s] and return the state
        there; with ``record``, re-record the output samples in (ta, tb]."""
        if tb <= ta:
            return ya.copy()
        t_out, num = self._t_out, self._numerics
        ks = (list(range(int(np.searchsorted(t_out, ta, side="right")),
                         int(np.searchsorted(t_out, tb, side="right")))) if record else [])
        times = np.array([ta] + [float(t_out[k]) for k in ks] + [tb])
        if len(times) > 2 and times[-2] == tb:
            times = times[:-1]
        end = [ya]

        def sample(j: int, t: float, y: np.ndarray) -> None:
            if 1 <= j <= len(ks):
                self.on_sample(ks[j - 1], t, y)
            if j == len(times) - 1:
                end[0] = y.copy()

        dopri5(self.rhs, ya, times, rtol=num.rtol, atol=num.atol, max_step=num.max_step_s,
               on_sample=sample, stats=None)
        return end[0]

    def locate(self, ta: float, ya: np.ndarray, tb: float, gb: float
               ) -> tuple[float, np.ndarray]:
        """Event time in (ta, tb] [s] by the Illinois variant of regula falsi, and the state
        there; ``gb`` is :meth:`event_value` at tb."""
        ga = self.event_value(ta, ya)
        if not ga > 0.0:
            return ta, ya.copy()
        lo, hi, glo, ghi = ta, tb, ga, gb
        y_hi = None
        side = 0
        for _ in range(60):
            tm = hi - ghi * (hi - lo) / (ghi - glo) if ghi != glo else 0.5 * (lo + hi)
            if not lo < tm < hi:
                tm = 0.5 * (lo + hi)
            ym = self.advance(ta, ya, tm, record=False)
            gm = self.event_value(tm, ym)
            if gm > 0.0:
                lo, glo = tm, gm
                if side == -1:
                    ghi *= 0.5
                side = -1
            else:
                hi, ghi, y_hi = tm, gm, ym
                if side == 1:
                    glo *= 0.5
                side = 1
            if hi - lo < 1e-9:
                break
        if y_hi is None:
            y_hi = self.advance(ta, ya, hi, record=False)
        return hi, y_hi
