"""The native engine: the C++17 core on Pinocchio's C++ API (``bracing._native``, built from
``src/`` by CMakeLists.txt when the package is installed; see docs/native.md).

It implements the equations of :mod:`bracing.problem` in one call per run, with the GIL
released: the right-hand side of Eq. 20-22, the controllers of Eq. 23-25 and 31, the estimator and
the online brace placement, a Rosenbrock integrator (RODAS4 with the exact Jacobian of the closed
loop every step, from its own derivatives: src/linearize.cpp) with dense output, the energy
quadratures and every contact event. It fills every field of :class:`~bracing.problem.Samples`.
:func:`run_many` runs many problems in one call on a pool of threads.

``available()`` is False when the extension was not built (no C++ compiler at install) or cannot
be loaded; ``unavailable_reason()`` says why. This module is the Python side of the binding
``src/module.cpp``: :func:`run`, :func:`run_many` and :func:`problem_fields` (the binding's table
of the :class:`~bracing.problem.Problem` fields). The debug entry points that serve the tests are in
:mod:`bracing.engines.probes`.
"""

from __future__ import annotations

import functools
import importlib
import os
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

from bracing.errors import InvalidParameter
from bracing.problem import Problem, Samples

#: the native core's integrator options (run(..., **options)): ``method`` ("rodas4", the
#: default, "ros4", "ros34pw2" or "ros34pw3"), ``jacobian_age`` (accepted steps a Jacobian of a
#: W-method serves), ``rtol``, ``atol`` (override the problem's), ``control_quadratures`` (the
#: energy integrals enter the error norm, default True), ``interpolate_outputs`` (the samples take
#: v and f_n from their cubic Hermite between the steps: 7 % faster, v and f_n 1e-8 of their scale
#: from the law at the sampled state; default False: an evaluation at each sampled state),
#: ``jacobian`` ("analytic", the default: exact, from the closed loop's own derivatives; "fd": by
#: finite differences, the route before, for comparison)
OPTIONS = ("method", "jacobian_age", "rtol", "atol", "control_quadratures",
           "interpolate_outputs", "jacobian")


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
    _check_options(options)
    return _samples(_call(_native().run, problem.to_native(), progress, options))


def _check_options(options: dict[str, Any]) -> None:
    unknown = set(options) - set(OPTIONS)
    if unknown:
        raise InvalidParameter(f"engine 'native': unknown options {sorted(unknown)}; "
                               f"allowed: {list(OPTIONS)}")


def _samples(out: dict[str, Any]) -> Samples:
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


def run_many(problems: Sequence[Problem], threads: int | None = None,
             done: Callable[[int], None] | None = None, **options: Any) -> list[Samples]:
    """Solve many problems in one native call on a pool of threads, the GIL released: each run
    has its own closed loop and Pinocchio Data, the runs of one robot share its model, parsed once
    (the same results as :func:`run` one after the other, bit for bit).

    Args:
        problems: the runs; each is read before any starts (a bad one fails the call).
        threads: the pool's size, >= 1 (None: the number of CPUs).
        done: called with the number of finished runs, from the calling thread, as they finish.
        options: integrator options for every run, see :data:`OPTIONS`.

    Returns:
        The Samples, in the order of ``problems``.

    Raises:
        InvalidParameter: a bad problem or option, or a run that failed (the first one).
        KeyboardInterrupt: Ctrl-C (the runs under way finish, no new one starts).
    """
    _check_options(options)
    n = threads if threads is not None else (os.cpu_count() or 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidParameter(f"threads: expected an integer >= 1, got {threads!r}")
    dicts = [p.to_native() for p in problems]
    return [_samples(out) for out in _call(_native().run_many, dicts, n, options, done)]


def problem_fields() -> list[tuple[str, tuple[str, ...]]]:
    """The fields the core's binding reads from :meth:`Problem.to_native`, in its order, each
    with its shape rule (() for a scalar; "n", "p", "k", "m", "N" the sizes of the module
    docstring of :mod:`bracing.problem`, "3" a fixed size): the table of src/module.cpp."""
    return [(name, tuple(shape)) for name, shape in _native().problem_fields()]
