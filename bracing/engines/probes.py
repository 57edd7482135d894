"""The native core's debug entry points (``bracing._native.probes``, ``src/probes.cpp``): one
right-hand side of the closed loop, its Jacobian (exact, and by finite differences), the plastic
impact, the rigid-body terms and their derivatives, and the integrator alone on a linear test
ODE. They serve the tests (tests/test_native*.py) and tools/memcheck_native.py; a run goes through
:func:`bracing.engines.native.run` only.

Each takes a :class:`~bracing.problem.Problem` (parsed by the same table as a run) and raises
:class:`~bracing.errors.InvalidParameter` with the core's one-line message on bad input.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from bracing.engines.native import _call, _native
from bracing.problem import Problem


def _probes() -> Any:
    return _native().probes


def state_size(problem: Problem) -> tuple[int, int]:
    """(dynamic states nd, all states ny) of the native state vector (see src/closed_loop.hpp)."""
    n = problem.n
    targets = int(np.count_nonzero(np.logical_or(problem.online, problem.seek)))
    nd = 3 * n + (n + 1 if problem.estimator else 0) + 3 * targets
    return nd, nd + n + 4


def sensor_noise(seed: int, count: int, dt_s: float, t: np.ndarray) -> np.ndarray:
    """The native core's sensor noise n_c(t) (src/sensors.cpp) at the times t [s]: (len(t),
    count)."""
    return np.asarray(_call(_probes().sensor_noise, int(seed), int(count), float(dt_s),
                            np.ascontiguousarray(t, dtype=float)))


def seek_step(offsets: Sequence[float], costs: Sequence[float]) -> float:
    """The native core's search step (src/placement.cpp parabola_step) [m]."""
    return float(_call(_probes().seek_step, [float(o) for o in offsets],
                       [float(c) for c in costs]))


def rhs(problem: Problem, t: float, y: np.ndarray, contact: Sequence[int],
        control: Sequence[int]) -> dict[str, Any]:
    """One evaluation of dy/dt at (t [s], y) with the brace points ``contact`` in contact and
    ``control`` braced by the controller (no stop checks): f, fn (p,), v, gap, a_min, r_min,
    m_plant, m_hat, hand, hand_d, nd."""
    return dict(_call(_probes().rhs, problem.to_native(), float(t),
                      np.ascontiguousarray(y, dtype=float), list(contact), list(control)))


def jacobian(problem: Problem, t: float, y: np.ndarray, contact: Sequence[int],
             control: Sequence[int]) -> dict[str, np.ndarray]:
    """The Jacobian of the finite-difference route (``jacobian="fd"``): "fd", (ny, nd) by finite
    differences in every dynamic state, and "current", (ny, n) the analytic columns of the
    currents that replace the finite differences at a step's end (the exact one is
    :func:`linearize`)."""
    return dict(_call(_probes().jacobian, problem.to_native(), float(t),
                      np.ascontiguousarray(y, dtype=float), list(contact), list(control)))


def linearize(problem: Problem, t: float, y: np.ndarray, contact: Sequence[int],
              control: Sequence[int]) -> dict[str, np.ndarray]:
    """The exact Jacobian the integrator uses (src/linearize.cpp) at (t [s], y): "J" (ny, nd)
    d f/dy over the dynamic states, "ft" (ny,) d f/dt, "Gz" and "dzdt" the same for the outputs
    z = (v (n), f_n of the contact set), with "f" and "z" of that evaluation."""
    return dict(_call(_probes().linearize, problem.to_native(), float(t),
                      np.ascontiguousarray(y, dtype=float), list(contact), list(control)))


def derivative_terms(problem: Problem, q: np.ndarray, dtheta: np.ndarray, ddtheta: np.ndarray,
                     payload_kg: float) -> dict[str, Any]:
    """The core's rigid-body derivatives (src/derivatives.hpp) at Pinocchio's q (nq,), theta_dot
    and theta_ddot (n,) with a point mass ``payload_kg`` at the payload frame: "dtau_dq",
    "dtau_dv" of tau = RNEA(q, theta_dot, theta_ddot) with gravity, "dMa_dq", "dg_dq", the
    payload-0 arm's "CTv" = C_0^T theta_dot with "CTv_dq", "CTv_dv", and for "hand", "payload"
    and each of "brace" the point terms "Jv_dq" = d(J theta_dot)/dq, "Ja_dq" = d(J theta_ddot)/dq,
    "a0_dq" = d(drift)/dq and "JtF_dq" = d(J^T F)/dq for F = (1, 2, 3)."""
    return dict(_call(_probes().derivative_terms, problem.to_native(),
                      np.ascontiguousarray(q, dtype=float),
                      np.ascontiguousarray(dtheta, dtype=float),
                      np.ascontiguousarray(ddtheta, dtype=float), float(payload_kg)))


def impact(problem: Problem, t: float, y: np.ndarray, contact: Sequence[int]) -> np.ndarray:
    """The state after the plastic impact over ``contact`` (theta_dot replaced)."""
    return np.asarray(_call(_probes().impact, problem.to_native(), float(t),
                            np.ascontiguousarray(y, dtype=float), list(contact)))


def body_terms(problem: Problem, q: np.ndarray, dtheta: np.ndarray) -> dict[str, Any]:
    """The core's rigid-body terms at Pinocchio's q (nq,) and theta_dot (n,) [rad/s] for the
    payload-0 arm: M (M + J_m), nle (h + g), g, and r, J, a0 (position [m], linear world
    Jacobian, classical drift [m/s^2]) of the hand, the payload point and each brace point."""
    return dict(_call(_probes().body_terms, problem.to_native(),
                      np.ascontiguousarray(q, dtype=float),
                      np.ascontiguousarray(dtheta, dtype=float)))


def ode_test(A: np.ndarray, u: np.ndarray, w: float, y0: np.ndarray, t_out: np.ndarray, *,
             method: str = "rodas4", jac: str = "exact", jac_scale: float = 1.0,
             rtol: float = 1e-6, atol: float = 1e-8, max_step: float = np.inf,
             jacobian_age: int = 1, control_quadratures: bool = True) -> dict[str, Any]:
    """The integrator alone on y' = A y + u cos(w t) with the quadrature q' = |y|^2 (explicit
    stages): samples (len(t_out), m + 1), the accepted steps' end times ``step_times`` and
    counters. ``jac``: "exact" (A), "scaled" (jac_scale A), "zero" or "fd"; a fixed step h is
    max_step = h with a huge rtol; ``control_quadratures`` False leaves q out of the error
    norm (as the engine's option of that name)."""
    return dict(_call(_probes().ode_test, np.ascontiguousarray(A, dtype=float),
                      np.ascontiguousarray(u, dtype=float), float(w),
                      np.ascontiguousarray(y0, dtype=float), np.ascontiguousarray(t_out, float),
                      method, jac, float(jac_scale), float(rtol), float(atol), float(max_step),
                      int(jacobian_age), bool(control_quadratures)))
