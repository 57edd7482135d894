"""The native core's integrator alone, on problems with known solutions (no robot).

``bracing.engines.probes.ode_test`` runs the C++ Rosenbrock integrator on
y' = A y + u cos(w t) with the explicit quadrature q' = |y|^2, the shape of the simulation's
state (stiff dynamic states with a Jacobian, energy integrals without). The exact solution comes
from the matrix exponential of the augmented linear system, the exact quadrature from scipy's
adaptive Gauss-Kronrod on it: both independent of the integrator.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.linalg import expm

from bracing.engines import native, probes

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())


def _exact(A: np.ndarray, u: np.ndarray, w: float, y0: np.ndarray, t: float) -> np.ndarray:
    """y(t) of y' = A y + u cos(w t) by the exponential of (y, cos w t, sin w t)."""
    m = len(y0)
    Z = np.zeros((m + 2, m + 2))
    Z[:m, :m] = A
    Z[:m, m] = u
    Z[m, m + 1] = -w       # d/dt cos = -w sin
    Z[m + 1, m] = w        # d/dt sin = w cos
    return (expm(Z * t) @ np.r_[y0, 1.0, 0.0])[:m]


def _exact_q(A: np.ndarray, u: np.ndarray, w: float, y0: np.ndarray, t: float) -> float:
    return quad(lambda s: float(np.sum(_exact(A, u, w, y0, s) ** 2)), 0.0, t, epsabs=1e-13,
                epsrel=1e-13, limit=200)[0]


# a damped oscillator with forcing: smooth, non-stiff
A_SMOOTH = np.array([[-0.5, 2.0], [-2.0, -0.3]])
U_SMOOTH = np.array([1.0, 0.5])


def _fixed_step_errors(method: str, jac: str, steps: list[float], T: float = 2.0
                       ) -> np.ndarray:
    y0 = np.array([1.0, 0.0])
    y_ex = _exact(A_SMOOTH, U_SMOOTH, 1.3, y0, T)
    q_ex = _exact_q(A_SMOOTH, U_SMOOTH, 1.3, y0, T)
    errs = []
    for h in steps:   # a fixed step: max_step = h, a tolerance that accepts every step
        out = probes.ode_test(A_SMOOTH, U_SMOOTH, 1.3, y0, np.array([0.0, T]), method=method,
                              jac=jac, jac_scale=0.5, rtol=1e10, atol=1e10, max_step=h)
        assert out["steps"] == round(T / h) and out["rejected"] == 0
        y = out["y"][-1]
        errs.append((np.abs(y[:2] - y_ex).max(), abs(y[2] - q_ex)))
    return np.array(errs)


@pytest.mark.parametrize(("method", "jac", "order"), [
    ("rodas4", "exact", 4),       # the engine's method, with the exact Jacobian
    ("rodas4", "fd", 4),          # ... and with the finite-difference one the engine uses
    ("ros4", "exact", 4),
    ("ros34pw2", "exact", 3),
    ("ros34pw2", "scaled", 3),    # a W-method: order 3 with any Jacobian (here 0.5 A)
    ("ros34pw2", "zero", 3),
])
def test_order_of_convergence(method: str, jac: str, order: int) -> None:
    errs = _fixed_step_errors(method, jac, [0.1, 0.05, 0.025, 0.0125])
    observed = np.log2(errs[:-1] / errs[1:])       # (3, 2): state, quadrature
    print(f"\n{method}/{jac}: observed orders y {observed[:, 0]}, q {observed[:, 1]}")
    assert np.all(np.abs(observed[-2:] - order) < 0.3)


def test_rodas4_needs_its_exact_jacobian() -> None:
    """RODAS4 is a Rosenbrock method, not a W-method: with a wrong Jacobian (0.5 A) it falls to
    order 1, which is why the engine evaluates the Jacobian at every step."""
    errs = _fixed_step_errors("rodas4", "scaled", [0.05, 0.025, 0.0125])
    observed = np.log2(errs[:-1, 0] / errs[1:, 0])
    assert np.all(observed < 1.6)


def test_stiff_linear_problem_is_solved_with_few_steps() -> None:
    """A stiff real mode of -2000 1/s next to a slow oscillation: explicit DP5 would need
    h < 3.3 / 2000 s (> 6000 steps over 4 s); the L-stable method takes steps set by accuracy and
    stays accurate, dense output included."""
    V = np.array([[1.0, 0.3, 0.0], [0.2, 1.0, 0.4], [0.0, -0.5, 1.0]])
    A = V @ np.array([[-2000.0, 0.0, 0.0], [0.0, -0.2, 3.0], [0.0, -3.0, -0.2]]) @ np.linalg.inv(V)
    u = np.array([0.0, 1.0, -1.0])
    y0 = np.array([1.0, -1.0, 0.5])
    T = 4.0
    t_out = np.linspace(0.0, T, 81)
    out = probes.ode_test(A, u, 2.0, y0, t_out, method="rodas4", jac="fd", rtol=1e-7,
                          atol=1e-9)
    exact = np.array([_exact(A, u, 2.0, y0, t) for t in t_out])
    err = np.abs(out["y"][:, :3] - exact).max()
    print(f"\nstiff: {out['steps']} steps, {out['rejected']} rejected, max error {err:.2e}")
    assert out["steps"] < 400
    assert err < 2e-5 * np.abs(exact).max()
    assert abs(out["y"][-1, 3] - _exact_q(A, u, 2.0, y0, T)) < 1e-6 * out["y"][-1, 3]
