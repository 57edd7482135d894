"""The arms one can use, and which of their frames suit a brace point and a hand
(``bracing robots``).

The arms: the URDFs embedded in ``robots/`` and the example-robot-data arms that a scenario may
name (:data:`bracing.robots.ERD_ARMS`); any other URDF is described by its path.

The candidate frames follow one heuristic (docs/assumptions.md, row 51), read from the URDF's
kinematic tree alone:

- **the arm's chain** runs from the base to the deepest joint (most joints above it; the first
  in the URDF's order on a tie). A gripper is not part of it: a last joint whose name says
  ``finger`` or ``gripper``, or two or more last joints on one link (a gripper's fingers), end
  the chain at the joint that carries them;
- **hand candidates** are the link and tool frames that the chain's last joint carries, the
  deepest first (a tool frame such as UR's ``tool0`` or Panda's ``panda_hand_tcp`` before the
  flange link it hangs from), those named for a finger or a sensor (camera, range finder,
  accelerometer, ...) last, the payload's frame (``payload``) left out;
- **brace candidates** are the link and marker frames carried by the middle of the chain: its
  joints after the first and before the last (the paper braces link 2 of 4), or the first
  joint's for a two-joint chain.

They are suggestions to start from, not checks: any frame (or a point on any link,
``LINK+[x,y,z]``) may be named.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from bracing.errors import BracingError, InvalidURDF
from bracing.model import DEFAULT_PAYLOAD_FRAME, RobotModel, joint_kinds, quiet_stderr
from bracing.robots import ERD_ARMS, ROBOTS_DIR, erd_share, local_robot_names, resolve_robot

#: words in a last joint's name that make it a gripper's, not the arm's
GRIPPER_WORDS = ("finger", "gripper")
#: words in a frame's name that make it a poor hand candidate (listed last): a finger, a sensor
OFF_HAND_WORDS = ("finger", "camera", "range", "accelerometer", "imu", "sensor", "laser")
#: the most candidates listed per kind
MAX_CANDIDATES = 6


@dataclass(frozen=True)
class RobotInfo:
    """What ``bracing robots`` tells of one arm.

    Attributes:
        name: how a scenario's ``robot`` (or ``--robot``) names it.
        source: ``embedded`` (robots/), ``example-robot-data`` or ``file`` (a URDF path).
        urdf: the URDF file.
        joint_names, joint_kinds: the moving joints (n,) and their kinds (revolute,
            continuous, prismatic).
        chain: the arm's chain of joints (see the module docstring).
        brace_candidates, hand_candidates: frame names (see the module docstring).
        planar_axis: the common joint axis (3,) when the arm moves in a plane, else None.
        error: why the arm cannot be used as it is (a floating base, a frame missing), or "".
    """

    name: str
    source: str
    urdf: str
    joint_names: tuple[str, ...] = ()
    joint_kinds: tuple[str, ...] = ()
    chain: tuple[str, ...] = ()
    brace_candidates: tuple[str, ...] = ()
    hand_candidates: tuple[str, ...] = ()
    planar_axis: tuple[float, ...] | None = None
    error: str = ""
    kinds: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The record as plain JSON data."""
        return {"name": self.name, "source": self.source, "urdf": self.urdf,
                "joints": len(self.joint_names), "kinds": dict(self.kinds),
                "joint_names": list(self.joint_names), "joint_kinds": list(self.joint_kinds),
                "chain": list(self.chain), "planar_axis": (None if self.planar_axis is None
                                                           else list(self.planar_axis)),
                "brace_candidates": list(self.brace_candidates),
                "hand_candidates": list(self.hand_candidates), "error": self.error}


def _depth(model: pin.Model, joint: int) -> int:
    d = 0
    while joint > 0:
        joint, d = int(model.parents[joint]), d + 1
    return d


def arm_chain(model: pin.Model) -> list[int]:
    """The arm's chain of joint ids, base first (see the module docstring)."""
    children: dict[int, list[int]] = {}
    for j in range(1, model.njoints):
        children.setdefault(int(model.parents[j]), []).append(j)
    leaves = {j for j in range(1, model.njoints) if j not in children}

    def is_gripper(j: int) -> bool:
        if j not in leaves:
            return False
        name = str(model.names[j]).lower()
        siblings = [s for s in children.get(int(model.parents[j]), []) if s in leaves]
        return any(w in name for w in GRIPPER_WORDS) or len(siblings) >= 2

    arm = [j for j in range(1, model.njoints) if not is_gripper(j)] or [1]
    last = max(arm, key=lambda j: (_depth(model, j), -j))
    chain = []
    while last > 0:
        chain.append(last)
        last = int(model.parents[last])
    return chain[::-1]


