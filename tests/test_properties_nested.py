"""Property tests of nested scenario values (issue 14, item 8 and "Done when").

Hypothesis draws values nested to a random depth, from 1 level to thousands (the parsers' own
limit is about 1000): lists, tables and lists with a sibling at every level, in a repeating
pattern, with a number, a string (brackets in it, control characters), true or null at the
bottom. Each goes to a random scenario key (every field of ``fig4_braced``, its tables, unknown
keys)

- as ``bracing simulate fig4_braced --set KEY=VALUE`` (VALUE as JSON), and
- as a scenario file: TOML (a dotted key, a ``[table]`` or ``[[braces]]`` header, inline arrays
  and tables) or JSON, the value at the key's place.

Every example runs the real command in this process (``bracing.cli.main``) on a short run and
must end in exit status 0 or 3 (a result), or 2 with exactly one stderr line ``bracing: error:
...``; never a traceback, never an exception out of ``main``. The texts are built by string
concatenation, not ``json.dumps`` (which itself recurses), so a depth of 5000 costs nothing.

The examples are derandomized (no database); ``BRACING_PROPERTY_EXAMPLES`` scales their number.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from bracing.cli import main
from bracing.scenario import load_scenario

EXE = Path(sys.executable).parent / "bracing"
SHORT = "duration_s=0.05"
N_EXAMPLES = int(os.environ.get("BRACING_PROPERTY_EXAMPLES", "60"))
PROFILE = settings(max_examples=max(10, N_EXAMPLES // 2), derandomize=True, database=None,
                   deadline=None, print_blob=False,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _keys(data: Any, prefix: str = "") -> list[str]:
    """Every dotted key of the scenario: tables, list entries and leaves."""
    out = []
    for key, value in data.items():
        path = f"{prefix}{key}"
        out.append(path)
        if isinstance(value, dict):
            out += _keys(value, path + ".")
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            for k, item in enumerate(value):
                out.append(f"{path}.{k}")
                out += _keys(item, f"{path}.{k}.")
    return out


KEYS = sorted(set(_keys(load_scenario("fig4_braced").to_dict())) - {"duration_s"})
UNKNOWN = ["foo", "motor.foo", "braces.0.foo", "hand.a.b"]

depths = st.one_of(st.integers(1, 20), st.integers(20, 3000),
                   st.sampled_from([15, 16, 17, 18, 19, 20, 900, 999, 1000, 1001, 5000]))
LEAVES = {"number": ("1.5", "1.5"), "negative": ("-3", "-3"), "string": ('"x"', '"x"'),
          "brackets": ('"[[[{{"', '"[[[{{"'), "control": ('"\\u001b[31m"', '"\\u001b[31m"'),
          "true": ("true", "true"), "null": ("null", None), "empty": ("[]", "[]")}
#: one level of nesting: (JSON prefix, JSON suffix, TOML prefix, TOML suffix)
LEVELS = {"list": ("[", "]", "[", "]"),
          "table": ('{"a": ', "}", "{a = ", "}"),
          "list+sibling": ("[", ", 1]", "[", ", 1]"),
          "table+sibling": ('{"b": 2, "a": ', "}", "{b = 2, a = ", "}")}


@st.composite
def nested_values(draw: st.DrawFn) -> tuple[int, str, str | None]:
    """(depth, the value as JSON text, as TOML text or None when TOML has no such value)."""
    depth = draw(depths)
    pattern = draw(st.lists(st.sampled_from(sorted(LEVELS)), min_size=1, max_size=3))
    leaf_json, leaf_toml = LEAVES[draw(st.sampled_from(sorted(LEAVES)))]
    kinds = [LEVELS[pattern[k % len(pattern)]] for k in range(depth)]
    as_json = "".join(k[0] for k in kinds) + leaf_json + "".join(k[1] for k in reversed(kinds))
    if leaf_toml is None:
        return depth, as_json, None
    as_toml = "".join(k[2] for k in kinds) + leaf_toml + "".join(k[3] for k in reversed(kinds))
    return depth, as_json, as_toml


keys = st.one_of(st.sampled_from(KEYS), st.sampled_from(UNKNOWN))


def run(argv: list[str]) -> tuple[int, str, str]:
    """``bracing ARGV`` in this process: (exit status, stdout, stderr); an exception that
    escapes ``main`` is what a user would see as a traceback, so it is reported as one."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:      # argparse-level errors
            rc = int(exc.code or 0)
        except BaseException as exc:   # the property: nothing escapes main
            rc = -1
            err.write(f"Traceback (escaped main): {type(exc).__name__}: {str(exc)[:300]}\n")
    return rc, out.getvalue(), err.getvalue()


