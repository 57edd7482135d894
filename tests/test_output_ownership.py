"""Every output path a command writes: it replaces only what `bracing` wrote (issue 14, items 2-4,
7 and 8).

Each test runs the user's own command (the installed ``bracing`` executable in its own process)
and checks that a path that is not bracing's (a user's file, a folder, a device, a FIFO, a path
under a file, a symlink to any of these) ends in exit status 2 with one line and is left exactly
as it was, and that bracing's own outputs (recognised by the marker each holds: a manifest in a
run folder, the generator of an HTML page, the Software chunk of a PNG, the metadata of a
Parquet file, the header and provenance record of a sweep store) are still replaced.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import stat
import struct
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import snapshot

EXE = Path(sys.executable).parent / "bracing"
SHORT = ["--set", "duration_s=0.5"]
SWEEP = ["sweep", "--yd2", "0.5", "--centers", "0.8,0.5", "--payloads", "0", "--workers", "1",
         "--no-progress", *SHORT]
MAP = ["brace-map", "--centers-y", "0.8", "--payloads", "0", "--scan", "3",
       "--max-evaluations", "3", "--workers", "1", "--no-progress", *SHORT]
PARETO = ["optimize", "fig4_braced", "--vary", "payload_kg=0:0.5", "--objective", "pareto",
          "--scan", "2", "--workers", "1", "--no-progress", *SHORT]
SWEEP_DASK = ["sweep", "--yd2", "0.5", "--centers", "0.8,0.5", "--payloads", "0", "--no-progress",
              *SHORT, "--scheduler", "127.0.0.1:1", "--connect-timeout", "1"]
ROOT = os.geteuid() == 0


def bracing(*argv: str, cwd: Path | None = None, timeout: float = 180
            ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(EXE), *argv], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd)


def one_error_line(proc: subprocess.CompletedProcess[str], *words: str) -> str:
    """The single ``bracing: error:`` line of an exit-2 run, holding each of ``words``."""
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bracing: error: "), proc.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def png_software(path: Path) -> str | None:
    """The text of the PNG's ``Software`` tEXt chunk."""
    data = path.read_bytes()
    i = 8
    while i < len(data):
        n, kind = struct.unpack(">I4s", data[i:i + 8])
        if kind == b"tEXt":
            key, _, text = data[i + 8:i + 8 + n].partition(b"\0")
            if key == b"Software":
                return text.decode("latin-1")
        i += 12 + n
    return None


# ------------------------------------------------------------------ item 2: sweep --out FILE
def test_sweep_refuses_a_users_one_line_file(tmp_path: Path) -> None:
    """It replaced a one-line file with no newline by its CSV, with exit status 0."""
    (tmp_path / "u.csv").write_bytes(b"my notes")
    proc = bracing(*SWEEP, "--out", "u.csv", cwd=tmp_path)
    one_error_line(proc, "--out", "u.csv", "bracing did not write")
    assert snapshot(tmp_path) == {"u.csv": ("file", hashlib.sha256(b"my notes").hexdigest())}


@pytest.mark.parametrize("before", ["users_file", "empty_file"])
def test_a_failing_sweep_deletes_nothing_it_did_not_create(tmp_path: Path, before: str) -> None:
    """A failing --scheduler deleted the --out file (exit status 2): a user's file, and an empty
    store that existed before the run."""
    (tmp_path / "s.csv").write_bytes(b"my notes" if before == "users_file" else b"")
    was = snapshot(tmp_path)
    proc = bracing(*SWEEP_DASK, "--out", "s.csv", cwd=tmp_path)
    one_error_line(proc)
    assert snapshot(tmp_path) == was


def test_a_failing_sweep_leaves_nothing_when_it_created_the_store(tmp_path: Path) -> None:
    proc = bracing(*SWEEP_DASK, "--out", "new.csv", cwd=tmp_path)
    one_error_line(proc)
    assert snapshot(tmp_path) == {}


