"""The robot: a Pinocchio model loaded from a URDF, with its hand frame, brace points and payload
(Sec. 2.1 and 4.1 of the paper).

Pinocchio supplies M(q), h(q, dq) + g(q), frame Jacobians and the classical drift terms; the motor
inertia J_m of Eq. 20 is carried as the model's ``armature`` so that ``crba`` returns M + J_m.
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
def _quiet_stderr() -> Iterator[None]:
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


def _joint_kinds(model: pin.Model, robot_name: str) -> tuple[str, ...]:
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
    """A URDF arm with a hand frame, brace points and a payload point mass.

    Args:
        source: a :class:`RobotSource` or a robot spec (see :func:`bracing.robots.resolve_robot`).
        hand_frame: name of the hand frame (the task point of Eq. 24, r_4 in the paper).
        hand_point_m: offset [m] of the hand point in the hand frame (a pen tip held by a tool
            flange); a non-zero offset adds the frame ``hand_point``.
        braces: the brace points (p of them, p >= 0), r_i of Eq. 3.
        payload_frame: frame at which the payload point mass sits; ``None``: the frame named
            ``payload`` when the robot has one, else the hand point.
        locked_joints: joint names to lock at their neutral value (e.g. gripper fingers).
        load_visuals: also load the visual geometry (for the replay).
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
    ) -> None:
        src = resolve_robot(source) if isinstance(source, str) else source
        self.source = src
        try:
            xml = src.urdf_path.read_text(encoding="utf-8")
        except OSError as exc:
            raise InvalidURDF(f"robot: cannot read {src.urdf_path}: {exc.strerror}") from None
        except UnicodeDecodeError:
            raise InvalidURDF(f"robot: {src.urdf_path} is not a URDF (not UTF-8 text)") from None
        pl_link = payload_frame or DEFAULT_PAYLOAD_FRAME
        check_urdf_inertias(xml, allow_zero=(pl_link,))   # before urdfdom, which prints
        try:
            with _quiet_stderr():
                model = pin.buildModelFromXML(xml)
        except (ValueError, RuntimeError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise InvalidURDF(f"robot: URDF '{src.name}' does not parse: {msg}") from None
        if src.srdf_path is not None:
            with contextlib.suppress(Exception), _quiet_stderr():
                pin.loadReferenceConfigurations(model, str(src.srdf_path), False)
        self.visual_model: pin.GeometryModel | None = None
        if locked_joints:
            ids = []
            for jn in locked_joints:
                if not model.existJointName(jn):
                    names = [n for n in model.names[1:]]
                    raise InvalidFrame(f"locked_joints: no joint '{jn}'; joints are {names}")
                ids.append(model.getJointId(jn))
            q_lock = pin.neutral(model)
            if load_visuals:
                vis = pin.buildGeomFromUrdf(model, str(src.urdf_path), pin.GeometryType.VISUAL,
                                            package_dirs=[str(p) for p in src.package_dirs])
                model, self.visual_model = pin.buildReducedModel(model, vis, ids, q_lock)
            else:
                model = pin.buildReducedModel(model, ids, q_lock)
        elif load_visuals:
            self.visual_model = pin.buildGeomFromUrdf(
                model, str(src.urdf_path), pin.GeometryType.VISUAL,
                package_dirs=[str(p) for p in src.package_dirs])
        self.joint_kinds = _joint_kinds(model, src.name)
        if model.nv < 1:
            raise InvalidURDF(f"robot: '{src.name}' has no moving joint")
        self.model = model
        rc = model.referenceConfigurations
        #: the robot's reference configuration ``default`` from its SRDF [rad], or None
        self.reference_q: np.ndarray | None = (
            np.array(rc["default"], dtype=float) if "default" in rc else None)
        self.hand_frame = hand_frame
        self.hand_fid = self._frame_id(hand_frame, "hand_frame")
        offset = np.asarray(hand_point_m, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise InvalidParameter(f"hand.point_m: need 3 finite numbers in m, got {hand_point_m}")
        if np.any(offset != 0.0):
            hf = self.model.frames[self.hand_fid]
            self.hand_fid = int(self.model.addFrame(pin.Frame(
                "hand_point", hf.parentJoint, self.hand_fid,
                hf.placement * pin.SE3(np.eye(3), offset), pin.FrameType.OP_FRAME)))
        if self.model.frames[self.hand_fid].parentJoint == 0:
            raise InvalidFrame(
                f"hand_frame: '{hand_frame}' is on the fixed base; no joint moves it")
        self.brace_specs = tuple(braces)
        self.brace_fids: list[int] = []
        for k, spec in enumerate(self.brace_specs):
            self.brace_fids.append(self._brace_frame(spec, k))
        for k, fid in enumerate(self.brace_fids):
            if fid == self.hand_fid or (
                self.model.frames[fid].parentJoint == self.model.frames[self.hand_fid].parentJoint
                and np.allclose(self.model.frames[fid].placement.translation,
                                self.model.frames[self.hand_fid].placement.translation)):
                raise InvalidFrame(
                    f"braces[{k}].frame: brace point '{self.brace_specs[k].label}' is the hand "
                    f"frame '{hand_frame}'; the hand and the brace points must differ")
        if len(set(self.brace_fids)) != len(self.brace_fids):
            raise InvalidFrame("braces: the same brace point is listed twice")
        self._setup_payload(payload_frame)
        self.data = self.model.createData()
        _check_axes(self.model, self.data, src.name)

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
        return _frame_names(self.model)

    def _frame_id(self, name: str, field: str) -> int:
        if not isinstance(name, str) or not self.model.existFrame(name):
            raise InvalidFrame(
                f"{field}: no frame '{name}' in robot '{self.source.name}'; "
                f"frames are {self.frame_names()}")
        return int(self.model.getFrameId(name))

    def _brace_frame(self, spec: BracePointSpec, k: int) -> int:
        if (spec.frame is None) == (spec.link is None):
            raise InvalidParameter(f"braces[{k}]: give either 'frame' or 'link' (with 'point_m')")
        offset = np.asarray(spec.point_m, dtype=float)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise InvalidParameter(
                f"braces[{k}].point_m: need 3 finite numbers in m, got {list(spec.point_m)}")
        if spec.frame is not None:
            fid = self._frame_id(spec.frame, f"braces[{k}].frame")
            if np.any(offset != 0.0):   # a point offset from an existing frame
                ff = self.model.frames[fid]
                fid = self.model.addFrame(pin.Frame(
                    f"brace{k}_{spec.frame}", ff.parentJoint, fid,
                    ff.placement * pin.SE3(np.eye(3), offset), pin.FrameType.OP_FRAME))
        else:
            assert spec.link is not None
            bodies = [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]
            if spec.link not in bodies:
                raise InvalidFrame(
                    f"braces[{k}].link: no link '{spec.link}' in robot '{self.source.name}'; "
                    f"links are {bodies}")
            parent = self.model.getFrameId(spec.link, pin.FrameType.BODY)
            pf = self.model.frames[parent]
            place = pf.placement * pin.SE3(np.eye(3), offset)
            fname = f"brace{k}_{spec.link}"
            fid = self.model.addFrame(
                pin.Frame(fname, pf.parentJoint, parent, place, pin.FrameType.OP_FRAME))
        if self.model.frames[fid].parentJoint == 0:
            raise SingularBrace(
                f"braces[{k}]: brace point '{spec.label}' is on the fixed base; no joint moves it")
        return int(fid)

    # ---------------------------------------------------------------------------------- payload
    def _setup_payload(self, payload_frame: str | None) -> None:
        if payload_frame is None:   # the conventional frame if there is one, else the hand point
            fid = (int(self.model.getFrameId(DEFAULT_PAYLOAD_FRAME))
                   if self.model.existFrame(DEFAULT_PAYLOAD_FRAME) else self.hand_fid)
        else:
            fid = self._frame_id(payload_frame, "payload_frame")
        frame = self.model.frames[fid]
        holder = fid
        # the URDF inertia of a fixed link is recorded on its FIXED_JOINT frame (pitfall 1)
        parent = self.model.frames[frame.parentFrame]
        if frame.type == pin.FrameType.BODY and parent.type == pin.FrameType.FIXED_JOINT:
            holder = frame.parentFrame
        hf = self.model.frames[holder]
        self._payload_joint = int(hf.parentJoint)
        self._payload_placement = hf.placement.copy()
        urdf_inertia = hf.placement.act(hf.inertia)
        self._base_inertia = self.model.inertias[self._payload_joint] - urdf_inertia
        self.payload_fid = fid
        self.payload_kg = float(hf.inertia.mass)
        self.set_payload_mass(0.0)

    def set_payload_mass(self, mass_kg: float) -> None:
        """Set the payload to a point mass of ``mass_kg`` [kg] at the payload frame, without
        reparsing the URDF (4 µs)."""
        if not np.isfinite(mass_kg) or mass_kg < 0:
            raise InvalidParameter(f"payload_kg: must be a finite mass >= 0 kg, got {mass_kg}")
        point = pin.Inertia(float(mass_kg), np.zeros(3), np.zeros((3, 3)))
        self.model.inertias[self._payload_joint] = (
            self._base_inertia + self._payload_placement.act(point))
        self.payload_kg = float(mass_kg)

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
