"""Property tests of scenario inputs (issue "Trust at first contact", item 17).

Hypothesis draws ``--set KEY=VALUE`` overrides of the ``fig4_braced`` scenario: every field of it
(numbers including 0, negatives, huge values and NaN/infinity as JSON, strings, wrong types,
lists of every length, tables where a value belongs), unknown keys and indices, and malformed
JSON; a second strategy writes the mutated scenario as a JSON *file*. Each example runs the real
command, ``bracing simulate ... --out DIR``, in this process (the file descriptors captured, so
text a C++ library prints on fd 2 counts too), on a short run (0.1 s), and must end in:

- exit status 0 or 3 with DIR complete (timeseries.csv, summary.json, scenario.json and their
  manifest bracing-manifest.json), the summary's ``stop_reason`` null on 0 and set on 3 (with the
  reason on stderr), or
- exit status 2 with exactly one stderr line ``bracing: error: ...`` and no DIR;
- never a traceback, never a temporary folder left next to DIR, never longer than
  :data:`EXAMPLE_TIMEOUT_S` for one example.

Fields that set the run's length or step (duration_s, output_dt_s, numerics.max_step_s,
numerics.rtol, numerics.atol) draw valid values only from a range that keeps a run short: a
valid 1000 s run is slow, not a hang. Every other field draws from the whole range.

A third strategy draws the *output path* of simulate, sweep, brace-map and replay --html (see
the section "output paths" below): only bracing's own outputs are ever changed.

The examples are derandomized (the same ones on every run, no example database), and
``BRACING_PROPERTY_EXAMPLES`` sets how many (default: a number that keeps this file well under a
minute on 2 cores). A few examples also go through the installed ``bracing`` executable.
"""

from __future__ import annotations

import atexit
import contextlib
import json
import math
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import snapshot
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from bracing.cli import main
from bracing.scenario import load_scenario

EXE = Path(sys.executable).parent / "bracing"
SCENARIO = "fig4_braced"
SHORT = ["--set", "duration_s=0.1"]
EXAMPLE_TIMEOUT_S = 30.0
STIFF_TIMEOUT_S = 4.0    # a 0.1 s run takes about 0.03 s here
N_EXAMPLES = int(os.environ.get("BRACING_PROPERTY_EXAMPLES", "60"))
OUTPUTS = {"timeseries.csv", "summary.json", "scenario.json", "bracing-manifest.json"}

PROFILE = settings(max_examples=N_EXAMPLES, derandomize=True, database=None, deadline=None,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
                   print_blob=False)


