"""The resumable result store: an append-only CSV, one durable line per finished point.

Columns: :data:`BASE_COLUMNS` (``key, yd2_m, yc_m, zc_m, payload_kg, status, reason``), then the
sweep's result fields. Every line is flushed and ``fsync``-ed before the next; on opening, a
truncated last line is dropped by rewriting the file atomically (temporary file +
``os.replace``), and an advisory ``flock`` keeps a second sweep from writing the same file.
With a :class:`~bracing.sweep.provenance.Provenance`, the store also keeps a record of the
settings that produced it next to the file and refuses to resume under other settings.
"""

from __future__ import annotations

import contextlib
import csv
import io
import numbers
import os
import re
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bracing import outputs
from bracing.errors import InvalidParameter, OutputRefused
from bracing.errors import one_line as _one_line
from bracing.sweep.errors import ProvenanceMismatch, SweepError
from bracing.sweep.points import SweepPoint
from bracing.sweep.provenance import (
    RECORD,
    Provenance,
    check_provenance,
    provenance_path,
    read_provenance,
    write_provenance,
    write_record_bytes,
)

try:  # advisory locking of the store; absent on Windows, where the lock is skipped
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]


#: The store's leading columns, before the sweep's result fields.
BASE_COLUMNS: tuple[str, ...] = ("key", "yd2_m", "yc_m", "zc_m", "payload_kg", "status", "reason")
_POINT_COLUMNS = ("yd2_m", "yc_m", "zc_m", "payload_kg")
_INT = re.compile(r"[+-]?\d+")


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


def _is_store(path: Path) -> bool:
    """Whether a non-empty file is a store that bracing wrote: its first line is a store's
    header, or (a header cut short by a kill) the start of one: its first two column names at
    least, or less with a provenance record beside it."""
    head = outputs.read_head(path)
    line, newline, _ = head.partition(b"\n")
    base = _format_line(BASE_COLUMNS).rstrip(b"\n")
    if newline:
        return tuple(_parse_line(line)[: len(BASE_COLUMNS)]) == BASE_COLUMNS
    if not (base.startswith(line) or line.startswith(base)):
        return False
    return len(line) >= len(b"key,yd2_m,") or os.path.isfile(provenance_path(path))


#: a sweep store, as :mod:`bracing.outputs` checks it
STORE = outputs.FileKind(f"sweep store header {','.join(BASE_COLUMNS[:3])},...",
                         _is_store)


def check_store(path: str | os.PathLike[str], flag: str = "store") -> Path:
    """Refuse a store path that a sweep may not write; return it resolved (write there).

    Allowed: a missing or empty file, or a store that bracing wrote (its header), with its
    record path ``FILE.provenance.json`` missing, empty or a provenance record; see
    :func:`bracing.outputs.check_file` for what else is refused.

    Raises:
        OutputRefused: naming ``flag``, the path and why.
    """
    real = outputs.check_file(path, STORE, flag)
    outputs.check_file(provenance_path(real), RECORD, flag)
    return real


def _read_bytes(path: Path) -> bytes | None:
    try:
        return outputs.read_head(path, 1 << 24)
    except FileNotFoundError:
        return None


@dataclass
class _Before:
    """What :meth:`ResultStore.open` found, to put back when the run fails."""

    created: bool                      # the store file was made by this open
    made: list[Path]                   # folders made for it
    store: bytes | None = None         # its bytes when it had no rows
    record: bytes | None = None        # its record's bytes (None: no record)
    changed: bool = False              # this open wrote the store


