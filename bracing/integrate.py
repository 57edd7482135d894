"""Our own explicit integrator: Dormand-Prince 5(4) with adaptive steps that land exactly on the
output times (so every sample is a true state, not an interpolation).

The right-hand side may raise any exception to stop the run; the integrator returns what it had
reached. A step size that collapses below ``min_step`` is reported as divergence.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# Dormand-Prince 5(4) tableau
_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_A = tuple(np.array(row) for row in (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
))
_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
_E = _B - np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100,
                    1 / 40])


class StepCollapse(Exception):
    """The adaptive step fell below its minimum: the solution diverges or is too stiff."""


@dataclass
class IntegratorStats:
    """Counters of one integration: accepted and rejected steps, right-hand-side evaluations."""

    steps: int = 0
    rejected: int = 0
    evaluations: int = 0


def dopri5(
    f: Callable[[float, np.ndarray], np.ndarray],
    y0: np.ndarray,
    t_out: np.ndarray,
    rtol: float = 1e-7,
    atol: float | np.ndarray = 1e-9,
    max_step: float = np.inf,
    min_step: float = 1e-10,
    on_sample: Callable[[int, float, np.ndarray], None] | None = None,
    on_step: Callable[[float, np.ndarray], np.ndarray | None] | None = None,
    stats: IntegratorStats | None = None,
) -> None:
    """Integrate dy/dt = f(t, y) from t_out[0] and call ``on_sample(k, t_out[k], y)`` at each output.

    Args:
        f: right-hand side.
        y0: initial state at t_out[0].
        t_out: increasing output times [s].
        rtol, atol: error tolerances (relative, absolute; atol may be per component).
        max_step: largest step [s].
        min_step: smallest step [s] before :class:`StepCollapse`.
        on_sample: called at every output time with the state there.
        on_step: called after each accepted step with (t, y); may return a replacement state
            (an impact), which restarts the FSAL stage.
        stats: counters to fill.
    """
    st = stats if stats is not None else IntegratorStats()
    t = float(t_out[0])
    y = np.array(y0, dtype=float)
    if on_sample is not None:
        on_sample(0, t, y)
    k1 = f(t, y)
    st.evaluations += 1
    span = float(t_out[-1] - t_out[0])
    h = min(max_step, 1e-3 * max(span, 1e-3))
    K = np.empty((7, y.size))
    for idx in range(1, len(t_out)):
        t_end = float(t_out[idx])
        while t < t_end - 1e-14 * max(1.0, abs(t_end)):
            hit = h >= t_end - t
            h_try = t_end - t if hit else h
            K[0] = k1
            for s in range(1, 7):
                ys = y + h_try * (_A[s] @ K[:s])
                K[s] = f(t + _C[s] * h_try, ys)
            st.evaluations += 6
            y_new = ys  # stage 7 point is the 5th-order solution (FSAL)
            err_vec = h_try * (_E @ K)
            scale = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
            err = float(np.sqrt(np.mean((err_vec / scale) ** 2)))
            if not np.isfinite(err):
                err = 1e10
            if err <= 1.0:
                t = t_end if hit else t + h_try
                y = y_new
                k1 = K[6].copy()
                st.steps += 1
                if on_step is not None:
                    replaced = on_step(t, y)
                    if replaced is not None:
                        y = replaced
                        k1 = f(t, y)
                        st.evaluations += 1
                fac = min(5.0, max(0.2, 0.9 * err ** -0.2 if err > 1e-10 else 5.0))
                # a step cut short to land on an output time says little about the free step
                # size: keep that one unless the short step itself asks for less
                h = (h if fac >= 1.0 else min(h, h_try * fac)) if hit else h_try * fac
            else:
                st.rejected += 1
                h = h_try * max(0.2, 0.9 * err ** -0.2)
            h = min(h, max_step)
            if h < min_step:
                raise StepCollapse(f"step size fell to {h:.2e} s at t = {t:.6g} s")
        if on_sample is not None:
            on_sample(idx, t, y)
