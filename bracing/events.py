"""The unilateral brace contact during a run of the Python engine: lift-off, release and
touch-down events (the rules are in :mod:`bracing.problem`; the Python twin of
``src/events.cpp``, whose integration between events is ``advance`` in ``src/simulate.cpp``).

A brace point in contact pushes on its surface with f_n >= 0 (Eq. 1). When f_n would fall below
0 N the point lifts off and the arm moves on with the points still in contact (Eq. 20-22). The
controller keeps bracing a lifted point (Eq. 25 with its constraint row) until it has risen
``lift_off_gap_m`` above its surface and then releases it (the free arm of Eq. 31 for that
point). A lifted point whose gap to its surface falls below 0 touches down with a plastic impact.

:class:`ContactEvents` holds the contact and control sets of one run and integrates it segment
by segment. After an accepted step it evaluates the event functions, locates an event inside the
step (regula falsi, re-integrating the step from its start), switches the sets and re-integrates
the rest of the step, re-recording the output samples in it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from bracing.integrate import IntegratorStats, dopri5
from bracing.problem import EVENT_TOL_S, MIN_STEP_S, TOUCH_GAP_M, step_budget

if TYPE_CHECKING:
    from bracing.closed_loop import ClosedLoop

Points = tuple[int, ...]

#: where the output samples go: ``(k, t [s], y, points in contact, points braced)``
Record = Callable[[int, float, np.ndarray, Points, Points], None]


class LiftOffStop(Exception):
    """``lift_off = "stop"``: a brace point lifted off at ``t_s`` [s]; the run ends there."""

    def __init__(self, message: str, t_s: float) -> None:
        super().__init__(message)
        self.t_s = t_s


class ContactEvents:
    """Contact and control sets of one run, their event functions and the integration.

    ``contact`` are the brace points in contact (their f_n of Eq. 1 acts on the arm), ``control``
    those the controller braces (Eq. 25); ``contact`` lies within ``control``. Without braces
    (the free arm) the sets stay empty and no event is looked for.

    Args:
        loop: the closed loop (its right-hand side, gaps and impacts).
        t_out: the output times [s].
        record: receives every output sample.
        braced: the run starts braced (every point in contact).

    Attributes:
        contact, control: the current sets (sorted tuples of brace indices).
        last_fn: f_n [N] of the last right-hand-side call (after an accepted step: at its end).
        armed: lifted points that have risen above TOUCH_GAP_M since their lift-off.
        events: the contact events so far ({"t_s", "type", "brace"}).
    """

    def __init__(self, loop: ClosedLoop, t_out: np.ndarray, record: Record,
                 braced: bool) -> None:
        pr = loop.problem
        self.loop = loop
        self._t_out = t_out
        self._p = pr.p
        self._tol = (pr.rtol, pr.atol, pr.max_step_s)
        self._stop_at_lift_off = not pr.lift_off_continue
        self._gap_release = pr.lift_off_gap_m
        self._record = record
        self._budget = step_budget(float(t_out[-1]))
        self.braced = braced
        all_points = tuple(range(pr.p)) if braced else ()
        self.contact: Points = all_points
        self.control: Points = all_points
        self.last_fn: np.ndarray = np.zeros(0)
        self.armed: set[int] = set()
        self.events: list[dict[str, Any]] = []
        self._window: tuple[float, np.ndarray] = (0.0, np.zeros(0))

    # ------------------------------------------------------------------ integration
    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        out, self.last_fn, _ = self.loop.derivative(t, y, self.contact, self.control)
        return out

    def on_sample(self, k: int, t: float, y: np.ndarray) -> None:
        self._record(k, t, y, self.contact, self.control)

    def record_start(self, y: np.ndarray) -> None:
        """Record output sample 0 (t = 0)."""
        self.on_sample(0, float(self._t_out[0]), y)

    def _sample_indices(self, ta: float, tb: float) -> list[int]:
        t_out = self._t_out
        return list(range(int(np.searchsorted(t_out, ta, side="right")),
                          int(np.searchsorted(t_out, tb, side="right"))))

    def integrate(self, ta: float, ya: np.ndarray, tb: float,
                  stats: IntegratorStats | None = None) -> np.ndarray:
        """Integrate from (ta [s], ya) to tb [s] with the events; record the samples in
        (ta, tb]; return the state at tb."""
        return self._advance(ta, ya, tb, record=True, events=self.braced, stats=stats)

    def _advance(self, ta: float, ya: np.ndarray, tb: float, record: bool, events: bool,
                 stats: IntegratorStats | None = None) -> np.ndarray:
        if tb <= ta:
            return ya.copy()
        ks = self._sample_indices(ta, tb) if record else []
        times = np.array([ta] + [float(self._t_out[k]) for k in ks] + [tb])
        if len(times) > 2 and times[-2] == tb:
            times = times[:-1]

        def sample(j: int, t: float, y: np.ndarray) -> None:
            if 1 <= j <= len(ks):
                self.on_sample(ks[j - 1], t, y)

        rtol, atol, max_step = self._tol
        if events:
            self._window = (ta, ya.copy())
        return dopri5(self.rhs, ya, times, rtol=rtol, atol=atol, max_step=max_step,
                      min_step=MIN_STEP_S, on_sample=sample if ks else None,
                      on_step=self.on_step if events else None, stats=stats,
                      max_steps=self._budget if stats is not None else None)

    def on_step(self, t: float, y: np.ndarray) -> np.ndarray | None:
        """After an accepted step ending at (t [s], y): handle the events inside it, in turn.

        Returns the state at t re-integrated after the events (an impact changes dtheta), or None
        when the step holds none. Raises :class:`LiftOffStop` at a lift-off with
        ``lift_off = "stop"``.
        """
        p = self._p
        fn_end = self.last_fn                     # f_n at (t, y): the step's last stage
        if len(self.contact) == p and all(f >= 0.0 for f in fn_end.tolist()):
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
                ye = self.loop.impact(te, ye, new)
                for k in down:
                    self.events.append({"t_s": float(te), "type": "touch_down",
                                        "brace": int(k)})
            for k in rel:   # risen lift_off_gap_m: the controller lets the point go
                self.events.append({"t_s": float(te), "type": "released", "brace": int(k)})
            self.contact = new
            self.control = tuple(sorted((set(control) - set(rel)) | set(new)))
            y = self._advance(te, ye, t, record=True, events=False)
            replaced = y
            ta, ya = te, ye
        # arm the touch-down of points that have risen clear of their surface
        for k in range(p):
            if k not in self.contact and k not in self.armed and self.loop.gap(k, y) > TOUCH_GAP_M:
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
        return self.loop.derivative(t, y, self.contact, self.control)[1]

    def touch_value(self, k: int, y: np.ndarray) -> float:
        """Touch-down event function [m] of lifted point k: its gap, or, until it has
        risen above TOUCH_GAP_M since its lift-off, the gap + TOUCH_GAP_M (a hysteresis
        that keeps a point leaving at zero gap from touching down at once)."""
        g = self.loop.gap(k, y)
        return g if k in self.armed else g + TOUCH_GAP_M

    def release_value(self, k: int, y: np.ndarray) -> float:
        """Release event function [m] of a lifted point the controller still braces."""
        return self._gap_release - self.loop.gap(k, y)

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
            ym = self._advance(ta, ya, tm, record=False, events=False)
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
            if hi - lo < EVENT_TOL_S:
                break
        if y_hi is None:
            y_hi = self._advance(ta, ya, hi, record=False, events=False)
        return hi, y_hi
