"""Where a command may write: the ownership rules of every output path, in one module.

A command writes a path only when it is missing, empty, or was written by `bracing`; anything
else is refused with :class:`~bracing.errors.OutputRefused` (one line, exit status 2) and left
exactly as it was. Every command checks its output paths with :func:`check_file` or
:func:`check_folder` before it computes anything, and writes through :func:`write_file` or
:func:`write_folder`, which check again and then replace the target in one step.

How an output proves that `bracing` wrote it (its *marker*):

- a run folder (``simulate --out``, ``reproduce --out``): :data:`MANIFEST`, which lists every
  file the run wrote with its size and SHA-256. The folder is replaced only when it holds exactly
  those files, unchanged; a folder with anything else (a user's note, a subfolder, an edited
  file) is refused, naming the first such file, and kept whole. A folder of an older `bracing`,
  written before manifests existed, counts as a run's only when it holds exactly the files such
  a run wrote (see :data:`RUN` and :data:`REPRODUCTION`; docs/assumptions.md, row 37);
- an HTML page: ``<meta name="generator" content="bracing ...">`` in its first 4 KiB;
- a PNG: a ``tEXt`` chunk ``Software`` whose text starts with ``bracing``;
- a Parquet file: the key-value metadata ``generator`` = ``bracing ...`` (or ``bracing.map``,
  which every brace map holds);
- a TOML scenario (``bracing pose --write``): its first line ``# generator: bracing ...``;
- a sweep store: its header and provenance record (:data:`bracing.sweep.store.STORE`).

Paths are resolved first: a symlink is followed, the rules apply to what it points to, and that
is what gets written (the link stays a link). Refused besides a file or folder that bracing did
not write: a folder where a file is expected and the reverse, a device, a FIFO, a socket, a path
under a file, a symlink loop, the current folder or one holding it, and a place where no file
can be made (probed by creating and removing a temporary file, so ``/proc/x`` fails at once).

Temporaries are named ``.NAME.bracing-tmp.PID.HEX`` (``.old`` added for a folder being
replaced), sit next to their target, and are locked (``flock``) while written. A failed write
removes its own; the next write of the same target removes those a killed run left: only names
of this form, owned by this user, older than this process and not locked by a live writer.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import secrets
import shutil
import stat
import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from bracing import __version__
from bracing.errors import OutputRefused

try:  # advisory locks on temporaries; absent on Windows, where stale ones are never removed
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

#: what every output says produced it (HTML generator, PNG Software, Parquet metadata)
GENERATOR = f"bracing {__version__}"
#: the record of a run folder's files
MANIFEST = "bracing-manifest.json"
#: the manifest's ``format`` field
MANIFEST_FORMAT = "bracing-outputs/1"
#: what names a temporary: ``.NAME`` + TEMP_TAG + ``PID.HEX`` (+ ``.old``)
TEMP_TAG = ".bracing-tmp."
_TEMP_TAIL = re.compile(r"\d+\.[0-9a-f]{8}(\.old)?")
_NAME_CHARS = 180              # of NAME in a temporary's name (NAME_MAX is 255)
_STARTED = time.time()         # temporaries younger than this process are never removed
_UMASK = os.umask(0)
os.umask(_UMASK)
_HEAD_BYTES = 4096
_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_O_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_O_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_O_DIRECTORY = getattr(os, "O_DIRECTORY", 0)


# --------------------------------------------------------------------------- output kinds
@dataclass(frozen=True)
class FileKind:
    """A kind of output file and the marker that proves `bracing` wrote one.

    Attributes:
        marker: the marker, as a message names it.
        proves: whether a non-empty regular file holds the marker (reads it, never follows a
            link, never blocks).
    """

    marker: str
    proves: Callable[[Path], bool]


@dataclass(frozen=True)
class FolderKind:
    """A kind of output folder (written whole, with a manifest).

    Attributes:
        command: the command that writes it, recorded in the manifest.
        legacy: for a folder without a manifest (an older `bracing`'s) whose entries are
            given sorted: None when it is exactly what such a run wrote, else (the first entry
            that is not, why).
    """

    command: str
    legacy: Callable[[Path, list[str]], tuple[str, str] | None]


def read_head(path: Path, n: int = _HEAD_BYTES) -> bytes:
    """The first ``n`` bytes of a regular file (b"" for anything else), without following a
    symlink or blocking on a FIFO."""
    fd = os.open(path, os.O_RDONLY | _O_NOFOLLOW | _O_NONBLOCK | _O_CLOEXEC)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            return b""
        chunks, size = [], 0
        while size < n:
            chunk = os.read(fd, n - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def _html_is_ours(path: Path) -> bool:
    return re.search(rb'<meta name="generator" content="bracing[ "]', read_head(path)) is not None


def _png_is_ours(path: Path) -> bool:
    data = read_head(path, 1 << 16)
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        return False
    i = 8
    while i + 8 <= len(data):
        n, kind = struct.unpack(">I4s", data[i:i + 8])
        if kind in (b"IDAT", b"IEND"):
            return False
        if kind == b"tEXt":
            key, _, text = data[i + 8:i + 8 + n].partition(b"\0")
            if key == b"Software" and text.startswith(b"bracing"):
                return True
        i += 12 + n
    return False


def _parquet_is_ours(path: Path) -> bool:
    if read_head(path, 4) != b"PAR1":
        return False
    import pyarrow.parquet as pq

    try:
        meta = pq.read_metadata(path).metadata or {}
    except Exception:  # pyarrow raises ArrowInvalid, OSError, ...
        return False
    return meta.get(b"generator", b"").startswith(b"bracing") or b"bracing.map" in meta


def _toml_is_ours(path: Path) -> bool:
    return read_head(path, 64).startswith(TOML_MARKER.encode())


#: the first line of a TOML file bracing writes (a scenario of ``bracing pose --write``)
TOML_MARKER = "# generator: bracing"

HTML = FileKind('<meta name="generator" content="bracing ..."> in its head',
                _html_is_ours)
PNG = FileKind('"Software: bracing ..." chunk', _png_is_ours)
PARQUET = FileKind('"generator: bracing ..." metadata', _parquet_is_ours)
TOML = FileKind(f'first line "{TOML_MARKER} ..."', _toml_is_ours)
#: an output file of any other kind: only a missing or empty file may be written
NEW_FILE = FileKind("marker of bracing", lambda path: False)


def _json_object(path: Path, limit: int = 1 << 24) -> dict[str, Any] | None:
    try:
        data = json.loads(read_head(path, limit))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


#: the files of a run folder (``bracing simulate --out``) before manifests existed
RUN_FILES = ("scenario.json", "summary.json", "timeseries.csv")


def _legacy_run(folder: Path, entries: list[str]) -> tuple[str, str] | None:
    for name in entries:
        if name not in RUN_FILES:
            return name, "which no bracing run wrote"
        if not stat.S_ISREG(os.lstat(folder / name).st_mode):
            return name, "which is not a file that bracing wrote"
    missing = [n for n in RUN_FILES if n not in entries]
    if missing:
        return entries[0], f"but no {missing[0]}, so it is not a run folder that bracing wrote"
    summary = _json_object(folder / "summary.json")
    if summary is None or not {"energy_J", "stop_reason", "sim_time_s"} <= set(summary):
        return "summary.json", "which is not a summary that bracing wrote"
    scenario = _json_object(folder / "scenario.json")
    if scenario is None or not {"robot", "braces", "duration_s"} <= set(scenario):
        return "scenario.json", "which is not a scenario that bracing wrote"
    if not read_head(folder / "timeseries.csv", 64).startswith(b"t,"):
        return "timeseries.csv", "which is not a time series that bracing wrote"
    return None


#: the names of the files ``bracing reproduce`` wrote before manifests existed
_REPRODUCE_NAME = re.compile(r"(fig\d\d[\w.+-]*|optimum_summary|beyond_\w+)\.png|replay_\w+\.html"
                             r"|report\.md|results\.json")


def _legacy_reproduction(folder: Path, entries: list[str]) -> tuple[str, str] | None:
    for name in entries:
        if not _REPRODUCE_NAME.fullmatch(name):
            return name, "which no bracing run wrote"
        if not stat.S_ISREG(os.lstat(folder / name).st_mode):
            return name, "which is not a file that bracing wrote"
    for name in ("results.json", "report.md"):
        if name not in entries:
            return entries[0], f"but no {name}, so it is not a folder that bracing wrote"
    results = _json_object(folder / "results.json", 1 << 28)
    if results is None or not {"energy", "settings", "assumptions"} <= set(results):
        return "results.json", "which is not the results that bracing wrote"
    return None


RUN = FolderKind("simulate", _legacy_run)
REPRODUCTION = FolderKind("reproduce", _legacy_reproduction)


# --------------------------------------------------------------------------------- checks
def _describe(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISREG(mode):
        return "a file"
    return "not a regular file"


def _resolve(path: str | os.PathLike[str], flag: str) -> tuple[Path, str]:
    """(the absolute path with every symlink followed, how messages show ``path``)."""
    text = os.fspath(path)
    if not str(text).strip():
        raise OutputRefused(f"{flag}: must be a path, got {text!r}")
    given = Path(text).expanduser()
    try:
        real = Path(os.path.realpath(given))
    except (OSError, ValueError) as exc:   # a NUL byte, a name too long
        raise OutputRefused(f"{flag}: cannot use {text!r} ({exc})") from None
    shown = f"'{text}'"
    if given.is_symlink():
        shown += f" (a symlink to '{real}')"
    if real.is_symlink():
        raise OutputRefused(f"{flag}: {shown} is a symlink that points to itself in a loop")
    return real, shown


def _nearest_folder(real: Path, shown: str, flag: str) -> Path:
    """The nearest existing folder above ``real``; refuses a path under a file."""
    parent = real.parent
    while not os.path.lexists(parent):
        parent = parent.parent
    if not parent.is_dir():
        raise OutputRefused(f"{flag}: {shown} is inside '{parent}', which is a file, not a folder")
    return parent


def _probe(folder: Path, name: str, flag: str) -> None:
    """Refuse a folder where no file can be made (permissions, a read-only or virtual file
    system such as /proc): create and remove a temporary file in it, named for ``name``."""
    try:
        path, fd = _temp_file(folder / name)
    except OSError as exc:
        raise OutputRefused(f"{flag}: cannot write into '{folder}' "
                            f"({exc.strerror or exc})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(path)


def _stat(real: Path, shown: str, flag: str) -> os.stat_result | None:
    try:
        return os.stat(real)
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        _nearest_folder(real, shown, flag)
        raise OutputRefused(f"{flag}: {shown} is inside a file, not a folder") from None
    except OSError as exc:
        raise OutputRefused(f"{flag}: cannot use {shown} ({exc.strerror or exc})") from None


def check_file(path: str | os.PathLike[str], kind: FileKind, flag: str = "output") -> Path:
    """Refuse an output file that may not be written; return it resolved (write there).

    Allowed: a missing file (its folders are made when written), an empty regular file, or a
    regular file holding ``kind``'s marker, in a folder where a file can be made.

    Raises:
        OutputRefused: naming ``flag``, the path and why.
    """
    real, shown = _resolve(path, flag)
    st = _stat(real, shown, flag)
    if st is None:
        _probe(_nearest_folder(real, shown, flag), real.name, flag)
        return real
    if not stat.S_ISREG(st.st_mode):
        raise OutputRefused(f"{flag}: {shown} is {_describe(st.st_mode)}, not a file that "
                            f"bracing wrote; give a new file name")
    if st.st_size:
        try:
            ours = kind.proves(real)
        except OSError:
            ours = False
        if not ours:
            raise OutputRefused(
                f"{flag}: {shown} is a file that bracing did not write (no {kind.marker}); "
                f"give a new file name or delete it")
    _probe(real.parent, real.name, flag)
    return real


def _files_under(folder: Path) -> Iterator[tuple[str, os.stat_result]]:
    """Every entry under ``folder`` that is not a folder holding entries (relative path, lstat),
    sorted; symlinks are entries, never followed."""
    for name in sorted(os.listdir(folder)):
        p = folder / name
        st = os.lstat(p)
        if stat.S_ISDIR(st.st_mode) and os.listdir(p):
            for rel, sub in _files_under(p):
                yield f"{name}/{rel}", sub
        else:
            yield name, st


def _sha256(path: Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _read_manifest(path: Path) -> dict[str, Any] | None:
    data = _json_object(path)
    if (data is None or data.get("format") != MANIFEST_FORMAT
            or not isinstance(data.get("files"), dict)):
        return None
    return data


def _foreign_entry(folder: Path, kind: FolderKind) -> tuple[str, str] | None:
    """(the first entry of ``folder`` that no bracing run wrote, why), or None."""
    entries = sorted(os.listdir(folder))
    if not entries:
        return None
    if MANIFEST not in entries:
        return kind.legacy(folder, entries)
    manifest = _read_manifest(folder / MANIFEST)
    if manifest is None:
        return MANIFEST, "which is not a manifest that bracing wrote"
    files = manifest["files"]
    for rel, st in _files_under(folder):
        if rel == MANIFEST:
            continue
        entry = files.get(rel)
        if not isinstance(entry, dict) or not stat.S_ISREG(st.st_mode):
            return rel, "which no bracing run wrote"
        if st.st_size != entry.get("bytes") or _sha256(folder / rel) != entry.get("sha256"):
            return rel, f"which was changed after bracing wrote it (see {MANIFEST})"
    return None


def check_folder(path: str | os.PathLike[str], kind: FolderKind, flag: str = "out_dir"
                 ) -> Path:
    """Refuse an output folder that may not be replaced; return it resolved (write there).

    Allowed: a missing folder, an empty one, or one a run of ``kind`` wrote (its manifest lists
    exactly its files, unchanged; or, without a manifest, ``kind.legacy`` accepts it), in a
    folder where a file can be made. The current folder and those holding it are refused.

    Raises:
        OutputRefused: naming ``flag``, the folder and the first entry that is not a run's.
    """
    real, shown = _resolve(path, flag)
    try:
        here: Path | None = Path.cwd().resolve()
    except OSError:   # the current folder was deleted: it cannot be the output
        here = None
    if here is not None and (real == here or real in here.parents):
        raise OutputRefused(f"{flag}: {shown} is the current folder or holds it; give a folder "
                            "of its own (it is replaced whole)")
    st = _stat(real, shown, flag)
    if st is None:
        _probe(_nearest_folder(real, shown, flag), real.name, flag)
        return real
    if not stat.S_ISDIR(st.st_mode):
        raise OutputRefused(f"{flag}: {shown} exists and is {_describe(st.st_mode)}, not a "
                            "folder; give a new folder")
    try:
        foreign = _foreign_entry(real, kind)
    except OSError as exc:
        raise OutputRefused(f"{flag}: cannot read {shown} ({exc.strerror or exc})") from None
    if foreign is not None:
        name, why = foreign
        raise OutputRefused(f"{flag}: {shown} holds '{name}', {why}; a run replaces its folder "
                            "whole, so move that away or give another folder")
    _probe(real.parent, real.name, flag)
    return real


# ---------------------------------------------------------------------------- temporaries
def _temp_prefix(target: Path) -> str:
    return f".{target.name[:_NAME_CHARS]}{TEMP_TAG}"


def temp_path(target: Path, suffix: str = "") -> Path:
    """A new temporary name next to ``target`` (``.NAME.bracing-tmp.PID.HEX``)."""
    return target.parent / f"{_temp_prefix(target)}{os.getpid()}.{secrets.token_hex(4)}{suffix}"


def _lock(fd: int) -> None:
    """Lock a temporary this run made (best effort: where the file system has no ``flock``,
    :func:`remove_stale_temporaries` sees every temporary as in use and keeps it)."""
    if fcntl is not None:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


def _temp_file(target: Path) -> tuple[Path, int]:
    """A new, locked temporary file next to ``target``: (its path, the fd holding the lock)."""
    while True:
        path = temp_path(target)
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _O_CLOEXEC, 0o600)
        except FileExistsError:
            continue
        _lock(fd)
        return path, fd


def _temp_dir(target: Path) -> tuple[Path, int]:
    """A new, locked temporary folder next to ``target``: (its path, the fd holding the lock)."""
    while True:
        path = temp_path(target)
        try:
            os.mkdir(path, 0o700)
        except FileExistsError:
            continue
        try:
            fd = os.open(path, os.O_RDONLY | _O_DIRECTORY | _O_CLOEXEC)
            _lock(fd)
        except OSError:
            shutil.rmtree(path, ignore_errors=True)
            raise
        return path, fd


def _remove_if_stale(path: Path) -> bool:
    try:
        st = os.lstat(path)
        is_dir = stat.S_ISDIR(st.st_mode)
        if not (is_dir or stat.S_ISREG(st.st_mode)) or st.st_mtime >= _STARTED:
            return False
        if hasattr(os, "getuid") and st.st_uid != os.getuid():
            return False
        if fcntl is None:  # pragma: no cover - no way to see a live writer
            return False
        fd = os.open(path, os.O_RDONLY | _O_NOFOLLOW | _O_NONBLOCK | _O_CLOEXEC
                     | (_O_DIRECTORY if is_dir else 0))
    except OSError:
        return False
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:   # a live writer holds it
            return False
        if is_dir:
            shutil.rmtree(path, ignore_errors=True)
        else:
            os.unlink(path)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def remove_stale_temporaries(target: str | os.PathLike[str]) -> list[str]:
    """Remove the temporaries of ``target`` that a killed run left (see the module docstring);
    returns their names."""
    target = Path(target)
    prefix = _temp_prefix(target)
    try:
        names = [n for n in os.listdir(target.parent) if n.startswith(prefix)]
    except OSError:
        return []
    return [n for n in sorted(names) if _TEMP_TAIL.fullmatch(n[len(prefix):])
            and _remove_if_stale(target.parent / n)]


def make_parents(folder: Path) -> list[Path]:
    """Make ``folder`` and the folders above it that are missing; returns those made, deepest
    first (for :func:`remove_made`)."""
    missing = []
    p = folder
    while not os.path.lexists(p):
        missing.append(p)
        p = p.parent
    for d in reversed(missing):
        with contextlib.suppress(FileExistsError):
            os.mkdir(d)
    return missing


def remove_made(folders: list[Path]) -> None:
    """Remove the folders :func:`make_parents` made, where they are still empty."""
    for d in folders:
        with contextlib.suppress(OSError):
            os.rmdir(d)


# --------------------------------------------------------------------------------- writing
@contextlib.contextmanager
def write_file(path: str | os.PathLike[str], kind: FileKind, flag: str = "output"
               ) -> Iterator[Path]:
    """Yield a temporary path; when the block succeeds the file written there replaces
    ``path`` (resolved; see :func:`check_file`) in one step, with the mode of a new file.
    Otherwise it is removed, with the folders made for it: the file is whole or untouched.

    Raises:
        OutputRefused: ``path`` may not be written, or writing it failed (an OSError).
    """
    real = check_file(path, kind, flag)
    shown = f"'{os.fspath(path)}'"
    remove_stale_temporaries(real)
    made: list[Path] = []
    tmp: Path | None = None
    fd = -1
    try:
        try:
            made = make_parents(real.parent)
            tmp, fd = _temp_file(real)
            yield tmp
            check_file(path, kind, flag)      # nothing else took the name meanwhile
            os.chmod(tmp, 0o666 & ~_UMASK)
            os.replace(tmp, real)
        except OSError as exc:
            raise OutputRefused(f"{flag}: cannot write {shown} ({exc.strerror or exc})") from None
        tmp = None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            remove_made(made)
        if fd >= 0:
            os.close(fd)


def write_manifest(folder: Path, kind: FolderKind) -> Path:
    """Write :data:`MANIFEST` into ``folder``: every regular file in it, with size and
    SHA-256."""
    files = {rel: {"bytes": st.st_size, "sha256": _sha256(folder / rel)}
             for rel, st in _files_under(folder)
             if rel != MANIFEST and stat.S_ISREG(st.st_mode)}
    record = {"format": MANIFEST_FORMAT, "generator": GENERATOR, "command": kind.command,
              "created_utc": datetime.now(UTC).isoformat(timespec="seconds"), "files": files}
    path = folder / MANIFEST
    path.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    return path


def _swap(tmp: Path, real: Path) -> None:
    """Put the folder ``tmp`` at ``real``; an earlier folder there goes away."""
    try:
        os.rename(tmp, real)   # ``real`` missing or an empty folder: one step
        return
    except OSError as exc:
        if not os.path.isdir(real) or isinstance(exc, NotADirectoryError):
            raise
    old = temp_path(real, ".old")
    fd = os.open(real, os.O_RDONLY | _O_DIRECTORY | _O_CLOEXEC)
    try:
        _lock(fd)       # a run that cleans temporaries meanwhile leaves this one alone
        os.rename(real, old)
        try:
            os.rename(tmp, real)
        except BaseException:
            os.rename(old, real)
            raise
        shutil.rmtree(old, ignore_errors=True)
    finally:
        os.close(fd)


@contextlib.contextmanager
def write_folder(path: str | os.PathLike[str], kind: FolderKind, flag: str = "out_dir"
                 ) -> Iterator[Path]:
    """Yield a temporary folder that replaces ``path`` (resolved; see :func:`check_folder`)
    only if the block succeeds, with a :data:`MANIFEST` of its files written last. Otherwise it
    is removed, with the folders made for it: the folder is whole or untouched.

    Raises:
        OutputRefused: ``path`` may not be replaced (checked before and again after the block),
            or writing it failed. What the block raises passes unchanged.
    """
    real = check_folder(path, kind, flag)
    shown = f"'{os.fspath(path)}'"
    remove_stale_temporaries(real)
    made: list[Path] = []
    tmp: Path | None = None
    fd = -1
    try:
        try:
            made = make_parents(real.parent)
            tmp, fd = _temp_dir(real)
        except OSError as exc:
            raise OutputRefused(f"{flag}: cannot write {shown} ({exc.strerror or exc})") from None
        yield tmp
        try:
            write_manifest(tmp, kind)
            os.chmod(tmp, 0o777 & ~_UMASK)
            check_folder(path, kind, flag)     # nothing foreign arrived while the run went on
            _swap(tmp, real)
        except OSError as exc:
            raise OutputRefused(f"{flag}: cannot write {shown} ({exc.strerror or exc})") from None
        tmp = None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            remove_made(made)
        if fd >= 0:
            os.close(fd)


def open_regular(path: Path) -> tuple[int, bool]:
    """Open ``path`` (resolved) to read and append, making it when missing: (fd, made now).
    Never follows a symlink, never opens a device or a FIFO.

    Raises:
        OutputRefused: ``path`` is not a regular file (it changed since it was checked).
    """
    flags = os.O_RDWR | os.O_APPEND | _O_NOFOLLOW | _O_CLOEXEC
    try:
        return os.open(path, flags | os.O_CREAT | os.O_EXCL, 0o666), True
    except FileExistsError:
        pass
    fd = os.open(path, flags | _O_NONBLOCK)
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        raise OutputRefused(f"'{path}' is {_describe(mode)}, not a file that bracing wrote")
    if _O_NONBLOCK and hasattr(os, "set_blocking"):
        os.set_blocking(fd, True)
    return fd, False
