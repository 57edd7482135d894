"""Where robot descriptions come from: ``robots/`` of this project, a URDF path, or an arm of
``example-robot-data`` (``erd:ur5``, ``erd:panda`` or just ``ur5``)."""

from __future__ import annotations

import importlib.metadata as md
import re
from dataclasses import dataclass
from pathlib import Path

from bracing.errors import InvalidURDF
from bracing.resources import data_dir

#: the project's own robots folder (next to the package in a checkout, in the wheel's data)
ROBOTS_DIR = data_dir("robots")

#: example-robot-data (6.0) arms that scenarios may name, relative to
#: ``.../share/example-robot-data/robots``
ERD_ARMS = {
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "z1": "z1_description/urdf/z1.urdf",
}

#: their SRDF files with a ``default`` reference configuration (the IK seed when a scenario
#: gives none); UR's SRDF has no group state
ERD_SRDF = {
    "panda": "panda_description/srdf/panda.srdf",
    "kinova": "kinova_description/srdf/kinova.srdf",
    "xarm7": "xarm_description/srdf/xarm7.srdf",
    "z1": "z1_description/srdf/z1.srdf",
}


@dataclass(frozen=True)
class RobotSource:
    """A resolved robot description.

    Attributes:
        name: what the scenario called it.
        urdf_path: the URDF file.
        package_dirs: folders that ``package://`` mesh URIs are resolved against.
        srdf_path: an SRDF with reference configurations (``default``), or None.
    """

    name: str
    urdf_path: Path
    package_dirs: tuple[Path, ...] = ()
    srdf_path: Path | None = None


def erd_share() -> Path:
    """``<site-packages>/cmeel.prefix/share`` of example-robot-data (the ``package://`` root)."""
    share = Path(str(md.distribution("example-robot-data").locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise InvalidURDF(
            f"robot: example-robot-data is installed but has no robots folder at {share}")
    return share


def _erd_share_or_none() -> Path | None:
    """:func:`erd_share`, or None where example-robot-data is not installed."""
    try:
        return erd_share()
    except (md.PackageNotFoundError, InvalidURDF):
        return None


#: a ``package://NAME/...`` URI in a URDF: NAME is the package
_PACKAGE_URI = re.compile(r"package://([^/\"'<>\s]+)/")


def package_dirs_for(urdf_path: Path) -> tuple[Path, ...]:
    """The folders that the ``package://NAME/...`` URIs of a URDF file given by path resolve
    against, without ``ROS_PACKAGE_PATH``: for each package NAME it names, the nearest folder
    above the URDF that is NAME itself (its parent is the package root) or holds a folder NAME;
    then example-robot-data's share folder (where its URDFs keep their meshes, also for a copy
    of one of its URDFs elsewhere); then the URDF's own folder (relative mesh paths).

    Args:
        urdf_path: the URDF file (absolute).
    """
    try:
        text = urdf_path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = ""
    found: list[Path] = []
    for name in dict.fromkeys(_PACKAGE_URI.findall(text)):
        for folder in urdf_path.parents:
            root = folder.parent if folder.name == name else folder
            if folder.name == name or (folder / name).is_dir():
                if root not in found:
                    found.append(root)
                break
    share = _erd_share_or_none()
    if share is not None and share not in found:
        found.append(share)
    if urdf_path.parent not in found:
        found.append(urdf_path.parent)
    return tuple(found)


def local_robot_names() -> list[str]:
    """Names of the URDFs shipped in ``robots/`` (without ``.urdf``)."""
    return sorted(p.stem for p in ROBOTS_DIR.glob("*.urdf"))


def resolve_robot(spec: str) -> RobotSource:
    """Turn a scenario's ``robot`` field into a file.

    Args:
        spec: a name in ``robots/`` (``planar4r``), a path to a ``.urdf`` file, ``erd:NAME`` or a
            bare example-robot-data arm name (``ur5``, ``panda``).
    """
    local = ROBOTS_DIR / f"{spec}.urdf"
    if local.is_file():
        return RobotSource(spec, local, (ROBOTS_DIR,))
    name = spec[4:] if spec.startswith("erd:") else spec
    if name in ERD_ARMS:
        share = erd_share()
        path = share / "example-robot-data" / "robots" / ERD_ARMS[name]
        if not path.is_file():
            raise InvalidURDF(
                f"robot: example-robot-data has no file {ERD_ARMS[name]} for '{name}'")
        srdf = share / "example-robot-data" / "robots" / ERD_SRDF[name] if name in ERD_SRDF \
            else None
        return RobotSource(name, path, (share,), srdf if srdf is not None and srdf.is_file()
                           else None)
    path = Path(spec).expanduser()
    if path.suffix.lower() == ".urdf" or path.exists():
        if not path.is_file():
            raise InvalidURDF(f"robot: URDF file '{spec}' does not exist")
        urdf = path.resolve()
        return RobotSource(spec, urdf, package_dirs_for(urdf))
    allowed = ", ".join(local_robot_names() + [f"erd:{k}" for k in ERD_ARMS])
    raise InvalidURDF(
        f"robot: unknown robot '{spec}'; allowed: {allowed}, or a path to a .urdf file")