def _flatten(data: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """Dotted keys (``braces.0.kp``) and default values of every leaf field."""
    for key, value in data.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _flatten(value, path + ".")
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            for k, item in enumerate(value):
                yield from _flatten(item, f"{path}.{k}.")
        else:
            yield path, value


BASE = load_scenario(SCENARIO).to_dict()
FIELDS = dict(_flatten(BASE))
TABLES = ["braces", "braces.0", "hand", "target", "motor", "numerics"]

# valid ranges that keep one example short; outside them only invalid values are drawn
SHORT_RANGES = {"duration_s": (0.01, 0.3), "output_dt_s": (0.005, 0.3),
                "numerics.max_step_s": (1e-3, 1.0), "numerics.rtol": (1e-8, 0.999),
                "numerics.atol": (1e-10, 1.0)}

# ------------------------------------------------------------------------------ strategies
FRAMES = ["elbow", "hand", "payload", "tip1", "tip2", "wrist", "link1", "link2", "link4",
          "base_link", "world", "", "no_such_frame", "hand+[0,0,0.1]"]
ROBOTS = ["planar4r", "planar6r", "ur5", "no_such_robot", "", "/dev/null", "/etc/passwd",
          "robots/planar4r.urdf", "../robots", sys.executable]   # the last: a binary file

special_numbers = st.sampled_from([0, 0.0, -0.0, -1, 1, -1e-12, 1e-12, 1e300, -1e300, 1e308,
                                   5e-324, 2**53, -(2**63), 10**400])
numbers = st.one_of(special_numbers, st.integers(-10**6, 10**6),
                    st.floats(allow_nan=False, allow_infinity=False))
non_finite_text = st.sampled_from(["NaN", "Infinity", "-Infinity", "nan", "inf", "-inf", "1e999",
                                   "-1e999", "[NaN]", "[1, NaN]", "[Infinity, 0]"])
malformed = st.sampled_from(["[1,", "{", "}", "[", '"', "1e", "--1", "0x10", "1,2", "[1 2]",
                             "{'a': 1}", "tru", "None", "", " ", "=", "[[[]]]", '{"R": 0}',
                             "[1, [2]]", "\u00e9l\u00e8ve", "\x00", "1_000",
                             "1" * 5000, "[" + "9" * 4400 + "]"])   # past int-str limits
junk = st.one_of(st.booleans(), st.none(), st.text(max_size=12),
                 st.dictionaries(st.text(max_size=5), st.integers(), max_size=2))


def _as_text(value: Any) -> str:
    return json.dumps(value, allow_nan=True)


@st.composite
def number_values(draw: st.DrawFn, key: str, default: float) -> str:
    if key in SHORT_RANGES and draw(st.booleans()):
        lo, hi = SHORT_RANGES[key]
        return _as_text(draw(st.floats(lo, hi)))
    choice = draw(st.sampled_from(["scale", "number", "nonfinite", "junk", "list"]))
    if choice == "scale":
        value = (default or 1.0) * draw(st.sampled_from([0, -1, 0.5, 2, 10, 1e3, 1e6, -1e6]))
    elif choice == "number":
        value = draw(numbers)
    elif choice == "nonfinite":
        return draw(non_finite_text)
    elif choice == "junk":
        value = draw(junk)
    else:
        value = draw(st.lists(numbers, max_size=5))
    if key in SHORT_RANGES and isinstance(value, (int, float)) and not isinstance(value, bool):
        lo, hi = SHORT_RANGES[key]
        if lo <= value <= hi * 1e3 and value > 0:   # valid but possibly slow: make it invalid
            value = -value
    return _as_text(value)


@st.composite
def list_values(draw: st.DrawFn, default: list[Any]) -> str:
    n = len(default) if default else 2
    length = draw(st.sampled_from([0, 1, 2, 3, 4, 6, n, n]))
    if draw(st.booleans()):
        base = [float(v) for v in default] if default else [0.0] * length
        base = (base + [0.0] * length)[:length]
        items: list[Any] = [v + draw(st.sampled_from([0.0, 0.0, 0.1, -0.1, 1.0, -5.0]))
                            for v in base]
    elif draw(st.booleans()):
        items = draw(st.lists(st.integers(-3, 7), min_size=length, max_size=length))
    else:
        items = draw(st.lists(st.one_of(numbers, junk), min_size=length, max_size=length))
    if items and draw(st.integers(0, 5)) == 0:
        items[draw(st.integers(0, len(items) - 1))] = draw(st.sampled_from(
            [math.nan, math.inf, -math.inf]))
    return _as_text(items)


@st.composite
def field_values(draw: st.DrawFn, key: str) -> str:
    """VALUE text for the field ``key``: mostly of its own kind, sometimes of any other."""
    default = FIELDS[key]
    if draw(st.integers(0, 5)) == 0:
        return draw(st.one_of(malformed, non_finite_text, junk.map(_as_text),
                              numbers.map(_as_text)))
    if isinstance(default, bool) or default is None:
        return draw(st.one_of(numbers.map(_as_text), list_values([0.0, 0.0]),
                              st.sampled_from(FRAMES).map(_as_text), junk.map(_as_text)))
    if isinstance(default, (int, float)):
        return draw(number_values(key, float(default)))
    if isinstance(default, list):
        return draw(list_values(default))
    if key == "robot":
        return draw(st.sampled_from(ROBOTS).map(_as_text))
    if key in ("mode", "lift_off", "ik_branch", "pseudo_inverse"):
        return draw(st.sampled_from(["braced", "free", "stop", "continue", "up", "down",
                                     "moore_penrose", "inertia_weighted", "BRACED", ""]
                                    ).map(_as_text))
    return draw(st.one_of(st.sampled_from(FRAMES).map(_as_text), st.text(max_size=10)))


unknown_keys = st.one_of(
    st.sampled_from(["foo", "hand.kpp", "braces.1.kp", "braces.-1.kp", "braces.x.kp",
                     "braces.0.kp.x", "target.center_m.0", "motor.R.0", "numerics.", ".rtol",
                     "hand..kp", " ", "", "braces.99", "name.x", "description.x"]),
    st.text(alphabet="abcxyz._0123", min_size=1, max_size=12))


@st.composite
def overrides(draw: st.DrawFn) -> list[str]:
    """One to three ``KEY=VALUE`` overrides."""
    out = []
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["field"] * 6 + ["table", "unknown", "no_equals"]))
        if kind == "field":
            key = draw(st.sampled_from(sorted(FIELDS)))
            out.append(f"{key}={draw(field_values(key))}")
        elif kind == "table":
            key = draw(st.sampled_from(TABLES))
            value = draw(st.one_of(st.just("{}"), st.just("[]"), numbers.map(_as_text),
                                   st.just('[{"frame": "elbow"}]'), st.just('{"kp": 1}'),
                                   malformed))
            out.append(f"{key}={value}")
        elif kind == "unknown":
            out.append(f"{draw(unknown_keys)}={draw(st.one_of(numbers.map(_as_text), malformed))}")
        else:
            out.append(draw(st.sampled_from(sorted(FIELDS))))
    return out


