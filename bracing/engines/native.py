"""The native engine: the C++17 core on Pinocchio's C++ API (``bracing._native``, built from
``src/`` by CMakeLists.txt when the package is installed; see docs/native.md).

It implements the equations of :mod:`bracing.problem` in one call per run, with the GIL
released: the right-hand side of Eq. 20-22, the controllers of Eq. 23-25 and 31, the estimator and
the online brace placement, a Rosenbrock integrator (RODAS4, an exact Jacobian every step) with
dense output, the energy quadratures and every contact event. It fills every field of
:class:`~bracing.problem.Samples`.

``available()`` is False when the extension was not built (no C++ compiler at install) or cannot
be loaded; ``unavailable_reason()`` says why. This module is the Python side of the binding
``src/module.cpp``: :func:`run` and :func:`problem_fields` (the binding's table of the
:class:`~bracing.problem.Problem` fields). The debug entry points that serve the tests are in
:mod:`bracing.engines.probes`.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from types import ModuleType
from typing import Any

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
        plans=[dict(p) for p in out["plans"]],
        stop_reason=out["stop_reason"], stop_message=out["stop_message"],
        steps=int(out["steps"]), rejected=int(out["rejected"]),
        evaluations=int(out["evaluations"]), jacobians=int(out["jacobians"]),
        engine="native", wall_time_s=float(out["wall_time_s"]))


def problem_fields() -> list[tuple[str, tuple[str, ...]]]:
    """The fields the core's binding reads from :meth:`Problem.to_native`, in its order, each
    with its shape rule (() for a scalar; "n", "p", "k", "m", "N" the sizes of the module
    docstring of :mod:`bracing.problem`, "3" a fixed size): the table of src/module.cpp."""
    return [(name, tuple(shape)) for name, shape in _native().problem_fields()]
