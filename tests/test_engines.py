"""The choice of engine (bracing.engines): the names, the BRACING_ENGINE default and the fallback
to the Python engine, with its one warning line, where the native core is not built.

tests/conftest.py marks the warning as given for the rest of the suite (the tests of one-line
messages read stderr); the tests here clear that mark.
"""

from __future__ import annotations

import os

import pytest

from bracing import engines
from bracing.errors import InvalidParameter

WARNED = "BRACING_NATIVE_WARNED"


def test_the_fallback_warns_once_per_process_and_runs_python(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(engines, "native_available", lambda: False)
    monkeypatch.delenv(WARNED, raising=False)
    monkeypatch.delenv("BRACING_ENGINE", raising=False)
    assert engines.resolve("native") == "python"
    assert engines.resolve(None) == "python"            # the default is native: falls back too
    assert engines.resolve("python") == "python"
    err = capsys.readouterr().err
    assert err.splitlines() == ["bracing: warning: the native core is not built (no C++ "
                                "compiler at install?); using the python engine (same results, "
                                "slower)"]
    assert os.environ[WARNED] == "1"                    # worker processes inherit the mark


def test_the_environment_picks_the_default_and_a_bad_name_is_one_line(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("BRACING_ENGINE", "python")
    assert engines.resolve(None) == "python"
    monkeypatch.setenv("BRACING_ENGINE", "numba")
    with pytest.raises(InvalidParameter, match=r"^--engine: must be one of native, python, "
                                               r"got 'numba'$"):
        engines.resolve(None)
    if engines.native_available():
        assert engines.resolve("native") == "native"
