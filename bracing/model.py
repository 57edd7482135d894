"""The robot: a Pinocchio model loaded from a URDF, with its hand frame, brace points and payload
(Sec. 2.1 and 4.1 of the paper).

Pinocchio supplies M(q), h(q, dq) + g(q), frame Jacobians and the classical drift terms; the motor
inertia J_m of Eq. 20 is carried as the model's ``armature`` so that ``crba`` returns M + J_m.

Two parts, as Crocoddyl splits a model from its data: :class:`ParsedRobot` is the URDF parsed
once with its frames (shared by the runs of a study, never changed), and :class:`RobotModel` is
one run's robot, its payload and armature given as values on its own copy of the model.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from bracing.errors import InvalidFrame, InvalidParameter, InvalidURDF, SingularBrace
from bracing.robots import RobotSource, resolve_robot

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: the frame that carries the payload when a scenario names none (else the hand point)
DEFAULT_PAYLOAD_FRAME = "payload"


@dataclass(frozen=True)
class BracePointSpec:
    """Where a brace point sits on the robot.

    Either an existing frame (``frame``), or a point on a link given by the link name and an
    offset [m] in that link's frame (``link`` and ``point_m``).
    """

    frame: str | None = None
    link: str | None = None
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def label(self) -> str:
        name = self.frame if self.frame is not None else self.link
        if self.link is None and not any(self.point_m):
            return str(name)
        return f"{name}+{[float(v) for v in self.point_m]}"


def _frame_names(model: pin.Model) -> list[str]:
    seen: list[str] = []
    for f in model.frames:
        if f.name not in seen and f.name != "universe":
            seen.append(f.name)
    return seen


@contextlib.contextmanager
def quiet_stderr() -> Iterator[None]:
    """Silence what C++ libraries (urdfdom) write to file descriptor 2 while parsing."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no real stderr (captured): nothing to hide
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _number(element: Any, attr: str, where: str, default: float = 0.0) -> float:
    """A numeric attribute of a URDF element (``default`` when absent)."""
    text = element.get(attr) if element is not None else None
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise InvalidURDF(f"robot: URDF does not parse: {where} {attr}={text!r} is not a "
                          "number") from None


