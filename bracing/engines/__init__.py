"""The engines that solve a :class:`bracing.problem.Problem`, and the choice between them.

``native`` is the C++ core on Pinocchio's C++ API (``bracing._native``, built at install when a
C++ compiler is found); ``python`` is the readable numpy reference (:mod:`bracing.engines.python`).
They implement the same equations and agree to the integration tolerance. The default is
``native``; where it is not built, the Python engine runs instead and one warning line says so.
The environment variable ``BRACING_ENGINE`` (``native`` or ``python``) changes the default.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from bracing.errors import InvalidParameter

if TYPE_CHECKING:   # the command line reads ENGINES without loading the model (pinocchio)
    from bracing.problem import Problem, Samples

#: the engines, in order of preference (every ``--engine`` and ``engine=`` takes one of them)
ENGINES = ("native", "python")

#: set in the environment once the fallback warning was printed
_WARNED = "BRACING_NATIVE_WARNED"


def native_available() -> bool:
    """Whether the C++ core was built and loads."""
    try:
        from bracing.engines import native
    except ImportError:
        return False
    return bool(native.available())


def check_engine(name: str) -> str:
    """``name`` when it is one of :data:`ENGINES`; else a one-line error naming ``--engine``."""
    if name not in ENGINES:
        raise InvalidParameter(f"--engine: must be one of {', '.join(ENGINES)}, got {name!r}")
    return name


def resolve(engine: str | None = None) -> str:
    """The engine that will run: ``engine`` (or ``BRACING_ENGINE``, or ``native``), with the
    fallback to ``python`` (and a one-line warning on stderr, once per process) when the native
    core is not built."""
    name = check_engine(engine if engine is not None else
                        os.environ.get("BRACING_ENGINE", "native"))
    if name == "native" and not native_available():
        # once per command: worker processes inherit the mark from the process that warned
        if not os.environ.get(_WARNED):
            sys.stderr.write("bracing: warning: the native core is not built (no C++ compiler "
                             "at install?); using the python engine (same results, slower)\n")
            os.environ[_WARNED] = "1"
        return "python"
    return name


def run(problem: Problem, engine: str | None = None,
        progress: Callable[[float], None] | None = None) -> Samples:
    """Solve ``problem`` with ``engine`` (see :func:`resolve`)."""
    name = resolve(engine)
    if name == "native":
        from bracing.engines import native

        return native.run(problem, progress)
    from bracing.engines import python

    return python.run(problem, progress)
