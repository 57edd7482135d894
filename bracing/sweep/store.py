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
import uuid
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

from bracing.errors import InvalidParameter
from bracing.errors import one_line as _one_line
from bracing.sweep.errors import ProvenanceMismatch, SweepError
from bracing.sweep.points import SweepPoint
from bracing.sweep.provenance import (
    Provenance,
    check_provenance,
    provenance_path,
    read_provenance,
    write_provenance,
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
        self._fresh = False  # the store held no rows when opened
        self._appended = 0
        self._wrote_record = False

    # -- opening, reading back, repairing

    def open(self, *, drop_status: Collection[str] = ()) -> dict[str, dict[str, Any]]:
        """Lock the file, read it back and return its rows by key.

        A truncated last line is dropped; rows whose status is in ``drop_status`` (e.g.
        ``{"error"}`` to retry them) and repeated keys are dropped too. Whenever something is
        dropped the file is rewritten atomically, so that it holds exactly the returned rows.

        Raises:
            SweepError: another sweep holds the file, its header differs from :attr:`columns`, or
                a line other than the last is malformed.
            ProvenanceMismatch: the file has rows and its provenance record is missing or has
                other settings than :attr:`provenance`, or :attr:`provenance` is None and the
                file has a record (the file is left as it was).
        """
        if self._file is not None:
            raise SweepError(f"{self.path}: the store is already open")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        existed, locked = self.path.exists(), False
        handle = open(self.path, "a+b")  # noqa: SIM115 - kept open for appends
        try:
            self._lock(handle)
            locked = True
            handle.seek(0)
            lines, truncated = _split_lines(handle.read())
            rows, keep, dirty = self._read(lines, drop_status)
            self._fresh = len(lines) <= 1  # nothing computed yet: no settings to protect
            self._check_or_write_record()
            if not lines:  # new, empty, or only a partial header
                dirty = True
            if dirty or truncated:
                handle = self._rewrite(handle, keep)
        except BaseException:
            handle.close()
            if not existed and locked:  # this run created the file: leave nothing behind
                with contextlib.suppress(OSError):
                    os.unlink(self.path)
            raise
        self._file = handle
        self._appended = 0
        return rows

    def _check_or_write_record(self) -> None:
        record_path = provenance_path(self.path)
        if self.provenance is None:
            if self._fresh:  # a record left by a deleted store would vouch for this one
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(record_path)
            elif record_path.exists():  # rows appended now would pass for the recorded ones
                raise ProvenanceMismatch(
                    self.path,
                    f"records the settings of its rows in {record_path.name}, and this run "
                    f"gives none to compare (pass `provenance`)",
                    "",
                )
            return
        if self._fresh:
            write_provenance(self.path, self.provenance.record(self.path))
            self._wrote_record = True
            return
        check_provenance(self.path, read_provenance(self.path), self.provenance)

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
        self._appended += 1
        return _decode_row(self.columns, cells)

    def discard_if_unused(self) -> bool:
        """Close the store and delete it (and the record this store wrote) when it held no rows
        when opened and none was appended since: a failed first run leaves no file behind.
        Returns whether the files were deleted."""
        if self._file is None or not self._fresh or self._appended:
            return False
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        if self._wrote_record:
            with contextlib.suppress(OSError):
                os.unlink(provenance_path(self.path))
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
