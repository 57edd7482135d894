"""Parameter sweeps: grids of brace positions, executors (local processes, Dask), a resumable store.

The paper's bracing-position optimisation (Sec. 4) evaluates every combination of a brace
position ``yd2`` [m], a hand target centre ``(yc, zc)`` [m] and a payload ``m`` [kg]. One
combination is a :class:`SweepPoint`; :func:`paper_grid` is the paper's 17 x 3 x 7 = 357 points.

:func:`run_sweep` maps a *point function* over the points and keeps every result:

- **Every point gives one row.** The point function returns its result fields and may set
  ``status`` (default ``"ok"``) and ``reason``; an exception it raises becomes a row with status
  ``"error"`` and the exception's one-line message. No point is dropped, no point crashes the sweep.
- **The store is an append-only CSV** (:class:`ResultStore`) with the columns
  ``key, yd2_m, yc_m, zc_m, payload_kg, status, reason`` followed by the sweep's ``fields``.
  The parent process writes one line per finished point and flushes and ``fsync``-s it before
  the next, so a sweep killed at any instant (SIGKILL, power loss) loses at most the line being
  written. On start the store is read back, points whose key is present are skipped, and a
  truncated last line (no trailing newline) is dropped by rewriting the file atomically
  (temporary file + ``os.replace``). Workers never touch the file. One sweep at a time may write a
  store (an advisory ``flock`` refuses a second one).
- **Executors.** By default a :class:`concurrent.futures.ProcessPoolExecutor` with
  ``os.cpu_count()`` workers started with the ``"spawn"`` method. Spawn, not fork: the parent
  holds threads (tqdm's monitor, BLAS/OpenMP pools of numpy and Pinocchio, Dask's event loop) and
  forking a threaded process can deadlock a child on a lock held by a thread that does not exist
  in it (CPython >= 3.12 warns about it). Spawn rather than forkserver because a spawned child
  receives the parent's ``sys.path`` at the moment the pool starts, so any point function importable
  in the parent is importable in the workers, and the child's parent is the sweep itself (the
  workers watch for it and exit when it dies). The start-up cost, one interpreter per worker, is
  paid once per sweep, not once per point. With ``scheduler="tcp://HOST:PORT"`` the points are
  submitted as futures to a ``dask.distributed`` cluster instead.
- **Ctrl-C** cancels the pending points, stops the workers, keeps every written row and raises
  :class:`SweepInterrupted` (a ``KeyboardInterrupt``); rerunning the same sweep resumes it.

The point function must be a top-level function of a module the workers can import (it is
pickled by reference), called as ``point_fn(point, **extra_args) -> dict``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import numbers
import os
import pickle
import re
import signal
import sys
import threading
import uuid
import warnings
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bracing.errors import BracingError, InvalidParameter

try:  # advisory locking of the store; absent on Windows, where the lock is skipped
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "BASE_COLUMNS",
    "PAPER_CENTERS_M",
    "PAPER_PAYLOADS_KG",
    "PAPER_YD2_M",
    "ResultStore",
    "SweepError",
    "SweepInterrupted",
    "SweepPoint",
    "grid",
    "optimum_table",
    "paper_grid",
    "parse_centers",
    "parse_scheduler",
    "parse_values",
    "read_results",
    "run_sweep",
]


class SweepError(BracingError, RuntimeError):
    """A sweep cannot go on: its store is incompatible or locked, or its executor broke down."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a sweep; ``done`` of ``total`` points are saved in ``path``."""

    def __init__(self, done: int, total: int, path: Path) -> None:
        super().__init__(f"sweep interrupted: {done}/{total} points saved in {path}")
        self.done, self.total, self.path = done, total, path


# --------------------------------------------------------------------------------------------
# Points and grids

#: Decimals of the coordinates in a point's key: 1 mm for positions, 1 g for payloads.
KEY_DECIMALS = 3


def _key_number(x: float) -> str:
    return f"{round(x, KEY_DECIMALS) + 0.0:.{KEY_DECIMALS}f}"  # + 0.0 turns -0.0 into 0.0


