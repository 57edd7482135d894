"""What produced a sweep store: a provenance record next to the CSV, checked on every resume.

A store ``sweep.csv`` has a sidecar ``sweep.csv.provenance.json`` (written atomically when the
store is new, while the store's lock is held). It holds:

- ``settings``: what the rows depend on, compared on every resume. A resume whose settings
  differ is refused with a one-line :class:`~bracing.sweep.errors.ProvenanceMismatch` that names
  the first difference. For ``bracing sweep`` (:func:`sweep_provenance`): the bracing version,
  the point function, the engine, the resolved scenario (after the ``--set`` overrides, without
  its name and description, the fields that each point sets marked ``"<swept>"``) and its
  SHA-256, the robot and the SHA-256 of its URDF text. Two ``--set`` lists, or two scenario
  files, that give the same scenario are the same settings; the grid itself may grow.
- ``notes``: recorded, not compared: the scenario's name, the overrides as given, the URDF path.
- ``format``, ``store``, ``created_utc``, ``bracing_version``.

A store with rows but no record (made before records existed, or by :func:`run_sweep` without
``provenance``) is refused too: its settings are unknown.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bracing.errors import InvalidParameter
from bracing.outputs import FileKind, read_head, temp_path
from bracing.sweep.errors import ProvenanceMismatch, SweepError

try:  # the lock on a record's temporary file; absent on Windows
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

if TYPE_CHECKING:
    from bracing.sweep.points import SweepPoint

#: Appended to the store's file name to name its provenance record.
PROVENANCE_SUFFIX = ".provenance.json"
#: The record's ``format`` field.
FORMAT = "bracing-sweep-provenance/1"
#: The value of a scenario field that every sweep point sets (yd2, centre, payload).
SWEPT = "<swept>"
#: The scenario fields that say nothing about the physics (left out of the identity).
_COSMETIC_FIELDS = ("name", "description")


def provenance_path(store_path: str | os.PathLike[str]) -> Path:
    """The record of a store: ``sweep.csv`` -> ``sweep.csv.provenance.json``."""
    path = Path(store_path)
    return path.with_name(path.name + PROVENANCE_SUFFIX)


def _plain(value: Any, what: str) -> Any:
    """``value`` as JSON reads it back (tuples become lists); refuses what JSON cannot hold."""
    try:
        return json.loads(json.dumps(value, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise InvalidParameter(f"`{what}` must be JSON data (finite numbers): {exc}") from None


def sha256_of(data: Any) -> str:
    """SHA-256 of JSON data in a canonical form (sorted keys, no spaces)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class Provenance:
    """What a sweep's rows depend on.

    Attributes:
        settings: JSON data compared on every resume; any difference refuses the resume.
        notes: JSON data recorded for the reader and not compared.
    """

    settings: Mapping[str, Any]
    notes: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("settings", "notes"):
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise InvalidParameter(f"`{name}` must be a mapping, got {type(value).__name__}")
            object.__setattr__(self, name, _plain(dict(value), name))

    def record(self, store_path: str | os.PathLike[str]) -> dict[str, Any]:
        """The JSON record written next to the store."""
        from bracing import __version__

        return {
            "format": FORMAT,
            "store": Path(store_path).name,
            "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "bracing_version": __version__,
            "settings": dict(self.settings),
            "notes": dict(self.notes),
        }


# --------------------------------------------------------------------------------------------
# Reading and writing records


