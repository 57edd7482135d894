"""Where the project's data folders are: ``robots/``, ``scenarios/`` and ``maps/``, and the
packaged files found by name from any folder.

In a checkout (and an editable install) they sit next to the package; a wheel carries copies
under ``bracing/_data/`` (installed by ``CMakeLists.txt``), so a non-editable ``pip install``
finds the embedded arm, the scenarios and the brace maps too.
"""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent

#: the data folders, each with the suffix of its files
DATA_KINDS = {"robots": ".urdf", "scenarios": ".toml", "maps": ".parquet"}


def data_root() -> Path:
    """The folder that holds ``robots/``, ``scenarios/`` and ``maps/`` (the checkout, or the
    wheel's ``bracing/_data``): what the packaged scenarios' relative paths are relative to."""
    packaged = _PACKAGE / "_data"
    if packaged.is_dir():
        return packaged
    return _PACKAGE.parent


def data_dir(name: str) -> Path:
    """The folder ``name`` (``"robots"``, ``"scenarios"`` or ``"maps"``) of this installation."""
    return data_root() / name


def packaged_file(kind: str, spec: str | os.PathLike[str]) -> Path | None:
    """The packaged file of ``kind`` (a key of :data:`DATA_KINDS`) that ``spec`` names, or None.

    ``spec`` may be a name (``case_a_z0.5``), a file name (``case_a_z0.5.parquet``) or a path
    relative to the data root as the checkout spells it (``maps/case_a_z0.5.parquet``); an
    absolute path is never a packaged file.
    """
    text = os.fspath(spec)
    if not text or Path(text).is_absolute():
        return None
    folder, suffix = data_dir(kind), DATA_KINDS[kind]
    for cand in (data_root() / text, folder / text, folder / f"{text}{suffix}"):
        try:
            if cand.is_file() and cand.resolve().is_relative_to(folder.resolve()):
                return cand
        except (OSError, ValueError):   # a NUL byte, a name too long
            continue
    return None


def find_file(kind: str, spec: str | os.PathLike[str]) -> Path:
    """A file given as a path (absolute, or relative to the working folder), else the packaged
    file of ``kind`` that ``spec`` names (:func:`packaged_file`), else ``spec`` as a path (the
    caller's "no such file" names it)."""
    path = Path(spec).expanduser()
    if path.is_file():
        return path
    return packaged_file(kind, spec) or path
