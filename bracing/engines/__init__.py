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

#: The most joints (degrees of freedom) a run may have: the bound on the work of one run by its
#: size (docs/assumptions.md, row 41). One integration step evaluates the dynamics about 2n + 6
#: times (a forward-difference Jacobian), each with O(n^3) factorisations, so the work of a step
#: grows as n^3 to n^4: the native core measured 0.3 ms per step at 8 joints, 24 ms at 64,
#: 0.15 s at 96, 0.75 s at 128 and over a second at 200 (a 0.2 s run of a 200-joint chain took
#: 3 min 20 s of CPU), planar chains on the 2-core machine. A 30 s run (1500-2500 steps) of 64
#: joints takes about a minute; of 128 joints, half an hour; of 200, hours. The step budget
#: (MAX_STEPS_PER_S) bounds the steps, not their size, so it cannot answer in seconds there.
MAX_JOINTS = 64


def check_joint_count(n: int, robot: str) -> None:
    """Refuse a run of more than :data:`MAX_JOINTS` joints at once, in one line.

    Args:
        n: joints of the arm (after ``locked_joints``) [-].
        robot: how the message names the arm.

    Raises:
        InvalidParameter: naming the robot, its joints, the bound and what to do.
    """
    if n > MAX_JOINTS:
        raise InvalidParameter(
            f"robot: {robot} has {n} joints; a run takes at most {MAX_JOINTS} (the work of an "
            f"integration step grows as n^3 to n^4: about 24 ms at 64 joints, 0.75 s at 128, "
            f"and a 30 s run takes some 2000 steps); lock joints with locked_joints or use a "
            f"smaller model")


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
    """Solve ``problem`` with ``engine`` (see :func:`resolve`).

    Raises:
        InvalidParameter: an unknown engine, or more than :data:`MAX_JOINTS` joints.
    """
    check_joint_count(problem.n, "the problem")
    name = resolve(engine)
    if name == "native":
        from bracing.engines import native

        return native.run(problem, progress)
    from bracing.engines import python

    return python.run(problem, progress)
