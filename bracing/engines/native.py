"""The native engine: the C++17 core on Pinocchio's C++ API (``bracing._native``, built from
``src/`` by CMakeLists.txt when the package is installed; see docs/native.md).

It implements the equations of :mod:`bracing.problem` in one call per run, with the GIL
released: the right-hand side of Eq. 20-22, the controllers of Eq. 23-25 and 31, the estimator and
the online brace placement, a Rosenbrock integrator (RODAS4, an exact Jacobian every step) with
dense output, the energy quadratures and every contact event. It fills every field of
:class:`~bracing.problem.Samples`.

``available()`` is False when the extension was not built (no C++ compiler at install) or cannot
be loaded; ``unavailable_reason()`` says why. The debug entry points (:func:`rhs`,
:func:`jacobian`, :func:`impact`, :func:`ode_test`) serve the tests.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

import numpy as np

from bracing.errors import InvalidParameter
from bracing.problem import Problem, Samples

#: the native core's integrator options (run(..., **options)): ``method`` ("rodas4", the
#: default, "ros4", "ros34pw2" or "ros34pw3"), ``jacobian_age`` (accepted steps a Jacobian of a
#: W-method serves), ``rtol``, ``atol`` (override the problem's), ``control_quadratures`` (the
#: energy integrals enter the error norm, default True), ``interpolate_outputs`` (the samples take
#: v and f_n from their cubic Hermite between the steps: 7 % faster, v and f_n 1e-8 of their scale
#: from the law at the sampled state; default False: an evaluation at each sampled state)
OPTIONS = ("method", "jacobian_age", "rtol", "atol", "control_quadratures",
           "interpolate_outputs")


@functools.cache
def _module() -> tuple[ModuleType | None, str]:
    try:
        import pinocchio  # the extension links the libpinocchio of this pin wheel

        _native = importlib.import_module("bracing._native")
    except ImportError as exc:
        return None, f"the native core is not built or cannot be loaded ({exc})"
    if _native.pinocchio_version != pinocchio.__version__:
        return None, (f"the native core was built against pin {_native.pinocchio_version}, "
                      f"pin {pinocchio.__version__} is installed; reinstall bracing")
    return _native, ""


def available() -> bool:
    """True when the C++ core can be used."""
    return _module()[0] is not None


def unavailable_reason() -> str:
    """Why the C++ core cannot be used ("" when it can)."""
    return _module()[1]


def _native() -> ModuleType:
    mod, reason = _module()
    if mod is None:
        raise InvalidParameter(f"engine 'native': {reason}")
    return mod


def _call(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """A native call; its ValueError (a bad array, a bad field) becomes the project's error."""
    try:
        return fn(*args, **kwargs)
    except ValueError as exc:
        raise InvalidParameter(str(exc)) from None


def run(problem: Problem, progress: Callable[[float], None] | None = None,
        **options: Any) -> Samples:
    """Solve ``problem`` (the :data:`bracing.problem.Engine` interface).

    Args:
        problem: the run.
        progress: called with t [s] a few times per simulated second (from the engine's thread,
            with the GIL held briefly), or None.
        options: integrator options, see :data:`OPTIONS`.
    """
    unknown = set(options) - set(OPTIONS)
    if unknown:
        raise InvalidParameter(f"engine 'native': unknown options {sorted(unknown)}; "
                               f"allowed: {list(OPTIONS)}")
    out = _call(_native().run, problem.to_native(), progress, options)
    return Samples(
        t=out["t"], theta=out["theta"], dtheta=out["dtheta"], i=out["i"], v=out["v"],
        fn=out["fn"], hand=out["hand"], hand_d=out["hand_d"], brace=out["brace"],
        constraint=out["constraint"], energy_in=out["energy_in"], losses=out["losses"],
        payload_kg=out["payload_kg"], payload_est_kg=out["payload_est_kg"],
        brace_target=out["brace_target"], events=list(out["events"]),
        stop_reason=out["stop_reason"], stop_message=out["stop_message"],
        steps=int(out["steps"]), rejected=int(out["rejected"]),
        evaluations=int(out["evaluations"]), jacobians=int(out["jacobians"]),
        engine="native", wall_time_s=float(out["wall_time_s"]))


def state_size(problem: Problem) -> tuple[int, int]:
    """(dynamic states nd, all states ny) of the native state vector (see src/system.hpp)."""
    n = problem.n
    nd = 3 * n + (n + 1 if problem.estimator else 0) + 3 * int(np.count_nonzero(problem.online))
    return nd, nd + n + 4


def rhs(problem: Problem, t: float, y: np.ndarray, contact: Sequence[int],
        control: Sequence[int]) -> dict[str, Any]:
    """One evaluation of dy/dt at (t [s], y) with the brace points ``contact`` in contact and
    ``control`` braced by the controller (no stop checks): f, fn (p,), v, gap, a_min, r_min,
    m_plant, m_hat, hand, hand_d, nd."""
    return dict(_call(_native().rhs, problem.to_native(), float(t),
                      np.ascontiguousarray(y, dtype=float), list(contact), list(control)))


def jacobian(problem: Problem, t: float, y: np.ndarray, contact: Sequence[int],
             control: Sequence[int]) -> dict[str, np.ndarray]:
    """The Jacobian the integrator uses: "fd", (ny, nd) by finite differences in every dynamic
    state, and "current", (ny, n) the analytic columns of the currents that replace the
    finite differences at a step's end."""
    return dict(_call(_native().jacobian, problem.to_native(), float(t),
                      np.ascontiguousarray(y, dtype=float), list(contact), list(control)))


def impact(problem: Problem, t: float, y: np.ndarray, contact: Sequence[int]) -> np.ndarray:
    """The state after the plastic impact over ``contact`` (theta_dot replaced)."""
    return np.asarray(_call(_native().impact, problem.to_native(), float(t),
                            np.ascontiguousarray(y, dtype=float), list(contact)))


def ode_test(A: np.ndarray, u: np.ndarray, w: float, y0: np.ndarray, t_out: np.ndarray, *,
             method: str = "rodas4", jac: str = "exact", jac_scale: float = 1.0,
             rtol: float = 1e-6, atol: float = 1e-8, max_step: float = np.inf,
             jacobian_age: int = 1, control_quadratures: bool = True) -> dict[str, Any]:
    """The integrator alone on y' = A y + u cos(w t) with the quadrature q' = |y|^2 (explicit
    stages): samples (len(t_out), m + 1), the accepted steps' end times ``step_times`` and
    counters. ``jac``: "exact" (A), "scaled" (jac_scale A), "zero" or "fd"; a fixed step h is
    max_step = h with a huge rtol; ``control_quadratures`` False leaves q out of the error
    norm (as the engine's option of that name)."""
    return dict(_call(_native().ode_test, np.ascontiguousarray(A, dtype=float),
                      np.ascontiguousarray(u, dtype=float), float(w),
                      np.ascontiguousarray(y0, dtype=float), np.ascontiguousarray(t_out, float),
                      method, jac, float(jac_scale), float(rtol), float(atol), float(max_step),
                      int(jacobian_age), bool(control_quadratures)))