@pytest.mark.skipif(not ROOT, reason="mknod needs root (CI runs as root)")
def test_sweep_refuses_a_device_node(tmp_path: Path) -> None:
    """A device node (``mknod n c 1 3``, /dev/null's numbers) was replaced by a regular file, so
    that as root ``--out /dev/null`` would have replaced /dev/null."""
    node = tmp_path / "n"
    os.mknod(node, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    os.symlink(node, tmp_path / "link.csv")
    was = snapshot(tmp_path)
    for out in ("n", "link.csv"):
        one_error_line(bracing(*SWEEP, "--out", out, cwd=tmp_path), "--out", "device")
    assert snapshot(tmp_path) == was
    assert stat.S_ISCHR(node.lstat().st_mode)


def test_sweep_refuses_dev_null_through_a_symlink(tmp_path: Path) -> None:
    os.symlink("/dev/null", tmp_path / "null.csv")
    one_error_line(bracing(*SWEEP, "--out", "null.csv", cwd=tmp_path), "--out", "device")
    assert os.readlink(tmp_path / "null.csv") == "/dev/null"
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.parametrize("case", ["cwd", "folder", "fifo", "under_a_file", "link_to_folder",
                                  "link_to_users_file", "record_is_a_folder"])
def test_sweep_out_that_is_not_a_store_is_one_line(tmp_path: Path, case: str) -> None:
    """`sweep --out .`, a folder, a FIFO or a path under a file ended in IsADirectoryError and
    friends (a FIFO: a hang)."""
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "keep.txt").write_text("keep")
    (tmp_path / "notes.txt").write_text("notes\n")
    os.mkfifo(tmp_path / "f.csv")
    os.symlink("d", tmp_path / "dlink.csv")
    os.symlink("notes.txt", tmp_path / "nlink.csv")
    (tmp_path / "r.csv.provenance.json").mkdir()
    out = {"cwd": ".", "folder": "d", "fifo": "f.csv", "under_a_file": "notes.txt/x.csv",
           "link_to_folder": "dlink.csv", "link_to_users_file": "nlink.csv",
           "record_is_a_folder": "r.csv"}[case]
    was = snapshot(tmp_path)
    one_error_line(bracing(*SWEEP, "--out", out, cwd=tmp_path, timeout=60), "--out")
    assert snapshot(tmp_path) == was