# --------------------------------------------------------------------------------- harness
class Hang(BaseException):
    """One example ran longer than :data:`EXAMPLE_TIMEOUT_S`."""


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`Hang` when the block runs longer than ``seconds``. The alarm's exception
    can surface as another one (raised inside compiled code it can become a SystemError),
    so whatever leaves the block after the alarm fired is reported as the Hang."""
    fired = []

    def on_alarm(signum: int, frame: Any) -> None:
        fired.append(True)
        raise Hang(f"no result after {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    except BaseException as exc:
        if fired:
            raise Hang(f"no result after {seconds:g} s") from exc
        raise
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    if fired:    # the alarm's exception was swallowed on its way out
        raise Hang(f"no result after {seconds:g} s")


@contextlib.contextmanager
def captured_fds() -> Iterator[dict[str, str]]:
    """Capture fd 1 and fd 2 (Python's and C libraries' writes alike) into the yielded dict."""
    result: dict[str, str] = {}
    streams = sys.stdout, sys.stderr   # pytest's own capture objects: not fd 1 and 2
    with contextlib.ExitStack() as stack:
        files = {fd: stack.enter_context(tempfile.TemporaryFile(mode="w+b")) for fd in (1, 2)}
        saved = {fd: os.dup(fd) for fd in (1, 2)}
        streams[0].flush()
        streams[1].flush()
        try:
            for fd, fh in files.items():
                os.dup2(fh.fileno(), fd)
            sys.stdout = open(1, "w", encoding="utf-8", closefd=False)  # noqa: SIM115
            sys.stderr = open(2, "w", encoding="utf-8", closefd=False)  # noqa: SIM115
            yield result
        finally:
            sys.stdout.close()   # flushes; fd 1 and 2 stay open (closefd=False)
            sys.stderr.close()
            sys.stdout, sys.stderr = streams
            for fd in (1, 2):
                os.dup2(saved[fd], fd)
                os.close(saved[fd])
                files[fd].seek(0)
                result["out" if fd == 1 else "err"] = files[fd].read().decode("utf-8", "replace")


def run_in_process(argv: list[str], timeout_s: float = EXAMPLE_TIMEOUT_S
                   ) -> tuple[int, str, str]:
    """``bracing ARGV`` in this process: (exit status, stdout, stderr); an exception that escapes
    ``main`` is what the user would see as a traceback, so it is reported as one."""
    with captured_fds() as io:
        try:
            with time_limit(timeout_s):
                rc = main(argv)
        except SystemExit as exc:       # argparse-level errors
            rc = int(exc.code or 0)
        except Exception as exc:        # the property: nothing escapes main
            sys.stderr.write(f"Traceback (escaped main): {type(exc).__name__}: {exc}\n")
            rc = -1
    return rc, io["out"], io["err"]


def check_outcome(rc: int, out: str, err: str, out_dir: Path, what: str) -> None:
    """The property every example must satisfy (see the module docstring)."""
    if currently_in_test_context():
        event(f"exit status {rc}")     # --hypothesis-show-statistics shows the mix
    assert "Traceback" not in err, f"{what}: traceback\n{err}"
    assert rc in (0, 2, 3), f"{what}: exit status {rc}, stderr {err!r}"
    leftovers = [p.name for p in out_dir.parent.iterdir() if p.name.startswith(f".{out_dir.name}")]
    assert not leftovers, f"{what}: temporary folders left next to --out: {leftovers}"
    lines = err.strip().splitlines()
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("bracing: error: "), \
            f"{what}: stderr is not one error line: {err!r}"
        assert not out_dir.exists(), f"{what}: exit 2 but {out_dir} was written"
        return
    assert out_dir.is_dir(), f"{what}: exit {rc} but no output folder"
    assert {p.name for p in out_dir.iterdir()} == OUTPUTS, f"{what}: incomplete output folder"
    summary = strict_json_load(out_dir / "summary.json", what)
    strict_json_load(out_dir / "scenario.json", what)
    header = (out_dir / "timeseries.csv").read_text().splitlines()[0]
    assert header.startswith("t,"), f"{what}: timeseries.csv has no header"
    if rc == 0:
        assert summary["stop_reason"] is None, f"{what}: exit 0 but stop_reason set"
        assert not any(line.startswith("bracing: run stopped early") for line in lines)
    else:
        assert summary["stop_reason"], f"{what}: exit 3 but no stop_reason in summary.json"
        assert any(line.startswith("bracing: run stopped early: ") for line in lines), err


def strict_json_load(path: Path, what: str) -> Any:
    """The file parsed as strict JSON (NaN and Infinity are not JSON: other readers refuse them)."""
    def refuse(name: str) -> None:
        raise AssertionError(f"{what}: {path.name} holds {name}, which is not JSON")

    return json.loads(path.read_text(), parse_constant=refuse)


def simulate_argv(spec: str, sets: list[str], out_dir: Path) -> list[str]:
    argv = ["simulate", spec, "--quiet", "--out", str(out_dir), *SHORT]
    for item in sets:
        argv += ["--set", item]
    return argv


# ----------------------------------------------------------------------------------- tests
@PROFILE
@given(sets=overrides())
def test_any_override_ends_in_a_result_or_one_error_line(sets: list[str]) -> None:
    with tempfile.TemporaryDirectory(prefix="bracing-prop-") as tmp:
        out_dir = Path(tmp) / "out"
        rc, out, err = run_in_process(simulate_argv(SCENARIO, sets, out_dir))
        check_outcome(rc, out, err, out_dir, f"--set {sets}")


@st.composite
def scenario_files(draw: st.DrawFn) -> tuple[str, str]:
    """(file name, text): the scenario as JSON with fields replaced, or malformed text."""
    data = json.loads(json.dumps(BASE))
    data["duration_s"] = 0.1
    for _ in range(draw(st.integers(1, 2))):
        key = draw(st.sampled_from(sorted(FIELDS)))
        try:
            value = json.loads(draw(field_values(key)))
        except json.JSONDecodeError:
            value = "not json"
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            node = node[int(part)] if isinstance(node, list) else node[part]
        node[parts[-1]] = value
    text = json.dumps(data, allow_nan=True)
    kind = draw(st.sampled_from(["json"] * 4 + ["truncated", "toml_garbage", "not_a_table",
                                                "binary"]))
    if kind == "binary":
        return "binary.toml", "\udcd0\udcff\x00ELF"   # written as the bytes d0 ff 00 45 4c 46
    if kind == "truncated":
        return "cut.json", text[: draw(st.integers(0, len(text) - 1))]
    if kind == "toml_garbage":
        return "bad.toml", draw(st.sampled_from(["duration_s = ", "[hand\nkp = 1", "= 3",
                                                 'robot = "planar4r"\nrobot = "x"', "\x00"]))
    if kind == "not_a_table":
        return "list.json", draw(st.sampled_from(["[]", "1", '"fig4"', "null"]))
    return "mutated.json", text


@settings(PROFILE, max_examples=max(5, N_EXAMPLES // 4))
@given(file=scenario_files())
def test_any_scenario_file_ends_in_a_result_or_one_error_line(file: tuple[str, str]) -> None:
    name, text = file
    with tempfile.TemporaryDirectory(prefix="bracing-prop-") as tmp:
        path = Path(tmp) / name
        path.write_text(text, encoding="utf-8", errors="surrogateescape")
        out_dir = Path(tmp) / "out"
        argv = ["simulate", str(path), "--quiet", "--out", str(out_dir)]
        rc, out, err = run_in_process(argv)
        check_outcome(rc, out, err, out_dir, f"{name}: {text[:300]!r}")


@pytest.mark.parametrize("seed_sets", [["payload_kg=NaN", "motor.R=[1,"], ["hand.kp=1e300"]])
def test_installed_command_keeps_the_property(seed_sets: list[str], tmp_path: Path) -> None:
    """The real entry point in its own process, on a few fixed inputs of the strategies."""
    out_dir = tmp_path / "out"
    proc = subprocess.run([str(EXE), *simulate_argv(SCENARIO, seed_sets, out_dir)],
                          capture_output=True, text=True, timeout=120)
    check_outcome(proc.returncode, proc.stdout, proc.stderr, out_dir, f"--set {seed_sets}")


# Stiff but valid inputs for which the integrator took minutes over 0.1 s of simulated time (steps
# that shrink towards, but stay above, its 1e-10 s floor). The work bound of bracing.problem
# (MAX_STEPS_PER_S) ends such a run as "diverged" (exit status 3) within the time bound.
@pytest.mark.parametrize("stiff", ["target.period_s=1e-6", "numerics.slip_width_mps=1e-12",
                                   "motor.Kv=1e12"])
def test_stiff_inputs_end_within_the_bound(stiff: str) -> None:
    with tempfile.TemporaryDirectory(prefix="bracing-prop-") as tmp:
        out_dir = Path(tmp) / "out"
        argv = simulate_argv(SCENARIO, [stiff], out_dir)
        rc, out, err = run_in_process(argv, STIFF_TIMEOUT_S)
        check_outcome(rc, out, err, out_dir, f"--set {stiff}")


# ------------------------------------------------------------------- output paths (issue 14)
# Hypothesis draws the path a command writes (simulate --out DIR, sweep --out FILE.csv,
# brace-map --out FILE.parquet, replay --html FILE): missing (also under missing folders), an
# empty file or folder, a user's file with and without a newline, a folder of user files, an
# earlier output of bracing (a run folder also with a user's note added), a device node (a
# mknod'ed /dev/null in the temporary folder as root, else a symlink to /dev/null), a FIFO, a
# path under a file, a symlink loop, and a symlink to each. The property: no traceback; exit 2
# (one line) exactly when the path is not bracing's to write, and then nothing changed at all
# (every entry's type, content hash, link target and device numbers, and no new entry); else
# exit 0 or 3, and nothing changed outside what the run wrote (the target, and a sweep's record),
# with no temporary left anywhere.

OUT_COMMANDS = ("simulate", "sweep", "brace-map", "replay")
OUT_SHORT = ["--set", "duration_s=0.2"]
FOLDER_KINDS = ("missing", "missing_deep", "empty_file", "user_line", "user_no_newline",
                "user_folder", "empty_folder", "own", "own_with_note", "device", "fifo",
                "under_a_file", "loop")
LINK_TARGETS = ("missing", "empty_file", "user_line", "user_folder", "empty_folder", "own",
                "device", "fifo")
ROOT = os.geteuid() == 0
_TEMPLATES: dict[str, Path] = {}
_TEMPLATE_ROOT: list[Path] = []


def _out_argv(command: str, out: Path, source: Path | None = None) -> list[str]:
    if command == "simulate":
        return ["simulate", SCENARIO, "--quiet", "--out", str(out), *OUT_SHORT]
    if command == "sweep":
        return ["sweep", "--yd2", "0.5", "--centers", "0.8,0.5", "--payloads", "0",
                "--workers", "1", "--no-progress", *OUT_SHORT, "--out", str(out)]
    if command == "brace-map":
        return ["brace-map", "--centers-y", "0.8", "--payloads", "0", "--scan", "2",
                "--max-evaluations", "2", "--workers", "1", "--no-progress", *OUT_SHORT,
                "--out", str(out)]
    return ["replay", str(source), "--html", str(out)]


def _suffix(command: str) -> str:
    return {"simulate": "", "sweep": ".csv", "brace-map": ".parquet", "replay": ".html"}[command]


def _template(command: str) -> Path:
    """An earlier output of ``command`` (made once per session, in process)."""
    if command not in _TEMPLATES:
        if not _TEMPLATE_ROOT:
            _TEMPLATE_ROOT.append(Path(tempfile.mkdtemp(prefix="bracing-prop-own-")))
            atexit.register(shutil.rmtree, _TEMPLATE_ROOT[0], True)
        folder = _TEMPLATE_ROOT[0] / command
        folder.mkdir()
        out = folder / f"own{_suffix(command)}"
        rc, _, err = run_in_process(_out_argv(command, out, _template("simulate")
                                              if command == "replay" else None))
        assert rc == 0, err
        _TEMPLATES[command] = out
    return _TEMPLATES[command]


def _place_own(command: str, at: Path) -> None:
    own = _template(command)
    if command == "simulate":
        shutil.copytree(own, at)
        return
    shutil.copyfile(own, at)
    if command == "sweep":   # the store's record lives beside it
        shutil.copyfile(own.with_name(own.name + ".provenance.json"),
                        at.with_name(at.name + ".provenance.json"))


def _make(kind: str, at: Path, command: str) -> None:
    """Put a thing of ``kind`` at ``at`` (its folder exists)."""
    if kind == "missing":
        return
    if kind in ("empty_file", "user_line", "user_no_newline"):
        at.write_bytes({"empty_file": b"", "user_line": b"my notes\n",
                        "user_no_newline": b"my notes"}[kind])
    elif kind == "user_folder":
        (at / "src").mkdir(parents=True)
        (at / "summary.json").write_text("{}\n")
        (at / "src" / "main.c").write_text("int main;\n")
    elif kind == "empty_folder":
        at.mkdir()
    elif kind in ("own", "own_with_note"):
        _place_own(command, at)
        if kind == "own_with_note":
            note = at / "notes.txt" if at.is_dir() else at.with_name("notes.txt")
            note.write_text("the elbow slipped at 2 s\n")
    elif kind == "device":
        if ROOT:
            os.mknod(at, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        else:
            os.symlink("/dev/null", at)
    elif kind == "fifo":
        os.mkfifo(at)
    elif kind == "loop":
        os.symlink(at.name, at)
    else:
        raise AssertionError(kind)


def _replaceable(command: str, kind: str, link_to: str | None) -> bool:
    """Whether the rules let ``command`` write a path of ``kind`` (a symlink: to ``link_to``)."""
    target = link_to if kind == "link" else kind
    mine = {"missing", "missing_deep", "own"}
    if command == "simulate":
        return target in mine | {"empty_folder"}
    return target in mine | {"empty_file", "own_with_note"}


@st.composite
def output_paths(draw: st.DrawFn) -> tuple[str, str, str | None]:
    """(command, kind of the path, what a symlink points to)."""
    command = draw(st.sampled_from(OUT_COMMANDS))
    kind = draw(st.sampled_from((*FOLDER_KINDS, "link", "link")))
    link_to = draw(st.sampled_from(LINK_TARGETS)) if kind == "link" else None
    return command, kind, link_to


@pytest.mark.slow
@settings(PROFILE, max_examples=max(8, N_EXAMPLES // 3))
@given(case=output_paths())
def test_any_output_path_is_written_only_when_it_is_bracings(case: tuple[str, str, str | None]
                                                             ) -> None:
    command, kind, link_to = case
    event(f"{command} {kind} {link_to or ''}")
    with tempfile.TemporaryDirectory(prefix="bracing-prop-") as tmp:
        root = Path(tmp)
        (root / "notes.txt").write_text("a user's file\n")
        name = f"target{_suffix(command)}"
        if kind == "missing_deep":
            out = root / "new" / "sub" / name
        elif kind == "under_a_file":
            out = root / "notes.txt" / name
        else:
            out = root / name
        if kind == "link":
            pointee = root / f"pointee{_suffix(command)}"
            _make(link_to or "missing", pointee, command)
            os.symlink(pointee.name, out)
            real = pointee
        else:
            if kind not in ("missing_deep", "under_a_file"):
                _make(kind, out, command)
            real = out
        source = _template("simulate") if command == "replay" else None
        before = snapshot(root)
        null_before = os.stat("/dev/null")
        rc, _, err = run_in_process(_out_argv(command, out, source), 120.0)
        after = snapshot(root)
        what = f"{command} --out {kind} {link_to or ''}: exit {rc}, {err!r}"
        assert "Traceback" not in err, what
        null_after = os.stat("/dev/null")
        assert stat.S_ISCHR(null_after.st_mode) and null_after.st_rdev == null_before.st_rdev
        assert not [n for n in after if ".bracing-tmp." in n], f"{what}: temporaries left"
        if not _replaceable(command, kind, link_to):
            assert rc == 2, what
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("bracing: error: "), what
            assert after == before, f"{what}: changed {set(after.items()) ^ set(before.items())}"
            return
        assert rc in (0, 3), what
        written = str(real.relative_to(root))
        mine = {written, f"{written}.provenance.json"} if command == "sweep" else {written}

        def is_mine(rel: str) -> bool:
            return any(rel == m or rel.startswith(m + "/") for m in mine) or (
                kind == "missing_deep" and rel in ("new", "new/sub"))

        changed = {r for r in before.keys() | after.keys() if before.get(r) != after.get(r)}
        assert all(is_mine(r) for r in changed), f"{what}: changed {changed - set(mine)}"
        assert written in after, f"{what}: nothing written"