def check(rc: int, out: str, err: str, what: str) -> None:
    if currently_in_test_context():
        event(f"exit status {rc}")   # --hypothesis-show-statistics shows the mix
    assert "Traceback" not in err, f"{what}: {err[-1500:]}"
    assert rc in (0, 2, 3), f"{what}: exit status {rc}: {err[-1500:]}"
    if rc == 2:
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("bracing: error: "), \
            f"{what}: not one error line: {err[-1500:]}"
        assert len(lines[0]) < 1000, f"{what}: a message of {len(lines[0])} characters"
    else:
        assert json.loads(out)["sim_time_s"] > 0, what


@PROFILE
@given(key=keys, value=nested_values())
def test_a_nested_set_value_ends_in_a_result_or_one_error_line(
        key: str, value: tuple[int, str, str | None]) -> None:
    depth, text, _ = value
    rc, out, err = run(["simulate", "fig4_braced", "--json", "--set", SHORT, "--set",
                        f"{key}={text}"])
    check(rc, out, err, f"--set {key}=<{depth} deep: {text[:60]}...>")
    if depth > 16:   # beyond what any field holds: refused, and for that reason
        assert rc == 2 and ("nested" in err or "unknown" in err or "has no fields" in err
                            or "needs an index" in err), err


def _json_file(key: str, value: str) -> str:
    """A scenario as JSON text with ``value`` at dotted ``key`` (braces.N: the N-th brace)."""
    head, tail = "", ""
    parts = key.split(".")
    for k, part in enumerate(parts):
        if part.isdigit():
            head += "[" + "{}, " * int(part)
            tail = "]" + tail
            continue
        head += "{" + f'"{part}": '
        tail = "}" + tail
        if k == 0:
            head = '{"duration_s": 0.05, ' + head[1:]
    return head + value + tail


def _toml_file(key: str, value: str, style: str) -> str:
    """A scenario as TOML text with ``value`` at ``key``: as a dotted key, or under a header."""
    parts = key.split(".")
    if len(parts) >= 3 and parts[1].isdigit():    # braces.N.field: the N-th [[braces]]
        heads = "".join('[[braces]]\nframe = "elbow"\n' for _ in range(int(parts[1])))
        return f"duration_s = 0.05\n{heads}[[braces]]\n{'.'.join(parts[2:])} = {value}\n"
    if len(parts) >= 2 and parts[1].isdigit():
        return f"duration_s = 0.05\n{parts[0]} = [{'{}, ' * int(parts[1])}{value}]\n"
    if style == "header" and len(parts) >= 2:
        return f"duration_s = 0.05\n[{'.'.join(parts[:-1])}]\n{parts[-1]} = {value}\n"
    return f"duration_s = 0.05\n{key} = {value}\n"


@settings(PROFILE, max_examples=max(10, N_EXAMPLES // 2))
@given(key=keys, value=nested_values(), form=st.sampled_from(["json", "toml", "toml header"]))
def test_a_nested_scenario_file_ends_in_a_result_or_one_error_line(
        key: str, value: tuple[int, str, str | None], form: str, tmp_path_factory: Any) -> None:
    depth, as_json, as_toml = value
    folder = tmp_path_factory.mktemp("nested")
    if form == "json" or as_toml is None:
        path, text = folder / "deep.json", _json_file(key, as_json)
    else:
        path = folder / "deep.toml"
        text = _toml_file(key, as_toml, "header" if form == "toml header" else "dotted")
    path.write_text(text, encoding="utf-8")
    rc, out, err = run(["simulate", str(path), "--json"])
    check(rc, out, err, f"{path.name} ({key}, {depth} deep): {text[:120]!r}")
    if depth > 20:
        assert rc == 2, err


def test_the_installed_command_keeps_the_property(tmp_path: Path) -> None:
    """The real entry point in its own process, on one value of each kind, 5000 deep."""
    deep = "[" * 5000 + "1" + "]" * 5000
    for argv in (["--set", f"motor.D={deep}"],
                 ["--set", "hand.kp=" + '{"a": ' * 5000 + "1" + "}" * 5000]):
        proc = subprocess.run([str(EXE), "simulate", "fig4_braced", "--json", *argv],
                              capture_output=True, text=True, timeout=120)
        check(proc.returncode, proc.stdout, proc.stderr, str(argv)[:80])
        assert proc.returncode == 2
    (tmp_path / "deep.toml").write_text(f"duration_s = 0.05\nmotor.D = {deep}\n")
    proc = subprocess.run([str(EXE), "simulate", str(tmp_path / "deep.toml"), "--json"],
                          capture_output=True, text=True, timeout=120)
    check(proc.returncode, proc.stdout, proc.stderr, "deep.toml")
    assert proc.returncode == 2
