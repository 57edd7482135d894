"""Our own explicit integrator: Dormand-Prince 5(4) with adaptive steps and its 4th-order dense
output (Hairer, Norsett, Wanner, Solving ODEs I, Sec. II.6) at the output times, so the output
grid does not constrain the step size. It is the Python engine's integrator; ``src/integrate.cpp``
is the C++ core's, another method on purpose (RODAS4, a linearly implicit Rosenbrock method with
an exact Jacobian, see docs/native.md), so the two engines share no arithmetic.

The right-hand side may raise any exception to stop the run; the integrator returns what it had
reached. A step size that collapses below ``min_step`` is reported as divergence.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from bracing.problem import IntegratorStats

# Dormand-Prince 5(4) tableau
_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_A = np.zeros((7, 7))
for _s, _row in enumerate((
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)):
    _A[_s, : len(_row)] = _row
_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0])
#: dense-output coefficients of Dormand-Prince 5(4) (Hairer's CONTD5)
_D = np.array([-12715105075 / 11282082432, 0.0, 87487479700 / 32700410799,
               -10690763975 / 1880347072, 701980252875 / 199316789632,
               -1453857185 / 822651844, 69997945 / 29380423])
#: 5th minus embedded 4th order weights: the local error estimate
_E = _B - np.array([5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100,
                    1 / 40])
#: the rows of _A up to the diagonal, contiguous (a stage's increment is one product with them)
_A_ROWS = tuple(np.ascontiguousarray(_A[_s, :_s]) for _s in range(7))


class StepCollapse(Exception):
    """The adaptive step fell below its minimum: the solution diverges or is too stiff."""


__all__ = ["IntegratorStats", "StepCollapse", "dopri5"]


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
    max_steps: int | None = None,
) -> np.ndarray:
    """Integrate dy/dt = f(t, y) from t_out[0] to t_out[-1].

    Args:
        f: right-hand side.
        y0: initial state at t_out[0].
        t_out: increasing output times [s]; ``on_sample(k, t_out[k], y)`` is called at each.
        rtol, atol: error tolerances (relative, absolute; atol may be per component).
        max_step: largest step [s].
        min_step: smallest step [s] before :class:`StepCollapse`.
        on_sample: called at every output time with the state there (dense output).
        on_step: called after each accepted step with (t, y); may return a replacement state
            (an impact), which restarts the FSAL stage.
        stats: counters to fill.
        max_steps: raise :class:`StepCollapse` once ``stats`` counts more steps (accepted +
            rejected) than this.

    Returns:
        The state at t_out[-1] (after any replacement by ``on_step``).
    """
    st = stats if stats is not None else IntegratorStats()
    t = float(t_out[0])
    t_final = float(t_out[-1])
    y = np.array(y0, dtype=float)
    if on_sample is not None:
        on_sample(0, t, y)
    if t_final <= t:
        return y
    K = np.empty((7, y.size))                     # the stages' rates
    K[0] = f(t, y)
    st.evaluations += 1
    heads = [K[:s] for s in range(7)]             # the stages before stage s (views of K)
    rows, nodes = _A_ROWS, _C
    h = min(max_step, 1e-3 * max(t_final - t, 1e-3))
    atol_v = np.broadcast_to(np.asarray(atol, dtype=float), y.shape)
    times = [float(x) for x in t_out]
    count = len(times)
    nxt = 1                                       # next output index
    eps = 1e-12 * max(1.0, abs(t_final))
    abs_y = np.abs(y)
    while t < t_final - eps:
        last = h >= t_final - t - eps
        h_try = t_final - t if last else h
        for s in range(1, 7):
            y_stage = y + h_try * rows[s].dot(heads[s])
            K[s] = f(t + nodes[s] * h_try, y_stage)
        st.evaluations += 6
        y_new = y_stage                           # the stage-7 point is the 5th-order solution
        abs_new = np.abs(y_new)
        scale = atol_v + rtol * np.maximum(abs_y, abs_new)
        z = h_try * _E.dot(K) / scale
        err = math.sqrt(float((z * z).sum()) / z.size)          # the RMS norm (np.mean's sum)
        if not math.isfinite(err):
            err = 1e10
        if err <= 1.0:
            t_new = t_final if last else t + h_try
            # dense output on (t, t_new]
            if on_sample is not None and nxt < count and times[nxt] <= t_new + eps:
                ydiff = y_new - y
                bspl = h_try * K[0] - ydiff
                r4 = ydiff - h_try * K[6] - bspl
                r5 = h_try * _D.dot(K)
                while nxt < count and times[nxt] <= t_new + eps:
                    th = (times[nxt] - t) / h_try
                    th1 = 1.0 - th
                    on_sample(nxt, times[nxt],
                              y + th * (ydiff + th1 * (bspl + th * (r4 + th1 * r5))))
                    nxt += 1
            t, y, abs_y = t_new, y_new, abs_new
            K[0] = K[6]                           # first same as last
            st.steps += 1
            if on_step is not None:
                replaced = on_step(t, y)
                if replaced is not None:
                    y = replaced
                    abs_y = np.abs(y)
                    K[0] = f(t, y)
                    st.evaluations += 1
            fac = min(5.0, max(0.2, 0.9 * err ** -0.2 if err > 1e-10 else 5.0))
            h = h_try * fac
        else:
            st.rejected += 1
            h = h_try * max(0.2, 0.9 * err ** -0.2)
        h = min(h, max_step)
        if h < min_step:
            raise StepCollapse(f"step size fell to {h:.2e} s at t = {t:.6g} s")
        if max_steps is not None and st.steps + st.rejected > max_steps:
            raise StepCollapse(f"more than {max_steps} steps by t = {t:.6g} s (the inputs make "
                               "the run too stiff)")
    return y