def _frames_on(model: pin.Model, joints: list[int]) -> list[pin.Frame]:
    kinds = (pin.FrameType.BODY, pin.FrameType.OP_FRAME)
    return [f for f in model.frames if f.parentJoint in joints and f.type in kinds]


def _frame_depth(model: pin.Model, fid: int) -> int:
    d = 0
    while fid > 0 and model.frames[fid].parentFrame != fid:
        fid, d = int(model.frames[fid].parentFrame), d + 1
    return d


def candidates(model: pin.Model) -> tuple[list[str], list[str]]:
    """(brace candidates, hand candidates): frame names (see the module docstring)."""
    chain = arm_chain(model)
    middle = chain[1:-1] if len(chain) >= 3 else chain[:-1]
    ids = {f.name: i for i, f in enumerate(model.frames)}
    on_hand = [f.name for f in _frames_on(model, chain[-1:]) if f.name != DEFAULT_PAYLOAD_FRAME]

    def off_hand(name: str) -> bool:
        return any(w in name.lower() for w in OFF_HAND_WORDS)

    hand = sorted(dict.fromkeys(on_hand),
                  key=lambda n: (off_hand(n), -_frame_depth(model, ids[n]), -ids[n]))
    brace = list(dict.fromkeys(f.name for f in _frames_on(model, middle)))
    return brace[:MAX_CANDIDATES], hand[:MAX_CANDIDATES]


def _source_of(spec: str, urdf: Path) -> str:
    if urdf.parent == ROBOTS_DIR.resolve() or urdf.parent == ROBOTS_DIR:
        return "embedded"
    return "example-robot-data" if spec.removeprefix("erd:") in ERD_ARMS else "file"


def describe(spec: str) -> RobotInfo:
    """What ``bracing robots`` tells of the robot ``spec`` (a name, ``erd:NAME`` or a path).

    Raises:
        BracingError: ``spec`` names no robot (unknown name, no such file), or its URDF does
            not parse (an arm that parses but cannot be used has ``error`` set instead).
    """
    src = resolve_robot(spec)
    base = RobotInfo(spec, _source_of(spec, src.urdf_path), str(src.urdf_path))
    try:
        with quiet_stderr():
            model = pin.buildModelFromUrdf(str(src.urdf_path))
    except (ValueError, RuntimeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InvalidURDF(f"robot: URDF '{spec}' does not parse: {first}") from None
    names = tuple(str(model.names[j]) for j in range(1, model.njoints))
    chain = tuple(str(model.names[j]) for j in arm_chain(model)) if model.njoints > 1 else ()
    brace, hand = candidates(model) if model.njoints > 1 else ([], [])
    fields: dict[str, Any] = {**base.__dict__, "joint_names": names, "chain": chain,
                              "brace_candidates": tuple(brace), "hand_candidates": tuple(hand)}
    try:
        kinds = joint_kinds(model, src.name)
        fields.update(joint_kinds=kinds, kinds={k: kinds.count(k) for k in dict.fromkeys(kinds)})
        if not hand:
            raise BracingError("no frame moves with the arm's last joint")
        axis = RobotModel(src, hand[0]).planar_axis()
        fields["planar_axis"] = None if axis is None else tuple(float(a) + 0.0 for a in
                                                                np.round(axis, 12))
    except BracingError as exc:
        fields["error"] = str(exc).removeprefix("robot: ")
    return RobotInfo(**fields)


def catalogue() -> list[RobotInfo]:
    """Every embedded arm and every example-robot-data arm a scenario may name (those of an
    example-robot-data that is not installed with the error saying so)."""
    out = [describe(n) for n in local_robot_names()]
    share: Path | None = None
    with contextlib.suppress(Exception):
        share = erd_share()
    for name in ERD_ARMS:
        if share is None:
            out.append(RobotInfo(name, "example-robot-data", "",
                                 error="example-robot-data is not installed"))
            continue
        if (ROBOTS_DIR / f"{name}.urdf").is_file():   # an embedded arm of the same name wins
            continue
        out.append(describe(name))
    return out
