"""URDFs of a new user's own arms, written here by hand (not by :mod:`bracing.arms`), for the
tests of setting up one's own study (issue 15, items 5-12).

- :func:`telescope_arm_urdf`: five joints in the y-z plane (about +x), the third a prismatic
  joint that telescopes link 2 along its own axis (travel 0 to 0.3 m), an ``elbow`` frame at
  the tip of the telescoping part and a ``tool`` frame at the end; no payload link.
- :func:`xz_arm_urdf`: three links moving in the x-z plane (joints about +y), the first
  continuous, with ``knee`` at the tip of link 2 and ``tip`` at the end.
- :func:`mesh_arm_urdf`: a two-link arm whose links are drawn by STL meshes of its own ROS
  package, referenced as ``package://NAME/meshes/...``.
"""

from __future__ import annotations

import struct
from pathlib import Path


def _rod(name: str, mass: float, length: float, axis: str = "z") -> str:
    i_perp = mass * length**2 / 12.0
    return f"""
  <link name="{name}">
    <inertial><origin xyz="0 0 {length / 2}"/><mass value="{mass}"/>
      <inertia ixx="{i_perp}" iyy="{i_perp}" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 {length / 2}"/>
      <geometry><cylinder radius="0.02" length="{length}"/></geometry></visual>
  </link>"""


def _joint(name: str, kind: str, parent: str, child: str, z: float, axis: str,
           limit: str) -> str:
    return f"""
  <joint name="{name}" type="{kind}">
    <parent link="{parent}"/><child link="{child}"/>
    <origin xyz="0 0 {z}"/><axis xyz="{axis}"/>{limit}
  </joint>"""


def _marker(name: str, parent: str, z: float) -> str:
    return f"""
  <link name="{name}"/>
  <joint name="{name}_fixed" type="fixed">
    <parent link="{parent}"/><child link="{name}"/><origin xyz="0 0 {z}"/>
  </joint>"""


REV = '\n    <limit lower="-3.14" upper="3.14" effort="80" velocity="8"/>'


def telescope_arm_urdf(shoulder_effort_Nm: float = 80.0) -> str:
    """R R P R R in the y-z plane: link1 0.4 m, link2 0.3 m + a slider 0.3 m long that moves
    out along link 2 by 0 to 0.3 m, link3 0.4 m, link4 0.3 m; 1 kg per metre of rod. The
    shoulder's effort limit is ``shoulder_effort_Nm`` [N·m]."""
    shoulder = REV.replace('effort="80"', f'effort="{shoulder_effort_Nm}"')
    parts = ['<?xml version="1.0"?>\n<robot name="telescope5">\n  <link name="base_link"/>']
    parts += [_rod("link1", 0.4, 0.4), _joint("shoulder", "revolute", "base_link", "link1", 0.0,
                                              "1 0 0", shoulder)]
    parts += [_rod("link2", 0.3, 0.3), _joint("elbow_pitch", "revolute", "link1", "link2", 0.4,
                                              "1 0 0", REV)]
    parts += [_rod("slider", 0.3, 0.3), _joint(
        "slide", "prismatic", "link2", "slider", 0.0, "0 0 1",
        '\n    <limit lower="0" upper="0.3" effort="200" velocity="1"/>')]
    parts.append(_marker("elbow", "slider", 0.3))
    parts += [_rod("link3", 0.4, 0.4), _joint("wrist_pitch", "revolute", "slider", "link3", 0.3,
                                              "1 0 0", REV)]
    parts += [_rod("link4", 0.3, 0.3), _joint("tool_pitch", "revolute", "link3", "link4", 0.4,
                                              "1 0 0", REV)]
    parts.append(_marker("tool", "link4", 0.3))
    parts.append("</robot>\n")
    return "".join(parts)