class ResultStore:
    """The append-only CSV of a sweep: one line per finished point, written by the parent.

    Args:
        path: the CSV file; created with its header when missing or empty.
        fields: the result fields, stored after :data:`BASE_COLUMNS` in this order. The set is
            fixed for the life of the file: an existing file must have exactly these columns.
        provenance: what produces the rows. When given, a new store gets a record of it
            (``<path>.provenance.json``) and a store with rows is opened only if its record has
            the same settings. When None, no record is written (a stale record next to a new
            store is removed) and a store with rows is opened only if it has no record.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        fields: Sequence[str],
        provenance: Provenance | None = None,
    ) -> None:
        if provenance is not None and not isinstance(provenance, Provenance):
            raise InvalidParameter(
                f"`provenance` must be a Provenance or None, got {type(provenance).__name__}"
            )
        self.path = Path(path)
        self.provenance = provenance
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
        self._real = self.path  # the file written (symlinks followed), set by open()
        self._record = provenance_path(self.path)  # its record (symlinks followed)
        self._before: _Before | None = None
        self._fresh = False  # the store held no rows when opened
        self._appended = 0
        self._wrote_record = False

    # -- opening, reading back, repairing

    def open(self, *, drop_status: Collection[str] = ()) -> dict[str, dict[str, Any]]:
        """Lock the file, read it back and return its rows by key.

        The file must be missing, empty, or a store that bracing wrote (:func:`check_store`; a
        symlink is followed and the file it points to is written). A truncated last line is
        dropped; rows whose status is in ``drop_status`` (e.g. ``{"error"}`` to retry them) and
        repeated keys are dropped too. Whenever something is dropped the file is rewritten
        atomically, so that it holds exactly the returned rows.

        Raises:
            OutputRefused: the path is not a store that bracing wrote (a user's file, a folder,
                a device, a FIFO, a path under a file), or its record's path is not a record.
            SweepError: another sweep holds the file, its header differs from :attr:`columns`, or
                a line other than the last is malformed.
            ProvenanceMismatch: the file has rows and its provenance record is missing or has
                other settings than :attr:`provenance`, or :attr:`provenance` is None and the
                file has a record (the file is left as it was).
        """
        if self._file is not None:
            raise SweepError(f"{self.path}: the store is already open")
        real = check_store(self.path, "sweep store")
        self._real = real
        self._record = Path(os.path.realpath(provenance_path(real)))
        outputs.remove_stale_temporaries(real)
        outputs.remove_stale_temporaries(self._record)
        try:
            made = outputs.make_parents(real.parent)
            fd, created = outputs.open_regular(real)
        except OSError as exc:
            raise OutputRefused(f"sweep store: cannot write '{self.path}' "
                                f"({exc.strerror or exc})") from None
        handle = os.fdopen(fd, "a+b")  # kept open for appends
        try:
            self._lock(handle)
        except BaseException:
            handle.close()   # the file is another sweep's now: nothing to undo
            raise
        self._before = _Before(created, made)
        try:
            handle.seek(0)
            data = handle.read()
            lines, truncated = _split_lines(data)
            rows, keep, dirty = self._read(lines, drop_status)
            self._fresh = len(lines) <= 1  # nothing computed yet: no settings to protect
            if self._fresh:  # what a failed run puts back
                self._before.store = data
                self._before.record = _read_bytes(self._record)
            self._check_or_write_record()
            if not lines and not truncated:  # new or empty: the header, in this very file
                handle.write(_format_line(self.columns))
                handle.flush()
                os.fsync(handle.fileno())
                self._before.changed = True
            elif dirty or truncated:
                handle = self._rewrite(handle, keep)
                self._before.changed = True
        except BaseException:
            self._restore()   # while the lock is held
            handle.close()
            raise
        self._file = handle
        self._appended = 0
        return rows

    def _check_or_write_record(self) -> None:
        record_path = self._record
        if self.provenance is None:
            if self._fresh:  # a record left by a deleted store would vouch for this one
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(record_path)
                    self._wrote_record = True   # changed: a failed run puts it back
            elif record_path.exists():  # rows appended now would pass for the recorded ones
                raise ProvenanceMismatch(
                    self.path,
                    f"records the settings of its rows in {record_path.name}, and this run "
                    f"gives none to compare (pass `provenance`)",
                    "",
                )
            return
        if self._fresh:
            write_provenance(self._real, self.provenance.record(self._real))
            self._wrote_record = True
            return
        check_provenance(self.path, read_provenance(self._real), self.provenance)

    def _restore(self) -> None:
        """Put back what :meth:`open` found: remove a store (and the folders) it made, else
        the bytes of a store that had no rows; the record as it was."""
        before, self._before = self._before, None
        if before is None:
            return
        real = self._real
        if before.created:
            with contextlib.suppress(OSError):
                os.unlink(real)
            outputs.remove_made(before.made)
        elif before.changed and before.store is not None:
            with contextlib.suppress(OSError), open(real, "r+b") as fh:
                fh.truncate(0)
                fh.write(before.store)
        if self._wrote_record:
            with contextlib.suppress(OSError):
                if before.record is None:
                    os.unlink(self._record)
                else:
                    write_record_bytes(real, before.record)
            self._wrote_record = False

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
        if os.fstat(handle.fileno()).st_ino != os.stat(self._real).st_ino:  # replaced meanwhile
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
        tmp = outputs.temp_path(self._real)
        new = open(tmp, "xb")  # noqa: SIM115 - becomes the append handle
        try:
            if fcntl is not None:
                fcntl.flock(new.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            new.write(_format_line(self.columns))
            new.writelines(lines)
            new.flush()
            os.fsync(new.fileno())
            os.replace(tmp, self._real)
        except BaseException:
            new.close()
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        _fsync_dir(self._real.parent)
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
        self._appended += 1
        return _decode_row(self.columns, cells)

    def discard_if_unused(self) -> bool:
        """Close the store and undo what opening it did when it held no rows then and none was
        appended since, so that a failed first run leaves things as they were: a store this
        run made is deleted (with the record it wrote), one that existed (even empty) keeps
        its bytes and its record. Returns whether the store was undone."""
        if self._file is None or not self._fresh or self._appended:
            return False
        self._restore()   # while the lock is held
        self.close()
        return True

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
    return read_store(path)[1]


def read_store(path: str | os.PathLike[str]) -> tuple[tuple[str, ...], list[dict[str, Any]]]:
    """The columns and the rows of a store (as :func:`read_results`); no columns when empty."""
    lines, _ = _split_lines(Path(path).read_bytes())
    if not lines:
        return (), []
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
    return tuple(columns), rows