def read_provenance(store_path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The provenance record of a store, or None when it has none.

    Raises:
        SweepError: the record exists but is not a provenance record.
    """
    path = provenance_path(store_path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    try:
        record = json.loads(text)
    except json.JSONDecodeError as exc:
        why = f"not JSON: {exc}"
    else:
        if (
            isinstance(record, dict)
            and record.get("format") == FORMAT
            and isinstance(record.get("settings"), dict)
        ):
            return record
        why = f"expected format {FORMAT!r}"
    raise SweepError(
        f"{path}: not a provenance record ({why}); delete it and {Path(store_path).name}, or "
        f"write to another file"
    )


def _is_record(path: Path) -> bool:
    """Whether a non-empty file is a provenance record (JSON with :data:`FORMAT`)."""
    try:
        record = json.loads(read_head(path, 1 << 24))
    except ValueError:
        return False
    return isinstance(record, dict) and record.get("format") == FORMAT


#: a provenance record, as :mod:`bracing.outputs` checks it before one is written
RECORD = FileKind(f'"format": "{FORMAT}"', _is_record)


def write_record_bytes(store_path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` as the record of a store atomically (a locked temporary file named as
    :func:`bracing.outputs.temp_path` names them, fsync, ``os.replace``)."""
    path = Path(os.path.realpath(provenance_path(store_path)))   # a symlinked record stays one
    tmp = temp_path(path)
    try:
        with open(tmp, "xb") as handle:
            if fcntl is not None:
                fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
            os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def write_provenance(store_path: str | os.PathLike[str], record: Mapping[str, Any]) -> Path:
    """Write the record of a store atomically (:func:`write_record_bytes`)."""
    return write_record_bytes(store_path, (json.dumps(record, indent=2) + "\n").encode("utf-8"))


# --------------------------------------------------------------------------------------------
# Comparing records


_ABSENT = object()


def _is_leaf(value: Any) -> bool:
    """Tables and lists of tables are walked into; numbers, strings and vectors are leaves."""
    if isinstance(value, dict):
        return False
    return not (isinstance(value, list) and any(isinstance(v, dict) for v in value))


def first_difference(
    old: Any, new: Any, path: tuple[str, ...] = ()
) -> tuple[tuple[str, ...], Any, Any] | None:
    """The first leaf where ``old`` and ``new`` differ, in ``new``'s order: (path, old, new);
    a missing entry is reported as ``_ABSENT``. None when they are equal."""
    if _is_leaf(old) or _is_leaf(new) or type(old) is not type(new):
        return None if old == new else (path, old, new)
    if isinstance(new, dict):
        keys = [*new, *(k for k in old if k not in new)]
        pairs = [(str(k), old.get(k, _ABSENT), new.get(k, _ABSENT)) for k in keys]
    else:
        n = max(len(old), len(new))
        pairs = [
            (
                str(i),
                old[i] if i < len(old) else _ABSENT,
                new[i] if i < len(new) else _ABSENT,
            )
            for i in range(n)
        ]
    for key, a, b in pairs:
        found = first_difference(a, b, (*path, key))
        if found is not None:
            return found
    return None


def _text(value: Any) -> str:
    if value is _ABSENT:
        return "nothing"
    if value == SWEPT:
        return "(set by each point)"
    if isinstance(value, str):
        return value
    return json.dumps(value)


def _describe(path: tuple[str, ...], old: Any, new: Any, recorded: Mapping[str, Any],
              notes: Mapping[str, Any]) -> tuple[str, str]:
    """(what the store was made with, what this run has) for a difference in the settings."""
    head, rest = path[0], ".".join(path[1:])
    if head == "bracing_version":
        return f"bracing {_text(old)}", _text(new)
    if head == "point_function":
        return f"the point function {_text(old)}", _text(new)
    if head == "robot_urdf_sha256":
        robot = recorded.get("settings", {}).get("robot", "the robot")
        return (
            f"a URDF of {robot} whose SHA-256 is {_text(old)[:12]}",
            f"{_text(new)[:12]} (the URDF changed)",
        )
    if head == "scenario" and rest:
        made, now = f"{rest}={_text(old)}", _text(new)
        old_name = recorded.get("notes", {}).get("scenario_name")
        new_name = notes.get("scenario_name")
        if old_name and new_name and old_name != new_name:
            return f"scenario {old_name} ({made})", f"{new_name} ({rest}={now})"
        return made, now
    return f"{'.'.join(path)}={_text(old)}", _text(new)


def check_provenance(
    store_path: str | os.PathLike[str], recorded: Mapping[str, Any] | None, provenance: Provenance
) -> None:
    """Refuse to resume a store whose record is missing or differs from ``provenance``.

    Raises:
        ProvenanceMismatch: naming the first difference (or the missing record).
    """
    path = Path(store_path)
    if recorded is None:
        raise ProvenanceMismatch(
            path,
            f"has rows but no provenance record ({provenance_path(path).name}: made by an older "
            f"bracing or without one), so the settings of its rows are unknown",
            "",
        )
    found = first_difference(recorded["settings"], dict(provenance.settings))
    if found is None:
        return
    made_with, this_run = _describe(*found, recorded=recorded, notes=provenance.notes)
    raise ProvenanceMismatch(path, made_with, this_run)


# --------------------------------------------------------------------------------------------
# The provenance of `bracing sweep`


def _mark_swept(a: Any, b: Any) -> Any:
    """``a`` with every leaf that differs from ``b`` replaced by :data:`SWEPT`."""
    if _is_leaf(a) or _is_leaf(b) or type(a) is not type(b):
        return a if a == b else SWEPT
    if isinstance(a, dict):
        return {k: _mark_swept(v, b.get(k, _ABSENT)) for k, v in a.items()}
    return [_mark_swept(v, b[i] if i < len(b) else _ABSENT) for i, v in enumerate(a)]


def urdf_sha256(robot: str) -> tuple[str, Path]:
    """SHA-256 of the URDF text of a scenario's ``robot`` field, and the file's path."""
    from bracing.robots import resolve_robot

    path = resolve_robot(robot).urdf_path
    return hashlib.sha256(path.read_bytes()).hexdigest(), path


def sweep_provenance(
    scenario: str,
    overrides: Sequence[str] = (),
    *,
    engine: str = "native",
    point_fn: Callable[..., Any] | None = None,
    point_overrides: Callable[[SweepPoint], Sequence[str]] | None = None,
) -> Provenance:
    """The provenance of a sweep of ``scenario`` with ``overrides`` (see the module docstring).

    Args:
        scenario: a scenario name or file, as for :func:`bracing.load_scenario`.
        overrides: the ``KEY=VALUE`` overrides applied after each point's own.
        engine: the simulation engine, ``"native"`` or ``"python"``.
        point_fn: the point function (recorded by module and name), if any.
        point_overrides: the overrides that make a point (default
            :meth:`bracing.sweep.SweepPoint.overrides`); the fields they set are recorded as
            :data:`SWEPT` unless ``overrides`` fixes them.

    Raises:
        ScenarioError, InvalidURDF: the scenario or its robot does not load.
    """
    from bracing import __version__
    from bracing.scenario import load_scenario
    from bracing.sweep.points import SweepPoint

    if point_overrides is None:
        point_overrides = SweepPoint.overrides
    # two different points: the fields where their scenarios differ are the swept ones
    a, b = SweepPoint(0.25, (0.75, 0.45), 0.1), SweepPoint(0.35, (0.85, 0.55), 0.3)
    sc = load_scenario(scenario, [*point_overrides(a), *overrides])
    data_a = _plain(sc.to_dict(), "scenario")
    sc_b = load_scenario(scenario, [*point_overrides(b), *overrides])
    data_b = _plain(sc_b.to_dict(), "scenario")
    identity = _mark_swept(data_a, data_b)
    for name in _COSMETIC_FIELDS:
        identity.pop(name, None)
    urdf_hash, urdf_path = urdf_sha256(sc.robot)
    settings: dict[str, Any] = {"bracing_version": __version__}
    if point_fn is not None:
        settings["point_function"] = f"{point_fn.__module__}:{point_fn.__qualname__}"
    settings.update(
        engine=engine,
        scenario=identity,
        scenario_sha256=sha256_of(identity),
        robot=sc.robot,
        robot_urdf_sha256=urdf_hash,
    )
    notes = {
        "scenario": scenario,
        "scenario_name": sc.name,
        "overrides": list(overrides),
        "robot_urdf": str(urdf_path),
    }
    return Provenance(settings, notes)