def _inertials(links: dict[str, Any]) -> dict[str, tuple[float, np.ndarray]]:
    """(mass [kg], inertia tensor (3, 3) [kg·m^2]) of every link element with an inertial."""
    out = {}
    for name, link in links.items():
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = _number(inertial.find("mass"), "value", f"link '{name}' mass")
        el = inertial.find("inertia")
        c = {k: _number(el, k, f"link '{name}' inertia") for k in
             ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        out[name] = (mass, np.array([[c["ixx"], c["ixy"], c["ixz"]],
                                     [c["ixy"], c["iyy"], c["iyz"]],
                                     [c["ixz"], c["iyz"], c["izz"]]]))
    return out


def urdf_inertials(xml: str) -> dict[str, tuple[float, np.ndarray]]:
    """(mass [kg], inertia (3, 3) [kg·m^2]) of every link of a URDF text that has an inertial."""
    import xml.etree.ElementTree as ET

    return _inertials({str(el.get("name")): el for el in ET.fromstring(xml).findall("link")})


def check_urdf_inertias(xml: str, allow_zero: Sequence[str] = ()) -> None:
    """Reject physically impossible bodies that urdfdom and Pinocchio accept (pitfall 11).

    Every ``<inertial>`` must have a mass > 0 kg (``allow_zero`` links may have mass 0) and a
    positive semi-definite inertia tensor [kg·m^2] that satisfies the triangle inequality; every
    joint must name links that exist. Read with the standard library's XML parser (yourdfpy
    reads the same fields, 0.4 s slower to import: tests/test_model.py holds the two together).
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise InvalidURDF(f"robot: URDF does not parse: {exc}") from None
    if root.tag != "robot":
        raise InvalidURDF(f"robot: URDF does not parse: root element is <{root.tag}>, not <robot>")
    links = {str(el.get("name")): el for el in root.findall("link")}
    moved_by: dict[str, str] = {}
    for joint in root.findall("joint"):
        jname = joint.get("name")
        for role in ("parent", "child"):
            el = joint.find(role)
            lname = el.get("link") if el is not None else None
            if lname not in links:
                raise InvalidURDF(
                    f"robot: URDF does not parse: joint '{jname}' names {role} link "
                    f"'{lname}', which does not exist")
        moved_by[str(joint.find("child").get("link"))] = joint.get("type", "")  # type: ignore[union-attr]
    # a massless marker link (tool0, ee_link of the UR arms) is fine when a fixed joint or
    # nothing at all holds it: it only adds a frame. A moving joint needs a body with mass.
    for name, (mass, inertia) in _inertials(links).items():
        if not np.isfinite(mass):
            raise InvalidURDF(f"robot: link '{name}' has a non-finite mass")
        massless_ok = name in allow_zero or moved_by.get(str(name), "fixed") == "fixed"
        if mass < 0 or (mass == 0 and not massless_ok):
            raise InvalidURDF(f"robot: link '{name}' has mass {mass} kg; a link mass must be > 0")
        if not np.all(np.isfinite(inertia)):
            raise InvalidURDF(f"robot: link '{name}' has a non-finite inertia tensor")
        eig = np.linalg.eigvalsh(inertia)
        tol = 1e-9 * max(1.0, float(np.abs(eig).max()))
        if eig.min() < -tol:
            raise InvalidURDF(
                f"robot: link '{name}' inertia tensor is not positive semi-definite "
                f"(eigenvalues {np.round(eig, 9).tolist()} kg·m^2)")
        if eig.max() > eig.sum() - eig.max() + tol:
            raise InvalidURDF(f"robot: link '{name}' inertia violates the triangle inequality")


#: Pinocchio joint types an arm may have, by kind: one degree of freedom each
_REVOLUTE = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")
_CONTINUOUS = ("JointModelRUBX", "JointModelRUBY", "JointModelRUBZ",
               "JointModelRevoluteUnboundedUnaligned")
_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")
_FLOATING = {"JointModelFreeFlyer": "floating (6 degrees of freedom)",
             "JointModelPlanar": "planar (3 degrees of freedom)",
             "JointModelSpherical": "spherical (3 degrees of freedom)",
             "JointModelSphericalZYX": "spherical (3 degrees of freedom)",
             "JointModelTranslation": "a 3-D translation"}


def configuration(model: pin.Model, theta: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration q (nq,) of joint angles theta (nv,) [rad or m]: a continuous
    joint (nq = 2, nv = 1) has q = (cos theta, sin theta), every other joint q = theta."""
    theta = np.asarray(theta, dtype=float)
    if model.nq == model.nv:
        return theta.copy()
    q = np.empty(model.nq)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 2 and jm.nv == 1:
            q[jm.idx_q], q[jm.idx_q + 1] = np.cos(theta[jm.idx_v]), np.sin(theta[jm.idx_v])
        else:
            q[jm.idx_q:jm.idx_q + jm.nq] = theta[jm.idx_v:jm.idx_v + jm.nv]
    return q


def joint_kinds(model: pin.Model, robot_name: str) -> tuple[str, ...]:
    """``revolute``, ``continuous`` or ``prismatic`` per joint (one degree of freedom each).

    A continuous joint has Pinocchio coordinates (cos theta, sin theta); the simulation moves
    its angle theta. Floating bases and multi-degree-of-freedom joints are refused.
    """
    kinds = []
    for j in range(1, model.njoints):
        short = model.joints[j].shortname()
        if short in _REVOLUTE:
            kinds.append("revolute")
        elif short in _CONTINUOUS:
            kinds.append("continuous")
        elif short in _PRISMATIC:
            kinds.append("prismatic")
        elif short in _FLOATING:
            raise InvalidURDF(
                f"robot: joint '{model.names[j]}' of '{robot_name}' is {_FLOATING[short]}: a "
                "floating or mobile base is not supported; bracing needs a fixed-base arm "
                "(fix the base in the URDF, or lock that joint with locked_joints)")
        else:
            raise InvalidURDF(
                f"robot: joint '{model.names[j]}' of '{robot_name}' has the type {short}; "
                "allowed: revolute, continuous and prismatic joints (lock the others with "
                "locked_joints)")
    return tuple(kinds)


def _read_urdf(src: RobotSource) -> str:
    try:
        return src.urdf_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InvalidURDF(f"robot: cannot read {src.urdf_path}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise InvalidURDF(f"robot: {src.urdf_path} is not a URDF (not UTF-8 text)") from None


def _load_model(src: RobotSource, payload_frame: str | None, locked_joints: Sequence[str],
                load_visuals: bool) -> tuple[pin.Model, pin.GeometryModel | None]:
    """The checked URDF as a Pinocchio model (locked joints removed), its reference
    configurations from the SRDF, and its visual geometry when asked."""
    xml = _read_urdf(src)
    check_urdf_inertias(xml, allow_zero=(payload_frame or DEFAULT_PAYLOAD_FRAME,))  # urdfdom prints
    try:
        with quiet_stderr():
            model = pin.buildModelFromXML(xml)
    except (ValueError, RuntimeError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InvalidURDF(f"robot: URDF '{src.name}' does not parse: {msg}") from None
    if src.srdf_path is not None:
        with contextlib.suppress(Exception), quiet_stderr():
            pin.loadReferenceConfigurations(model, str(src.srdf_path), False)

    def visuals(m: pin.Model) -> pin.GeometryModel:
        return pin.buildGeomFromUrdf(m, str(src.urdf_path), pin.GeometryType.VISUAL,
                                     package_dirs=[str(p) for p in src.package_dirs])

    if not locked_joints:
        return model, (visuals(model) if load_visuals else None)
    ids = []
    for jn in locked_joints:
        if not model.existJointName(jn):
            names = [n for n in model.names[1:]]
            raise InvalidFrame(f"locked_joints: no joint '{jn}'; joints are {names}")
        ids.append(model.getJointId(jn))
    q_lock = pin.neutral(model)
    if load_visuals:
        reduced, vis = pin.buildReducedModel(model, visuals(model), ids, q_lock)
        return reduced, vis
    return pin.buildReducedModel(model, ids, q_lock), None


def frame_id(model: pin.Model, name: str, field: str, robot_name: str | None = None) -> int:
    """The id of the frame called ``name``. Several frames may share a name (a fixed joint and
    the link it holds, as the Z1's ``gripperStator``: both at the link's origin): the link's
    (BODY) frame is taken then; where no single BODY frame is among them, the error lists the
    kinds to tell apart.

    Raises:
        InvalidFrame: one line naming ``field``: no such frame (the frames listed), or a
            name that several frames share without one link among them.
    """
    robot = robot_name if robot_name is not None else model.name
    if not isinstance(name, str) or not model.existFrame(name):
        raise InvalidFrame(
            f"{field}: no frame '{name}' in robot '{robot}'; frames are {_frame_names(model)}")
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if len(ids) == 1:
        return ids[0]
    bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    if len(bodies) == 1:
        return bodies[0]
    kinds = ", ".join(f"{model.frames[i].type.name} on joint "
                      f"'{model.names[model.frames[i].parentJoint]}'" for i in ids)
    raise InvalidFrame(f"{field}: {len(ids)} frames of robot '{robot}' are called '{name}' "
                       f"({kinds}) and none is the one link of that name; name a frame of its "
                       "own (or a link with LINK+[x,y,z])")


def _frame_id(model: pin.Model, robot_name: str, name: str, field: str) -> int:
    return frame_id(model, name, field, robot_name)


def _hand_frame(model: pin.Model, robot_name: str, hand_frame: str,
                hand_point_m: Sequence[float]) -> int:
    """The hand point's frame id; a non-zero offset adds the frame ``hand_point``."""
    fid = _frame_id(model, robot_name, hand_frame, "hand_frame")
    offset = np.asarray(hand_point_m, dtype=float)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise InvalidParameter(f"hand.point_m: need 3 finite numbers in m, got {hand_point_m}")
    if np.any(offset != 0.0):
        hf = model.frames[fid]
        fid = int(model.addFrame(pin.Frame(
            "hand_point", hf.parentJoint, fid, hf.placement * pin.SE3(np.eye(3), offset),
            pin.FrameType.OP_FRAME)))
    if model.frames[fid].parentJoint == 0:
        raise InvalidFrame(f"hand_frame: '{hand_frame}' is on the fixed base; no joint moves it")
    return fid


def _brace_frame(model: pin.Model, robot_name: str, spec: BracePointSpec, k: int) -> int:
    """The frame id of brace point k (r_i of Eq. 3): an existing frame, or a frame added on a
    link at an offset [m]."""
    if (spec.frame is None) == (spec.link is None):
        raise InvalidParameter(f"braces[{k}]: give either 'frame' or 'link' (with 'point_m')")
    offset = np.asarray(spec.point_m, dtype=float)
    if offset.shape != (3,) or not np.all(np.isfinite(offset)):
        raise InvalidParameter(
            f"braces[{k}].point_m: need 3 finite numbers in m, got {list(spec.point_m)}")
    if spec.frame is not None:
        fid = _frame_id(model, robot_name, spec.frame, f"braces[{k}].frame")
        if np.any(offset != 0.0):   # a point offset from an existing frame
            ff = model.frames[fid]
            fid = model.addFrame(pin.Frame(
                f"brace{k}_{spec.frame}", ff.parentJoint, fid,
                ff.placement * pin.SE3(np.eye(3), offset), pin.FrameType.OP_FRAME))
    else:
        assert spec.link is not None
        bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        if spec.link not in bodies:
            raise InvalidFrame(
                f"braces[{k}].link: no link '{spec.link}' in robot '{robot_name}'; "
                f"links are {bodies}")
        parent = model.getFrameId(spec.link, pin.FrameType.BODY)
        pf = model.frames[parent]
        place = pf.placement * pin.SE3(np.eye(3), offset)
        fid = model.addFrame(pin.Frame(f"brace{k}_{spec.link}", pf.parentJoint, parent, place,
                                       pin.FrameType.OP_FRAME))
    if model.frames[fid].parentJoint == 0:
        raise SingularBrace(
            f"braces[{k}]: brace point '{spec.label}' is on the fixed base; no joint moves it")
    return int(fid)


def _check_braces(model: pin.Model, hand_frame: str, hand_fid: int,
                  specs: Sequence[BracePointSpec], fids: Sequence[int]) -> None:
    hand = model.frames[hand_fid]
    for k, fid in enumerate(fids):
        frame = model.frames[fid]
        if fid == hand_fid or (frame.parentJoint == hand.parentJoint and np.allclose(
                frame.placement.translation, hand.placement.translation)):
            raise InvalidFrame(
                f"braces[{k}].frame: brace point '{specs[k].label}' is the hand "
                f"frame '{hand_frame}'; the hand and the brace points must differ")
    if len(set(fids)) != len(fids):
        raise InvalidFrame("braces: the same brace point is listed twice")


@dataclass(frozen=True, eq=False)
class ParsedRobot:
    """A URDF arm parsed once, with the frames of its hand and brace points: the part of a
    robot that many runs share (``bracing.simulation.cached_robot``). Nothing changes it after
    it is built; each :class:`RobotModel` works on its own copy of :attr:`model`.

    Attributes:
        source: where the URDF came from.
        model: the Pinocchio model without payload (the payload joint's body alone) and
            without armature; read-only by convention (copy it to change it).
        visual_model: its visual geometry (for the replay), or None.
        joint_kinds: ``revolute``, ``continuous`` or ``prismatic`` per joint (n,).
        reference_q: the SRDF's reference configuration ``default`` [rad], or None.
        hand_frame: the hand frame's name; hand_fid: the hand point's frame id.
        brace_specs, brace_fids: the brace points and their frame ids (p,).
        payload_fid: the frame of the payload point mass.
        payload_joint: the joint whose body carries the payload.
        payload_placement: the payload point in that joint's frame.
        base_inertia: that joint's body without any payload (the URDF's payload link
            removed; pitfall 1 of the notes: fixed links merge into their joint's body).
    """

    source: RobotSource
    model: pin.Model
    visual_model: pin.GeometryModel | None
    joint_kinds: tuple[str, ...]
    reference_q: np.ndarray | None
    hand_frame: str
    hand_fid: int
    brace_specs: tuple[BracePointSpec, ...]
    brace_fids: tuple[int, ...]
    payload_fid: int
    payload_joint: int
    payload_placement: pin.SE3
    base_inertia: pin.Inertia

    @property
    def n(self) -> int:
        """Number of joints n (= nv) [-]."""
        return int(self.model.nv)


def parse_robot(
    source: RobotSource | str,
    hand_frame: str,
    braces: Sequence[BracePointSpec] = (),
    payload_frame: str | None = None,
    locked_joints: Sequence[str] = (),
    load_visuals: bool = False,
    hand_point_m: Sequence[float] = (0.0, 0.0, 0.0),
) -> ParsedRobot:
    """Parse a URDF arm (the arguments of :class:`RobotModel`).

    Raises:
        InvalidURDF, InvalidFrame, InvalidParameter, SingularBrace: one line naming the field.
    """
    src = resolve_robot(source) if isinstance(source, str) else source
    model, visual_model = _load_model(src, payload_frame, locked_joints, load_visuals)
    _check_axes(model, model.createData(), src.name)
    kinds = joint_kinds(model, src.name)
    if model.nv < 1:
        raise InvalidURDF(f"robot: '{src.name}' has no moving joint")
    rc = model.referenceConfigurations
    reference_q = np.array(rc["default"], dtype=float) if "default" in rc else None
    hand_fid = _hand_frame(model, src.name, hand_frame, hand_point_m)
    specs = tuple(braces)
    fids = tuple(_brace_frame(model, src.name, spec, k) for k, spec in enumerate(specs))
    _check_braces(model, hand_frame, hand_fid, specs, fids)
    if payload_frame is None:   # the conventional frame if there is one, else the hand point
        payload_fid = (frame_id(model, DEFAULT_PAYLOAD_FRAME, "payload_frame", src.name)
                       if model.existFrame(DEFAULT_PAYLOAD_FRAME) else hand_fid)
    else:
        payload_fid = _frame_id(model, src.name, payload_frame, "payload_frame")
    frame = model.frames[payload_fid]
    holder = payload_fid
    # the URDF inertia of a fixed link is recorded on its FIXED_JOINT frame (pitfall 1)
    if frame.type == pin.FrameType.BODY and \
            model.frames[frame.parentFrame].type == pin.FrameType.FIXED_JOINT:
        holder = frame.parentFrame
    hf = model.frames[holder]
    joint = int(hf.parentJoint)
    base = model.inertias[joint] - hf.placement.act(hf.inertia)
    model.inertias[joint] = base   # the template carries no payload
    return ParsedRobot(src, model, visual_model, kinds, reference_q, hand_frame, hand_fid, specs,
                       fids, payload_fid, joint, hf.placement.copy(), base)


def _check_axes(model: pin.Model, data: pin.Data, robot_name: str) -> None:
    """Refuse a joint whose axis is zero (``<axis xyz="0 0 0"/>``): it turns or slides nothing,
    its column of every Jacobian is zero, and no plane of motion or task is defined by it."""
    pin.computeJointJacobians(model, data, pin.neutral(model))
    for j in range(1, model.njoints):
        jm = model.joints[j]
        col = pin.getJointJacobian(model, data, j, LWA)[:, jm.idx_v]
        if not np.linalg.norm(col) > 1e-12:
            raise InvalidURDF(
                f"robot: joint '{model.names[j]}' of '{robot_name}' has a zero axis (its <axis "
                "xyz> has no length), so it moves nothing; give it a direction, or lock it with "
                "locked_joints")


class RobotModel:
    """A URDF arm with a hand frame, brace points, a payload point mass and motor armature,
    all given as values: its Pinocchio model is its own (a copy of the parsed one), so runs
    never share mutable state.

    Args:
        source: a :class:`RobotSource` or a robot spec (see :func:`bracing.robots.resolve_robot`).
        hand_frame: name of the hand frame (the task point of Eq. 24, r_4 in the paper).
        braces: the brace points (p of them, p >= 0), r_i of Eq. 3.
        payload_frame: frame at which the payload point mass sits; ``None``: the frame named
            ``payload`` when the robot has one, else the hand point.
        locked_joints: joint names to lock at their neutral value (e.g. gripper fingers).
        load_visuals: also load the visual geometry (for the replay).
        hand_point_m: offset [m] of the hand point in the hand frame (a pen tip held by a tool
            flange); a non-zero offset adds the frame ``hand_point``.
        payload_kg: the payload point mass M [kg] at the payload frame, >= 0 (the URDF's own
            payload link is replaced by it).
        armature: the motor inertia J_m (n,) [kg·m^2] of Eq. 20 on each joint (so that ``crba``
            gives M + J_m); None: none.
    """

    def __init__(
        self,
        source: RobotSource | str,
        hand_frame: str,
        braces: Sequence[BracePointSpec] = (),
        payload_frame: str | None = None,
        locked_joints: Sequence[str] = (),
        load_visuals: bool = False,
        hand_point_m: Sequence[float] = (0.0, 0.0, 0.0),
        *,
        payload_kg: float = 0.0,
        armature: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        parsed = parse_robot(source, hand_frame, braces, payload_frame, locked_joints,
                             load_visuals, hand_point_m)
        self._setup(parsed, payload_kg, armature)

    @classmethod
    def from_parsed(cls, parsed: ParsedRobot, payload_kg: float = 0.0,
                    armature: Sequence[float] | np.ndarray | None = None) -> RobotModel:
        """A robot of an already parsed URDF, with its own model (a copy and its Data, about
        0.1 ms for the 4-link arm, no reparse)."""
        robot = cls.__new__(cls)
        robot._setup(parsed, payload_kg, armature)
        return robot

    def with_values(self, payload_kg: float | None = None,
                    armature: Sequence[float] | np.ndarray | None = None) -> RobotModel:
        """A new robot of the same URDF and frames with another payload [kg] and/or armature
        [kg·m^2] (the others as this robot's); this robot is left as it is."""
        return RobotModel.from_parsed(
            self.parsed, self.payload_kg if payload_kg is None else payload_kg,
            self.armature if armature is None else armature)

    def _setup(self, parsed: ParsedRobot, payload_kg: float,
               armature: Sequence[float] | np.ndarray | None) -> None:
        self.parsed = parsed
        self.source = parsed.source
        self.visual_model = parsed.visual_model
        self.joint_kinds = parsed.joint_kinds
        #: the robot's reference configuration ``default`` from its SRDF [rad], or None
        self.reference_q = parsed.reference_q
        self.hand_frame = parsed.hand_frame
        self.hand_fid = parsed.hand_fid
        self.brace_specs = parsed.brace_specs
        self.brace_fids: list[int] = list(parsed.brace_fids)
        self.payload_fid = parsed.payload_fid
        self.model = parsed.model.copy()
        if armature is not None:
            jm = np.asarray(armature, dtype=float)
            if jm.shape != (self.n,) or not np.all(np.isfinite(jm)) or np.any(jm < 0):
                raise InvalidParameter(f"armature: need {self.n} finite values >= 0 kg·m^2, "
                                       f"got {armature}")
            self.model.armature = jm.copy()
        self.set_payload_mass(payload_kg)
        self.data = self.model.createData()

    # ----------------------------------------------------------------------------------- frames
    @property
    def n(self) -> int:
        """Number of joints n (= nv) [-]."""
        return int(self.model.nv)

    @property
    def p(self) -> int:
        """Number of brace points p [-]."""
        return len(self.brace_fids)

    def frame_names(self) -> list[str]:
        """The names of the model's frames, each once, without ``universe``."""
        return _frame_names(self.model)

    # ---------------------------------------------------------------------------------- payload
    @property
    def payload_joint(self) -> int:
        """The joint whose body carries the payload point mass."""
        return self.parsed.payload_joint

    @property
    def armature(self) -> np.ndarray:
        """The motor inertia J_m (n,) [kg·m^2] on each joint (Eq. 20): the model's armature."""
        return np.asarray(self.model.armature, dtype=float).copy()

    def set_payload_mass(self, mass_kg: float) -> None:
        """Set this robot's payload to a point mass of ``mass_kg`` [kg] at the payload frame,
        without reparsing the URDF (4 µs). It changes this robot's own model only; a run takes
        its payload as a value instead (:meth:`with_values`)."""
        if not np.isfinite(mass_kg) or mass_kg < 0:
            raise InvalidParameter(f"payload_kg: must be a finite mass >= 0 kg, got {mass_kg}")
        point = pin.Inertia(float(mass_kg), np.zeros(3), np.zeros((3, 3)))
        pr = self.parsed
        self.model.inertias[pr.payload_joint] = pr.base_inertia + pr.payload_placement.act(point)
        self.payload_kg = float(mass_kg)

    def unloaded_model(self) -> pin.Model:
        """A copy of this robot's model without the payload (the payload joint's body alone),
        with this robot's armature: the model of :class:`bracing.problem.Problem`, whose
        engines add the payload m(t) themselves."""
        model = self.model.copy()
        model.inertias[self.payload_joint] = self.parsed.base_inertia
        return model

    # ------------------------------------------------------------------------------- kinematics
    def frame_position(self, q: np.ndarray, fid: int) -> np.ndarray:
        """World position [m] of frame ``fid`` at configuration q [rad]."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, fid).translation.copy()

    def frame_jacobian(self, q: np.ndarray, fid: int) -> np.ndarray:
        """Linear world-aligned Jacobian (3, n) [m/rad] of the frame origin."""
        return pin.computeFrameJacobian(self.model, self.data, q, fid, LWA)[:3].copy()

    def planar_axis(self) -> np.ndarray | None:
        """The common world axis a of the revolute joints when the arm moves in a plane, else
        ``None``.

        The arm is planar when every revolute (or continuous) joint turns about the same world
        direction at q = 0 and every prismatic joint slides perpendicular to it: every point of
        the arm then moves in a plane normal to a. The sign of a makes its largest component
        positive.
        """
        q0 = pin.neutral(self.model)
        pin.computeJointJacobians(self.model, self.data, q0)
        turns, slides = [], []
        for j, kind in zip(range(1, self.model.njoints), self.joint_kinds, strict=True):
            jm = self.model.joints[j]
            col = pin.getJointJacobian(self.model, self.data, j, LWA)[:, jm.idx_v]
            if kind == "prismatic":
                slides.append(col[:3] / np.linalg.norm(col[:3]))
            else:
                turns.append(col[3:] / np.linalg.norm(col[3:]))
        if not turns:
            return None
        a0 = turns[0]
        if not all(abs(abs(float(a0 @ a)) - 1.0) < 1e-9 for a in turns):
            return None
        if not all(abs(float(a0 @ s)) < 1e-9 for s in slides):
            return None
        return a0 * np.sign(a0[np.argmax(np.abs(a0))])

    # --------------------------------------------------------------- joint angles and limits
    @property
    def q_index(self) -> np.ndarray:
        """(n,) index of each degree of freedom's first coordinate in Pinocchio's q."""
        return np.array([self.model.joints[j].idx_q for j in range(1, self.model.njoints)])

    @property
    def unbounded(self) -> np.ndarray:
        """(n,) True for the continuous joints (Pinocchio q = (cos theta, sin theta))."""
        return np.array([k == "continuous" for k in self.joint_kinds], dtype=bool)

    @property
    def joint_names(self) -> list[str]:
        """The name of each degree of freedom's joint (n,)."""
        return [str(self.model.names[j]) for j in range(1, self.model.njoints)]

    def q_of(self, theta: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration q (nq,) of the joint angles theta (n,) [rad or m]."""
        return configuration(self.model, theta)

    def theta_of(self, q: np.ndarray) -> np.ndarray:
        """The joint angles theta (n,) of a Pinocchio configuration q (inverse of :meth:`q_of`)."""
        q = np.asarray(q, dtype=float)
        if not self.unbounded.any():
            return q.copy()
        return np.array([np.arctan2(q[j + 1], q[j]) if free else q[j]
                         for j, free in zip(self.q_index, self.unbounded, strict=True)])

    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint limits (n,) in theta [rad or m]; +-inf for continuous joints."""
        lo, hi = np.full(self.n, -np.inf), np.full(self.n, np.inf)
        for k, (j, free) in enumerate(zip(self.q_index, self.unbounded, strict=True)):
            if not free:
                lo[k], hi[k] = self.model.lowerPositionLimit[j], self.model.upperPositionLimit[j]
        return lo, hi

    def first_outside_limits(self, theta: np.ndarray, slack: float = 1e-9) -> int | None:
        """Index of the first joint whose theta [rad or m] is outside its position limits
        (by more than ``slack``), or None."""
        lo, hi = self.position_limits()
        out = np.flatnonzero(~((lo - slack <= theta) & (theta <= hi + slack)))
        return int(out[0]) if out.size else None

    def velocity_limits(self) -> np.ndarray:
        """URDF velocity limits (n,) [rad/s or m/s] (inf where none)."""
        v = np.asarray(self.model.velocityLimit, dtype=float).copy()
        return np.where(v > 0, v, np.inf)

    def effort_limits(self) -> np.ndarray:
        """URDF effort limits (n,) [N m or N] (inf where none)."""
        e = np.asarray(self.model.effortLimit, dtype=float).copy()
        return np.where(e > 0, e, np.inf)
