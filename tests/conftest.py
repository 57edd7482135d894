"""Shared fixtures of the physics cross-checks.

The two 30 s runs of the paper's Fig. 4 (braced and free) take a few seconds each; they are run
once per session and shared by ``test_fig4.py`` and ``test_energy_balance.py``.

The helpers that the test modules share (the independent references, the paper's constants
typed in by hand, the CLI runner, the replay's synthetic folders) are in ``helpers.py``.
"""

from __future__ import annotations

import os

import pytest

# Where the native core is not built, every command would start with the fallback warning; the
# tests of one-line messages read stderr, so the suite takes the warning as given (its own test,
# tests/test_engines.py, clears this).
os.environ.setdefault("BRACING_NATIVE_WARNED", "1")


def _run(name: str):  # type: ignore[no-untyped-def]
    from bracing.scenario import load_scenario
    from bracing.simulation import Simulation

    return Simulation(load_scenario(name)).run()


@pytest.fixture(scope="session")
def braced_run():  # type: ignore[no-untyped-def]
    """The 30 s braced run of Fig. 4 (scenario ``fig4_braced``), once per session."""
    return _run("fig4_braced")


@pytest.fixture(scope="session")
def free_run():  # type: ignore[no-untyped-def]
    """The 30 s free run of Fig. 4 (scenario ``fig4_free``), once per session."""
    return _run("fig4_free")