def xz_arm_urdf() -> str:
    """Three 0.5 m, 1 kg links turning about +y (motion in x-z), the first joint continuous."""
    parts = ['<?xml version="1.0"?>\n<robot name="xz3">\n  <link name="base_link"/>']
    parts += [_rod("upper", 1.0, 0.5), _joint("hip", "continuous", "base_link", "upper", 0.0,
                                              "0 1 0", '\n    <limit effort="80" velocity="8"/>')]
    parts += [_rod("lower", 1.0, 0.5), _joint("knee_joint", "revolute", "upper", "lower", 0.5,
                                              "0 1 0", REV)]
    parts.append(_marker("knee", "lower", 0.5))
    parts += [_rod("foot", 1.0, 0.5), _joint("ankle", "revolute", "lower", "foot", 0.5,
                                             "0 1 0", REV)]
    parts.append(_marker("tip", "foot", 0.5))
    parts.append("</robot>\n")
    return "".join(parts)


def _box_stl(half: float) -> bytes:
    """A binary STL of a cube of half-width ``half`` [m] (12 triangles)."""
    h = half
    v = [(-h, -h, -h), (h, -h, -h), (h, h, -h), (-h, h, -h),
         (-h, -h, h), (h, -h, h), (h, h, h), (-h, h, h)]
    faces = [(0, 2, 1), (0, 3, 2), (4, 5, 6), (4, 6, 7), (0, 1, 5), (0, 5, 4),
             (2, 3, 7), (2, 7, 6), (1, 2, 6), (1, 6, 5), (3, 0, 4), (3, 4, 7)]
    out = bytearray(b"own-arm box".ljust(80, b" ") + struct.pack("<I", len(faces)))
    for a, b, c in faces:
        out += struct.pack("<3f", 0.0, 0.0, 0.0)
        for idx in (a, b, c):
            out += struct.pack("<3f", *v[idx])
        out += b"\0\0"
    return bytes(out)


def mesh_arm_package(root: Path, package: str = "my_arm_description") -> Path:
    """A ROS-style package ``root/package`` with ``urdf/arm.urdf`` and ``meshes/box.stl``;
    the URDF draws both links with ``package://PACKAGE/meshes/box.stl``. Returns the URDF."""
    pkg = root / package
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    (pkg / "meshes" / "box.stl").write_bytes(_box_stl(0.03))
    mesh = f'<mesh filename="package://{package}/meshes/box.stl"/>'
    links = []
    for name in ("link1", "link2"):
        links.append(f"""
  <link name="{name}">
    <inertial><origin xyz="0 0 0.25"/><mass value="1"/>
      <inertia ixx="0.02" iyy="0.02" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.25"/><geometry>{mesh}</geometry></visual>
  </link>""")
    xml = ('<?xml version="1.0"?>\n<robot name="mesh2">\n  <link name="base_link"/>'
           + links[0] + _joint("j1", "revolute", "base_link", "link1", 0.0, "1 0 0", REV)
           + links[1] + _joint("j2", "revolute", "link1", "link2", 0.5, "1 0 0", REV)
           + _marker("tip", "link2", 0.5) + "</robot>\n")
    path = pkg / "urdf" / "arm.urdf"
    path.write_text(xml)
    return path


def renamed_paper_arm_urdf() -> str:
    """The paper's 4-link arm (0.5 m, 1 kg rods in the y-z plane) written with names of one's
    own: brace frame ``my_elbow`` (tip of link 2), hand ``my_tool`` (tip of link 4), payload
    link ``my_load`` at the tool, none of the names the scenarios use."""
    parts = ['<?xml version="1.0"?>\n<robot name="my4r">\n  <link name="base_link"/>']
    parent, z = "base_link", 0.0
    for i in range(1, 5):
        parts += [_rod(f"seg{i}", 1.0, 0.5), _joint(f"q{i}", "revolute", parent, f"seg{i}", z,
                                                   "1 0 0", '\n    <limit lower="-6.28" '
                                                   'upper="6.28" effort="200" velocity="20"/>')]
        parent, z = f"seg{i}", 0.5
    parts.append(_marker("my_elbow", "seg2", 0.5))
    parts.append(_marker("my_tool", "seg4", 0.5))
    parts.append("""
  <link name="my_load">
    <inertial><mass value="0"/><inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
  </link>
  <joint name="my_load_fixed" type="fixed">
    <parent link="my_tool"/><child link="my_load"/><origin xyz="0 0 0"/>
  </joint>""")
    parts.append("</robot>\n")
    return "".join(parts)