def test_sweep_resumes_its_own_store_through_a_symlink_into_an_empty_file(tmp_path: Path
                                                                          ) -> None:
    """An empty file is written in place (the user's file, not a new one), through a symlink
    that stays a link; the rerun resumes the store it wrote."""
    (tmp_path / "data").mkdir()
    store = tmp_path / "data" / "s.csv"
    store.write_bytes(b"")
    ino = store.stat().st_ino
    os.symlink("data/s.csv", tmp_path / "link.csv")
    proc = bracing(*SWEEP, "--out", "link.csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert store.stat().st_ino == ino
    rows = store.read_text()
    assert len(rows.splitlines()) == 2
    proc = bracing(*SWEEP, "--out", "link.csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert store.read_text() == rows            # resumed: nothing to run again
    assert os.readlink(tmp_path / "link.csv") == "data/s.csv"
    assert sorted(p.name for p in (tmp_path / "data").iterdir()) == [
        "s.csv", "s.csv.provenance.json"]


# ---------------------------------------------------- item 3: simulate/reproduce --out DIR
def test_simulate_refuses_a_folder_that_merely_holds_summary_json(tmp_path: Path) -> None:
    """The issue's repro: ``mkdir -p p/src; echo '{}' > p/summary.json; echo c > p/src/main.c;
    bracing simulate fig4_braced --out p`` deleted p/src."""
    p = tmp_path / "p"
    (p / "src").mkdir(parents=True)
    (p / "summary.json").write_text("{}\n")
    (p / "src" / "main.c").write_text("c\n")
    was = snapshot(tmp_path)
    proc = bracing("simulate", "fig4_braced", "--out", "p", "--quiet", *SHORT, cwd=tmp_path)
    one_error_line(proc, "--out", "src")
    assert snapshot(tmp_path) == was


def _run(tmp_path: Path, out: str, *extra: str) -> subprocess.CompletedProcess[str]:
    return bracing("simulate", "fig4_braced", "--out", out, "--quiet", *SHORT, *extra,
                   cwd=tmp_path)


def test_simulate_refuses_an_earlier_run_folder_with_a_users_note(tmp_path: Path) -> None:
    assert _run(tmp_path, "run").returncode == 0
    (tmp_path / "run" / "notes.txt").write_text("the elbow slipped at 2 s\n")
    was = snapshot(tmp_path)
    one_error_line(_run(tmp_path, "run", "--set", "payload_kg=0.3"), "--out", "notes.txt")
    assert snapshot(tmp_path) == was


def test_simulate_refuses_a_run_folder_whose_file_was_edited(tmp_path: Path) -> None:
    assert _run(tmp_path, "run").returncode == 0
    summary = tmp_path / "run" / "summary.json"
    summary.write_text(summary.read_text().replace('"mode"', '"my_mode"'))
    was = snapshot(tmp_path)
    one_error_line(_run(tmp_path, "run"), "--out", "summary.json", "changed")
    assert snapshot(tmp_path) == was


def test_simulate_replaces_its_own_run_folder_and_records_its_files(tmp_path: Path) -> None:
    for payload in ("0.0", "0.3"):
        proc = _run(tmp_path, "run", "--set", f"payload_kg={payload}")
        assert proc.returncode == 0, proc.stderr
        summary = json.loads((tmp_path / "run" / "summary.json").read_text())
        assert summary["payload_kg"] == float(payload)
    manifest = json.loads((tmp_path / "run" / "bracing-manifest.json").read_text())
    assert manifest["generator"].startswith("bracing ")
    files = manifest["files"]
    assert sorted(files) == ["scenario.json", "summary.json", "timeseries.csv"]
    for name, entry in files.items():
        data = (tmp_path / "run" / name).read_bytes()
        assert entry == {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]   # no temporary left


def test_simulate_replaces_a_run_folder_written_before_manifests(tmp_path: Path) -> None:
    """A folder of an older bracing (exactly its three files, no manifest) is still a run's."""
    assert _run(tmp_path, "run").returncode == 0
    (tmp_path / "run" / "bracing-manifest.json").unlink()
    proc = _run(tmp_path, "run", "--set", "payload_kg=0.3")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "run" / "bracing-manifest.json").is_file()


def test_simulate_writes_through_a_symlinked_folder_and_keeps_the_link(tmp_path: Path) -> None:
    (tmp_path / "real").mkdir()
    os.symlink("real", tmp_path / "link")
    for _ in range(2):
        proc = _run(tmp_path, "link")
        assert proc.returncode == 0, proc.stderr
    assert os.readlink(tmp_path / "link") == "real"
    assert (tmp_path / "real" / "summary.json").is_file()
    assert hidden(tmp_path) == []


def test_reproduce_refuses_a_folder_with_results_json_and_a_users_file(tmp_path: Path) -> None:
    """It accepted any folder holding results.json, ran everything and then wiped the folder."""
    p = tmp_path / "p"
    p.mkdir()
    (p / "results.json").write_text("{}\n")
    (p / "thesis.tex").write_text("keep me\n")
    was = snapshot(tmp_path)
    proc = bracing("reproduce", "--quick", "--out", "p", "--no-progress", cwd=tmp_path,
                   timeout=120)
    one_error_line(proc, "--out", "thesis.tex")
    assert snapshot(tmp_path) == was


# -------------------------------------------------- item 4: replay, brace-map, optimize files
@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("source")
    assert _run(folder, "run").returncode == 0
    return folder / "run"


def test_replay_html_refuses_a_users_file(tmp_path: Path, run_dir: Path) -> None:
    (tmp_path / "page.html").write_text("<html>my page</html>\n")
    was = snapshot(tmp_path)
    one_error_line(bracing("replay", str(run_dir), "--html", "page.html", cwd=tmp_path),
                   "--html", "page.html", "bracing did not write")
    assert snapshot(tmp_path) == was


@pytest.mark.parametrize("flag", ["--out", "--plot"])
def test_brace_map_refuses_a_users_file_before_computing(tmp_path: Path, flag: str) -> None:
    """The map was computed and then written over the user's file."""
    (tmp_path / "mine.parquet").write_bytes(b"PAR1 not a map")
    (tmp_path / "mine.png").write_bytes(b"\x89PNG\r\n\x1a\n my drawing")
    was = snapshot(tmp_path)
    files = ({"--out": "mine.parquet", "--plot": "map.png"} if flag == "--out"
             else {"--out": "map.parquet", "--plot": "mine.png"})
    proc = bracing(*MAP, "--out", files["--out"], "--plot", files["--plot"],
                   "--scenario", "no_such_scenario", cwd=tmp_path)
    one_error_line(proc, flag, "bracing did not write")   # the output, not the scenario
    assert snapshot(tmp_path) == was


def test_brace_map_replaces_its_own_map_and_plot(tmp_path: Path) -> None:
    for _ in range(2):
        proc = bracing(*MAP, "--out", "map.parquet", "--plot", "map.png", cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
    import pyarrow.parquet as pq

    meta = pq.read_metadata(tmp_path / "map.parquet").metadata
    assert meta[b"generator"].startswith(b"bracing ")
    assert (png_software(tmp_path / "map.png") or "").startswith("bracing ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["map.parquet", "map.png"]


def test_brace_map_out_in_proc_fails_before_computing(tmp_path: Path) -> None:
    """`brace-map --out /proc/x.parquet` failed only after the whole computation (a traceback)."""
    proc = bracing(*MAP, "--out", "/proc/x.parquet", "--scenario", "no_such_scenario",
                   cwd=tmp_path)
    one_error_line(proc, "--out", "/proc")


def test_optimize_plot_refuses_a_users_file_before_computing(tmp_path: Path) -> None:
    (tmp_path / "front.png").write_bytes(b"my figure")
    was = snapshot(tmp_path)
    one_error_line(bracing(*PARETO, "--plot", "front.png", cwd=tmp_path), "--plot")
    assert snapshot(tmp_path) == was


# ----------------------------------------------------------- item 7: temporaries are cleaned
def _shm() -> Path | None:
    shm = Path("/dev/shm")
    if not (shm.is_dir() and os.access(shm, os.W_OK)):
        return None
    return shm


@pytest.fixture
def other_device(tmp_path: Path) -> Iterator[Path]:
    shm = _shm()
    if shm is None or os.stat(shm).st_dev == os.stat(tmp_path).st_dev:
        pytest.skip("no writable folder on another file system")
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="bracing-xdev-", dir=shm))
    try:
        yield folder
    finally:
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


def test_a_cross_device_symlinked_out_leaves_no_temporaries(tmp_path: Path,
                                                           other_device: Path) -> None:
    """--out a symlink to a folder on another file system: the second run failed (the rename
    of the link across devices) and left .NAME.* folders behind."""
    os.symlink(other_device / "run", tmp_path / "link")
    for payload in ("0.0", "0.3"):
        proc = _run(tmp_path, "link", "--set", f"payload_kg={payload}")
        assert proc.returncode == 0, proc.stderr
    assert json.loads((other_device / "run" / "summary.json").read_text())["payload_kg"] == 0.3
    assert os.readlink(tmp_path / "link") == str(other_device / "run")
    assert hidden(tmp_path) == [] and hidden(other_device) == []
    # a run that fails through the link leaves nothing either
    one_error_line(_run(tmp_path, "link", "--set", "payload_kg=-1"), "payload_kg")
    assert hidden(tmp_path) == [] and hidden(other_device) == []


KILL_AT_RENAME = textwrap.dedent("""\
    import os, signal, sys
    def die(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGKILL)
    os.replace = os.rename = die
    from bracing.cli import main
    main(sys.argv[1:])
    """)


def _killed_at_rename(cwd: Path, *argv: str) -> None:
    proc = subprocess.run([sys.executable, "-c", KILL_AT_RENAME, *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == -signal.SIGKILL, proc.stderr


@contextlib.contextmanager
def locked_file(path: Path) -> Iterator[None]:
    """Another process holds an exclusive flock on ``path`` (a write in progress)."""
    code = ("import fcntl, os, sys, time\nfd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)\n"
            "fcntl.flock(fd, fcntl.LOCK_EX)\nprint('locked', flush=True)\ntime.sleep(600)\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(path)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        yield
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.slow   # four replays of a page, each its own process
def test_a_killed_replay_leaves_a_partial_that_the_next_run_removes(tmp_path: Path,
                                                                    run_dir: Path) -> None:
    """kill -9 during the write left a hidden partial page (23 MB in the issue); the next run
    replaces its own page and removes bracing's own stale temporaries, and nothing else."""
    page = tmp_path / "page.html"
    replay = ("replay", str(run_dir), "--html", "page.html")
    assert bracing(*replay, cwd=tmp_path).returncode == 0
    first = page.read_bytes()
    assert b'<meta name="generator" content="bracing ' in first[:4096]
    _killed_at_rename(tmp_path, *replay)
    stale = hidden(tmp_path)
    assert stale and page.read_bytes() == first
    (tmp_path / ".page.html.notes").write_text("a user's hidden file\n")
    busy = tmp_path / f".page.html.bracing-tmp.{os.getpid()}.0123abcd"
    time.sleep(0.05)
    with locked_file(busy):                 # a write of another bracing in progress
        proc = bracing(*replay, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert hidden(tmp_path) == sorted([".page.html.notes", busy.name])
    assert b'<meta name="generator" content="bracing ' in page.read_bytes()[:4096]


def test_a_killed_simulate_leaves_a_folder_that_the_next_run_removes(tmp_path: Path) -> None:
    _killed_at_rename(tmp_path, "simulate", "fig4_braced", "--out", "run", "--quiet", *SHORT)
    assert hidden(tmp_path) and not (tmp_path / "run").exists()
    proc = _run(tmp_path, "run")
    assert proc.returncode == 0, proc.stderr
    assert hidden(tmp_path) == []