def _finite(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameter(f"`{name}` must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise InvalidParameter(f"`{name}` must be finite, got {value!r}")
    return x


@dataclass(frozen=True)
class SweepPoint:
    """One simulation of a sweep.

    Attributes:
        yd2_m: horizontal position y of the brace point on the bracing surface [m].
        center_m: centre (yc, zc) of the hand's target trajectory [m].
        payload_kg: mass carried at the hand [kg], >= 0.
    """

    yd2_m: float
    center_m: tuple[float, float]
    payload_kg: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "yd2_m", _finite("yd2_m", self.yd2_m))
        try:
            yc, zc = self.center_m
        except (TypeError, ValueError):
            raise InvalidParameter(
                f"`center_m` must be a pair (yc, zc) in m, got {self.center_m!r}"
            ) from None
        object.__setattr__(self, "center_m", (_finite("yc", yc), _finite("zc", zc)))
        payload = _finite("payload_kg", self.payload_kg)
        if payload < 0.0:
            raise InvalidParameter(f"`payload_kg` must be >= 0 kg, got {payload:g}")
        object.__setattr__(self, "payload_kg", payload)

    @property
    def key(self) -> str:
        """Stable identity, rounded to 1 mm and 1 g: ``"yd2=0.450|yc=0.900|zc=0.500|m=0.200"``."""
        yc, zc = self.center_m
        return (
            f"yd2={_key_number(self.yd2_m)}|yc={_key_number(yc)}"
            f"|zc={_key_number(zc)}|m={_key_number(self.payload_kg)}"
        )

    def to_dict(self) -> dict[str, Any]:
        """The point as the store's leading columns: key, yd2_m, yc_m, zc_m [m], payload_kg [kg]."""
        yc, zc = self.center_m
        return {
            "key": self.key,
            "yd2_m": self.yd2_m,
            "yc_m": yc,
            "zc_m": zc,
            "payload_kg": self.payload_kg,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepPoint:
        """Inverse of :meth:`to_dict`; also accepts ``center_m`` instead of ``yc_m``/``zc_m`` and
        numbers as strings (a CSV row). A ``key`` entry, when present, must match the point."""
        try:
            center = data["center_m"] if "center_m" in data else (data["yc_m"], data["zc_m"])
            point = cls(data["yd2_m"], tuple(center), data["payload_kg"])
        except KeyError as exc:
            raise InvalidParameter(
                f"a sweep point needs yd2_m, yc_m and zc_m (or center_m), payload_kg; "
                f"{exc.args[0]!r} is missing"
            ) from None
        if "key" in data and data["key"] != point.key:
            raise InvalidParameter(f"key {data['key']!r} does not match the point {point.key!r}")
        return point


def grid(
    yd2_values: Iterable[float],
    centers: Iterable[tuple[float, float]],
    payloads: Iterable[float],
) -> list[SweepPoint]:
    """Every combination, ordered by centre, then payload, then brace position (innermost).

    Args:
        yd2_values: brace positions yd2 [m].
        centers: target centres (yc, zc) [m].
        payloads: payloads [kg], each >= 0.

    Raises:
        InvalidParameter: an axis is empty, a value is invalid, or two points share a key
            (values closer than the key's 1 mm / 1 g resolution).
    """
    ys, cs, ms = list(yd2_values), list(centers), list(payloads)
    for name, values in (("yd2_values", ys), ("centers", cs), ("payloads", ms)):
        if not values:
            raise InvalidParameter(f"`{name}` must not be empty")
    points = [SweepPoint(y, c, m) for c in cs for m in ms for y in ys]
    _check_unique(points)
    return points


def _check_unique(points: Sequence[SweepPoint]) -> None:
    seen: set[str] = set()
    for p in points:
        if p.key in seen:
            raise InvalidParameter(
                f"two sweep points share the key {p.key!r}; values must differ by at least "
                f"1 mm (positions) and 1 g (payloads)"
            )
        seen.add(p.key)


#: The paper's brace positions yd2: 0.20 to 1.00 m in steps of 0.05 m (17 values).
PAPER_YD2_M: tuple[float, ...] = tuple(round(0.20 + 0.05 * i, 12) for i in range(17))
#: The paper's target centres A, B, C (yc, zc) [m].
PAPER_CENTERS_M: tuple[tuple[float, float], ...] = ((0.8, 0.5), (0.9, 0.5), (1.0, 0.5))
#: The paper's payloads: 0 to 1.2 kg in steps of 0.2 kg (7 values).
PAPER_PAYLOADS_KG: tuple[float, ...] = tuple(round(0.2 * i, 12) for i in range(7))


def paper_grid() -> list[SweepPoint]:
    """The paper's 357 points: 17 brace positions x centres A, B, C x 7 payloads."""
    return grid(PAPER_YD2_M, PAPER_CENTERS_M, PAPER_PAYLOADS_KG)


# --------------------------------------------------------------------------------------------
# Parsing of command-line values

#: Largest number of values a range string may expand to.
MAX_RANGE_VALUES = 100_000


def _number(text: str, name: str, what: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise InvalidParameter(f"{name}: {what} {text.strip()!r} is not a number") from None
    if not math.isfinite(x):
        raise InvalidParameter(f"{name}: {what} must be finite, got {text.strip()!r}")
    return x


def parse_values(
    text: str, *, name: str = "values", minimum: float | None = None
) -> tuple[float, ...]:
    """Values from ``"START:STOP:STEP"`` (inclusive STOP) or ``"A,B,C"`` or ``"A"``.

    A range includes STOP when it lies on the grid up to float noise (``"0.2:1.0:0.05"`` gives 17
    values); the values are rounded to 12 decimals so that ``0.2 + 3 * 0.05`` reads as ``0.35``.

    Args:
        text: the string a user wrote.
        name: the flag or field named in error messages, e.g. ``"--yd2"``.
        minimum: smallest allowed value, if any.

    Raises:
        InvalidParameter: with a one-line message naming ``name`` and the allowed forms.
    """
    forms = "expected START:STOP:STEP (STOP included) or a comma-separated list like 0.2,0.4"
    text = text.strip()
    if not text:
        raise InvalidParameter(f"{name}: empty value; {forms}")
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise InvalidParameter(f"{name}: {text!r} is not a range; {forms}")
        start, stop, step = (
            _number(p, name, w) for p, w in zip(parts, ("start", "stop", "step"), strict=True)
        )
        if step <= 0.0:
            raise InvalidParameter(f"{name}: the step must be > 0, got {parts[2].strip()!r}")
        if stop < start:
            raise InvalidParameter(f"{name}: the stop {stop:g} is below the start {start:g}")
        ratio = (stop - start) / step
        count = math.floor(ratio + 1e-9 * max(1.0, ratio)) + 1
        if count > MAX_RANGE_VALUES:
            raise InvalidParameter(
                f"{name}: {text!r} gives {count} values, at most {MAX_RANGE_VALUES} are allowed"
            )
        values = tuple(round(start + i * step, 12) + 0.0 for i in range(count))
    else:
        parts = text.split(",")
        if any(not p.strip() for p in parts):
            raise InvalidParameter(f"{name}: {text!r} has an empty item; {forms}")
        values = tuple(_number(p, name, "value") for p in parts)
        if len(set(values)) != len(values):
            raise InvalidParameter(f"{name}: {text!r} repeats a value")
    if minimum is not None and min(values) < minimum:
        raise InvalidParameter(f"{name}: values must be >= {minimum:g}, got {min(values):g}")
    return values


def parse_centers(text: str, *, name: str = "centers") -> tuple[tuple[float, float], ...]:
    """Target centres from ``"YC,ZC;YC,ZC"`` [m], e.g. ``"0.8,0.5;0.9,0.5"``.

    Raises:
        InvalidParameter: with a one-line message naming ``name`` and the allowed form.
    """
    form = "expected YC,ZC pairs in m separated by ';', like 0.8,0.5;0.9,0.5"
    items = [s.strip() for s in text.strip().split(";")]
    if not text.strip() or any(not s for s in items):
        raise InvalidParameter(f"{name}: {text!r} has an empty centre; {form}")
    centers = []
    for item in items:
        parts = item.split(",")
        if len(parts) != 2:
            raise InvalidParameter(f"{name}: {item!r} is not a YC,ZC pair; {form}")
        centers.append((_number(parts[0], name, "yc"), _number(parts[1], name, "zc")))
    if len(set(centers)) != len(centers):
        raise InvalidParameter(f"{name}: {text!r} repeats a centre")
    return tuple(centers)


_SCHEDULER = re.compile(
    r"tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?):(\d{1,5})"
)


def parse_scheduler(address: str, *, name: str = "scheduler") -> str:
    """Check a Dask scheduler address ``tcp://HOST:PORT`` (HOST a name, IPv4 or [IPv6]).

    Raises:
        InvalidParameter: the address has another form or the port is not in 1..65535.
    """
    address = address.strip()
    match = _SCHEDULER.fullmatch(address)
    if match is None or not 1 <= int(match.group(2)) <= 65535:
        raise InvalidParameter(
            f"{name}: {address!r} is not a scheduler address; expected tcp://HOST:PORT "
            f"with PORT in 1..65535, like tcp://10.0.0.5:8786"
        )
    return address


# --------------------------------------------------------------------------------------------
# The store

#: The store's leading columns, before the sweep's result fields.
BASE_COLUMNS: tuple[str, ...] = ("key", "yd2_m", "yc_m", "zc_m", "payload_kg", "status", "reason")
_POINT_COLUMNS = ("yd2_m", "yc_m", "zc_m", "payload_kg")
_INT = re.compile(r"[+-]?\d+")


def _one_line(text: str, limit: int = 500) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _encode(value: Any) -> str:
    """A cell: '' for None, exact repr for floats (numpy scalars included), one-line text."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    return _one_line(str(value), limit=10_000)


def _decode(cell: str) -> Any:
    """Inverse of :func:`_encode` for result fields: None, bool, int, float or str."""
    if cell == "":
        return None
    if cell in ("True", "False"):
        return cell == "True"
    if _INT.fullmatch(cell):
        return int(cell)
    try:
        return float(cell)
    except ValueError:
        return cell


def _format_line(cells: Sequence[str]) -> bytes:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(cells)
    return buffer.getvalue().encode("utf-8")


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _split_lines(data: bytes) -> tuple[list[bytes], bool]:
    """Complete lines (with their newline) and whether a partial last line was dropped."""
    lines = data.splitlines(keepends=True)
    if lines and not lines[-1].endswith(b"\n"):
        return lines[:-1], True
    return lines, False


def _parse_line(line: bytes) -> list[str]:
    return next(csv.reader([line.decode("utf-8", errors="replace").rstrip("\n")]), [])


def _decode_row(columns: Sequence[str], cells: Sequence[str]) -> dict[str, Any]:
    row: dict[str, Any] = {}
    for column, cell in zip(columns, cells, strict=True):
        if column in ("key", "status", "reason"):
            row[column] = cell
        elif column in _POINT_COLUMNS:
            row[column] = float(cell)
        else:
            row[column] = _decode(cell)
    return row


class ResultStore:
    """The append-only CSV of a sweep: one line per finished point, written by the parent.

    Args:
        path: the CSV file; created with its header when missing or empty.
        fields: the result fields, stored after :data:`BASE_COLUMNS` in this order. The set is
            fixed for the life of the file: an existing file must have exactly these columns.
    """

    def __init__(self, path: str | os.PathLike[str], fields: Sequence[str]) -> None:
        self.path = Path(path)
        fields = tuple(fields)
        for f in fields:
            if not isinstance(f, str) or not f or f != f.strip() or "," in f:
                raise InvalidParameter(f"`fields` must be non-empty names without ',', got {f!r}")
        clash = sorted(set(fields) & set(BASE_COLUMNS))
        if clash:
            raise InvalidParameter(f"`fields` must not repeat the base columns, got {clash}")
        if len(set(fields)) != len(fields):
            raise InvalidParameter(f"`fields` has a repeated name: {list(fields)}")
        self.fields = fields
        self.columns = BASE_COLUMNS + fields
        self._file: Any = None

    # -- opening, reading back, repairing

    def open(self, *, drop_status: Collection[str] = ()) -> dict[str, dict[str, Any]]:
        """Lock the file, read it back and return its rows by key.

        A truncated last line is dropped; rows whose status is in ``drop_status`` (e.g.
        ``{"error"}`` to retry them) and repeated keys are dropped too. Whenever something is
        dropped the file is rewritten atomically, so that it holds exactly the returned rows.

        Raises:
            SweepError: another sweep holds the file, its header differs from :attr:`columns`, or
                a line other than the last is malformed.
        """
        if self._file is not None:
            raise SweepError(f"{self.path}: the store is already open")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        handle = open(self.path, "a+b")  # noqa: SIM115 - kept open for appends
        try:
            self._lock(handle)
            handle.seek(0)
            lines, truncated = _split_lines(handle.read())
            rows, keep, dirty = self._read(lines, drop_status)
            if not lines:  # new, empty, or only a partial header
                dirty = True
            if dirty or truncated:
                handle = self._rewrite(handle, keep)
        except BaseException:
            handle.close()
            raise
        self._file = handle
        return rows

    def _lock(self, handle: Any) -> None:
        if fcntl is None:  # pragma: no cover
            return
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise SweepError(
                f"{self.path}: another sweep is writing this file; wait for it or choose "
                f"another output file"
            ) from None
        if os.fstat(handle.fileno()).st_ino != os.stat(self.path).st_ino:  # replaced meanwhile
            raise SweepError(f"{self.path}: another sweep is rewriting this file; try again")

    def _read(
        self, lines: list[bytes], drop_status: Collection[str]
    ) -> tuple[dict[str, dict[str, Any]], list[bytes], bool]:
        if not lines:
            return {}, [], False
        header = _parse_line(lines[0])
        if tuple(header) != self.columns:
            raise SweepError(
                f"{self.path}: the file has the columns {header}, this sweep writes "
                f"{list(self.columns)}; choose another output file"
            )
        rows: dict[str, dict[str, Any]] = {}
        keep: list[bytes] = []
        dirty = False
        for number, line in enumerate(lines[1:], start=2):
            cells = _parse_line(line)
            try:
                if len(cells) != len(self.columns):
                    raise ValueError(f"{len(cells)} cells for {len(self.columns)} columns")
                row = _decode_row(self.columns, cells)
            except ValueError as exc:
                raise SweepError(f"{self.path}: line {number} is malformed ({exc})") from None
            if row["key"] in rows or row["status"] in drop_status:
                dirty = True
                continue
            rows[row["key"]] = row
            keep.append(line)
        return rows, keep, dirty

    def _rewrite(self, old: Any, lines: list[bytes]) -> Any:
        """Write header + lines to a temporary file, lock it, put it in place of ``old``."""
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
        new = open(tmp, "xb")  # noqa: SIM115 - becomes the append handle
        try:
            if fcntl is not None:
                fcntl.flock(new.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            new.write(_format_line(self.columns))
            new.writelines(lines)
            new.flush()
            os.fsync(new.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            new.close()
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        _fsync_dir(self.path.parent)
        old.close()
        return new

    # -- appending

    def append(self, point: SweepPoint, result: Mapping[str, Any]) -> dict[str, Any]:
        """Write the row of ``point`` and make it durable (flush + fsync) before returning it.

        ``result`` holds ``status``, ``reason`` and result fields; fields missing from it are
        stored empty (None), keys outside :attr:`fields` are not stored. Returns the row as
        :meth:`open` would read it back.
        """
        if self._file is None:
            raise SweepError(f"{self.path}: open the store before appending")
        values = point.to_dict()
        values["status"] = result.get("status") or "ok"
        values["reason"] = result.get("reason") or ""
        values.update({f: result.get(f) for f in self.fields})
        cells = [_encode(values[c]) for c in self.columns]
        self._file.write(_format_line(cells))
        self._file.flush()
        os.fsync(self._file.fileno())
        return _decode_row(self.columns, cells)

    def close(self) -> None:
        """Release the file and its lock."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_results(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The rows of a store in file order, its fields taken from its header (no lock, no repair;
    a truncated last line is ignored)."""
    lines, _ = _split_lines(Path(path).read_bytes())
    if not lines:
        return []
    columns = _parse_line(lines[0])
    if tuple(columns[: len(BASE_COLUMNS)]) != BASE_COLUMNS:
        raise SweepError(f"{path}: not a sweep store (its columns are {columns})")
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        cells = _parse_line(line)
        try:
            if len(cells) != len(columns):
                raise ValueError(f"{len(cells)} cells for {len(columns)} columns")
            rows.append(_decode_row(columns, cells))
        except ValueError as exc:
            raise SweepError(f"{path}: line {number} is malformed ({exc})") from None
    return rows


# --------------------------------------------------------------------------------------------
# Running the points

_WATCHDOG_PERIOD_S = 0.5


def _worker_init(parent_pid: int) -> None:
    """In each local worker: leave Ctrl-C to the parent and exit when the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:  # the sweep was killed: do not linger as an orphan
                os._exit(1)
            threading.Event().wait(_WATCHDOG_PERIOD_S)

    threading.Thread(target=watch, name="bracing-sweep-watchdog", daemon=True).start()


def _call_point(
    point_fn: Callable[..., Mapping[str, Any]], point: SweepPoint, extra_args: Mapping[str, Any]
) -> dict[str, Any]:
    """Run one point in a worker; every exception becomes a row with status "error"."""
    try:
        result = point_fn(point, **extra_args)
    except Exception as exc:
        return {"status": "error", "reason": _one_line(f"{type(exc).__name__}: {exc}")}
    if not isinstance(result, Mapping):
        return {
            "status": "error",
            "reason": f"the point function returned {type(result).__name__}, expected a dict",
        }
    out = dict(result)
    status = out.get("status")
    out["status"] = _one_line(status) if status else "ok"
    out["reason"] = _one_line(out.get("reason") or "")
    return out


class _ExecutorFailure:
    """A point the executor could not run (not the point function's fault): it is not stored."""

    def __init__(self, message: str) -> None:
        self.message = message


Outcome = dict[str, Any] | _ExecutorFailure


def _run_local(
    todo: Sequence[SweepPoint],
    point_fn: Callable[..., Mapping[str, Any]],
    extra_args: Mapping[str, Any],
    workers: int,
) -> Iterator[tuple[SweepPoint, Outcome]]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    finished = False
    try:
        futures = {executor.submit(_call_point, point_fn, p, extra_args): p for p in todo}
        for future in as_completed(futures):
            try:
                outcome = future.result()
            except BrokenProcessPool:
                raise SweepError(
                    "a worker process died (killed, out of memory, or a crash in native code); "
                    "the finished points are saved, rerun the sweep to resume"
                ) from None
            yield futures[future], outcome
        finished = True
    finally:
        if finished:
            executor.shutdown(wait=True)
        else:  # Ctrl-C, an error, or the consumer stopped: do not wait for running points
            executor.shutdown(wait=False, cancel_futures=True)
            _terminate_workers(executor)


def _terminate_workers(executor: Any) -> None:
    terminate = getattr(executor, "terminate_workers", None)  # Python >= 3.14
    if terminate is not None:
        terminate()
        return
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            process.terminate()


def _run_dask(
    todo: Sequence[SweepPoint],
    point_fn: Callable[..., Mapping[str, Any]],
    extra_args: Mapping[str, Any],
    address: str,
) -> Iterator[tuple[SweepPoint, Outcome]]:
    from distributed import Client, as_completed
    from distributed.scheduler import KilledWorker

    try:
        client = Client(address, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SweepError(
            f"cannot connect to the Dask scheduler at {address}: {_one_line(str(exc))}"
        ) from None
    futures: dict[Any, SweepPoint] = {}
    try:
        token = uuid.uuid4().hex[:8]
        for p in todo:
            future = client.submit(
                _call_point, point_fn, p, extra_args, key=f"bracing-{token}-{p.key}", pure=False
            )
            futures[future] = p
        for future in as_completed(futures, loop=client.loop):
            point = futures.pop(future)
            try:
                outcome: Outcome = future.result()
            except KilledWorker:  # the point took down its worker every time it was retried
                outcome = {
                    "status": "error",
                    "reason": "every Dask worker running this point died (KilledWorker)",
                }
            except Exception as exc:
                outcome = _ExecutorFailure(_one_line(f"{type(exc).__name__}: {exc}"))
            yield point, outcome
    finally:
        if futures:  # Ctrl-C or an error: drop what is still queued on the cluster
            with contextlib.suppress(Exception):
                client.cancel(list(futures))
        client.close()


def run_sweep(
    points: Sequence[SweepPoint],
    point_fn: Callable[..., Mapping[str, Any]],
    store_path: str | os.PathLike[str],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    fields: Sequence[str],
    progress: bool = True,
    extra_args: Mapping[str, Any] | None = None,
    retry_errors: bool = False,
) -> list[dict[str, Any]]:
    """Evaluate ``point_fn`` on every point not yet in the store, writing each row as it finishes.

    Args:
        points: the points, in the order of the returned rows; keys must be unique.
        point_fn: a top-level, importable function ``point_fn(point, **extra_args) -> dict``
            returning result fields and optionally ``status`` (default "ok") and ``reason``.
        store_path: the CSV store; points whose key it holds are not run again.
        workers: local worker processes (default ``os.cpu_count()``); not with ``scheduler``.
        scheduler: ``"tcp://HOST:PORT"`` of a Dask scheduler to run the points on instead. The
            cluster's workers must be able to import ``point_fn``'s module.
        fields: the result fields stored after :data:`BASE_COLUMNS`, fixed for the life of the
            store: the union of what ``point_fn`` may return. Missing fields are stored empty;
            other keys are not stored (with a warning).
        progress: show a progress bar (done/total, time left) on stderr.
        extra_args: keyword arguments passed to every call of ``point_fn`` (picklable).
        retry_errors: run again the points stored with status "error" (their rows are replaced).

    Returns:
        One row per point, old and new, in the order of ``points``: ``key``, ``yd2_m``, ``yc_m``,
        ``zc_m`` [m], ``payload_kg`` [kg], ``status``, ``reason`` ("" when none), then ``fields``.

    Raises:
        InvalidParameter: bad ``workers``, ``scheduler``, ``fields`` or repeated points.
        SweepError: the store is incompatible or locked, or the executor broke down (the finished
            rows are kept; rerunning resumes).
        SweepInterrupted: on Ctrl-C, after cancelling the pending points.
    """
    points = list(points)
    _check_unique(points)
    extra = dict(extra_args or {})
    if scheduler is not None:
        scheduler = parse_scheduler(scheduler, name="`scheduler`")
        if workers is not None:
            raise InvalidParameter(
                "`workers` applies to the local executor; with a scheduler the cluster decides"
            )
    elif workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise InvalidParameter(f"`workers` must be an integer >= 1, got {workers!r}")
    store = ResultStore(store_path, fields)
    unknown_warned: set[str] = set()

    with store:
        done = store.open(drop_status={"error"} if retry_errors else ())
        todo = [p for p in points if p.key not in done]
        if todo and scheduler is None:
            main = sys.modules.get("__main__")
            if getattr(point_fn, "__module__", None) == "__main__" and not getattr(
                main, "__file__", None
            ):
                raise InvalidParameter(
                    "`point_fn` is defined in an interactive session or `python -c`; the worker "
                    "processes cannot import it, define it in a module"
                )
            try:
                pickle.dumps((point_fn, extra))
            except Exception as exc:
                raise InvalidParameter(
                    f"`point_fn` and `extra_args` must be picklable (a top-level function of an "
                    f"importable module): {_one_line(str(exc))}"
                ) from None
        from tqdm import tqdm

        n_total = len(points)
        initial = n_total - len(todo)
        not_ok = sum(1 for p in points if p.key in done and done[p.key]["status"] != "ok")
        failures: list[str] = []
        bar = tqdm(
            total=n_total,
            initial=initial,
            desc="sweep",
            unit="pt",
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
            smoothing=0.1,
            postfix=f"{not_ok} not ok" if not_ok else None,
        )
        outcomes: Iterator[tuple[SweepPoint, Outcome]] = iter(())
        if todo and scheduler is not None:
            outcomes = _run_dask(todo, point_fn, extra, scheduler)
        elif todo:
            n_workers = min(workers or os.cpu_count() or 1, len(todo))
            outcomes = _run_local(todo, point_fn, extra, n_workers)
        try:
            for point, outcome in outcomes:
                if isinstance(outcome, _ExecutorFailure):
                    failures.append(f"{point.key}: {outcome.message}")
                    continue
                extra_keys = set(outcome) - set(fields) - {"status", "reason"} - unknown_warned
                if extra_keys:
                    unknown_warned |= extra_keys
                    warnings.warn(
                        f"the point function returned fields outside `fields`, not stored: "
                        f"{sorted(extra_keys)}",
                        stacklevel=2,
                    )
                done[point.key] = store.append(point, outcome)
                if done[point.key]["status"] != "ok":
                    not_ok += 1
                    bar.set_postfix_str(f"{not_ok} not ok", refresh=False)
                bar.update(1)
        except KeyboardInterrupt:
            raise SweepInterrupted(
                sum(1 for p in points if p.key in done), n_total, store.path
            ) from None
        finally:
            close = getattr(outcomes, "close", None)
            if close is not None:
                close()  # stops the executor: waits when finished, cancels otherwise
            bar.close()
    if failures:
        raise SweepError(
            f"{len(failures)} point(s) could not be run by the executor and were not stored "
            f"(rerun to retry them); first: {failures[0]}"
        )
    return [done[p.key] for p in points]


# --------------------------------------------------------------------------------------------
# Reductions


def _energy(value: Any) -> float | None:
    try:
        e = float(value)
    except (TypeError, ValueError):
        return None
    return e if math.isfinite(e) else None


def optimum_table(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The best brace position of every (centre, payload): minimal ``E_star_J`` among "ok" rows.

    Groups appear in the order of their first row; a tie goes to the first row of the group. Rows
    whose status is not "ok" or whose ``E_star_J`` is missing or not finite are not candidates.

    Returns:
        One dict per group: ``center`` [yc, zc] [m], ``payload_kg`` [kg], ``yd2_opt_m`` [m],
        ``S_opt_m`` = yc - yd2_opt [m] and ``E_min_J`` [J]; the last three are None when the
        group has no candidate.
    """
    table: dict[tuple[float, float, float], dict[str, Any]] = {}
    for row in rows:
        yc, zc, payload = (float(row[c]) for c in ("yc_m", "zc_m", "payload_kg"))
        group = (round(yc, 9), round(zc, 9), round(payload, 9))
        entry = table.setdefault(
            group,
            {
                "center": [yc, zc],
                "payload_kg": payload,
                "yd2_opt_m": None,
                "S_opt_m": None,
                "E_min_J": None,
            },
        )
        energy = _energy(row.get("E_star_J"))
        if row.get("status", "ok") != "ok" or energy is None:
            continue
        if entry["E_min_J"] is None or energy < entry["E_min_J"]:
            yd2 = float(row["yd2_m"])
            entry.update(yd2_opt_m=yd2, S_opt_m=round(yc - yd2, 12), E_min_J=energy)
    return list(table.values())
