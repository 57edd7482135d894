"""URDF text for planar n-link arms of uniform rods (the paper's Fig. 2 model, Sec. 4.1).

The arm moves in the world y-z plane (y horizontal, z up, gravity -z). Every joint turns about
+x; at q = 0 every link points along +z, so a positive joint angle turns the next link towards -y.
Link i is a uniform rod of mass ``m_i`` [kg] and length ``l_i`` [m], centre of mass at mid-length,
inertia ``m l^2 / 12`` [kg·m^2] about the axes perpendicular to it. Fixed frames (``<link>`` with a
fixed joint) mark the tip of every link (``tip1`` ... ``tipn``); ``elbow`` is the tip of link 2,
``wrist`` the tip of link n-1 (for n >= 4) and ``hand`` the tip of link n. A ``payload`` link sits
at the hand; its mass in the file is nominal and is set at run time by the scenario.
"""

from __future__ import annotations

from collections.abc import Sequence

from bracing.errors import InvalidParameter

#: A small axial inertia [kg·m^2] so every link inertia is positive definite (a thin rod has ~0).
AXIAL_INERTIA = 1e-6
ROD_RADIUS = 0.02  # [m], visual only


def _rod(name: str, mass: float, length: float, rgba: str) -> str:
    ixx = mass * length**2 / 12.0
    return f"""
  <link name="{name}">
    <inertial>
      <origin xyz="0 0 {length / 2:.12g}" rpy="0 0 0"/>
      <mass value="{mass:.12g}"/>
      <inertia ixx="{ixx:.12g}" iyy="{ixx:.12g}" izz="{AXIAL_INERTIA:.12g}"
               ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 {length / 2:.12g}" rpy="0 0 0"/>
      <geometry><cylinder radius="{ROD_RADIUS}" length="{length:.12g}"/></geometry>
      <material name="{name}_mat"><color rgba="{rgba}"/></material>
    </visual>
  </link>"""


def _marker(name: str, parent: str, z: float) -> str:
    return f"""
  <link name="{name}"/>
  <joint name="{name}_joint" type="fixed">
    <parent link="{parent}"/><child link="{name}"/><origin xyz="0 0 {z:.12g}" rpy="0 0 0"/>
  </joint>"""


def planar_arm_urdf(
    masses: Sequence[float] = (1.0, 1.0, 1.0, 1.0),
    lengths: Sequence[float] = (0.5, 0.5, 0.5, 0.5),
    payload_kg: float = 0.5,
    name: str = "planar4r",
    axis: Sequence[float] = (1.0, 0.0, 0.0),
    joint_types: Sequence[str] | None = None,
) -> str:
    """URDF of a planar arm of uniform rods.

    Args:
        masses: link masses [kg], one per link, each > 0.
        lengths: link lengths [m], one per link, each > 0.
        payload_kg: nominal payload mass [kg] written into the file (>= 0); scenarios override it.
        name: robot name.
        axis: the joints' common axis (3,) [-]; the arm moves in the plane normal to it
            (default x: the y-z plane of the paper).
        joint_types: ``revolute`` (limits +-6.28319 rad: the paper gives none, they bound the
            inverse kinematics) or ``continuous`` per joint; default
            all revolute.

    Returns:
        The URDF as a string.
    """
    if len(masses) != len(lengths) or len(masses) < 2:
        raise InvalidParameter("masses/lengths: need two or more links, one mass per length")
    for i, (m, length) in enumerate(zip(masses, lengths, strict=True), start=1):
        if not m > 0:
            raise InvalidParameter(f"masses[{i - 1}]: link mass must be > 0 kg, got {m}")
        if not length > 0:
            raise InvalidParameter(f"lengths[{i - 1}]: link length must be > 0 m, got {length}")
    if payload_kg < 0:
        raise InvalidParameter(f"payload_kg: must be >= 0 kg, got {payload_kg}")
    n = len(masses)
    types = list(joint_types) if joint_types is not None else ["revolute"] * n
    if len(types) != n or any(t not in ("revolute", "continuous") for t in types):
        raise InvalidParameter(f"joint_types: need {n} of 'revolute' or 'continuous', got {types}")
    ax = " ".join(f"{float(a):.12g}" for a in axis)
    colors = ["0.55 0.55 0.6 1", "0.25 0.45 0.8 1"]
    out = ['<?xml version="1.0"?>', f'<robot name="{name}">', '  <link name="base_link"/>']
    parent, z = "base_link", 0.0
    for i in range(1, n + 1):
        link = f"link{i}"
        out.append(_rod(link, masses[i - 1], lengths[i - 1], colors[i % 2]))
        limit = ('<limit lower="-6.28319" upper="6.28319" effort="200" velocity="20"/>'
                 if types[i - 1] == "revolute" else '<limit effort="200" velocity="20"/>')
        out.append(f"""
  <joint name="joint{i}" type="{types[i - 1]}">
    <parent link="{parent}"/><child link="{link}"/>
    <origin xyz="0 0 {z:.12g}" rpy="0 0 0"/><axis xyz="{ax}"/>
    {limit}
  </joint>""")
        out.append(_marker(f"tip{i}", link, lengths[i - 1]))
        parent, z = link, lengths[i - 1]
    out.append(_marker("elbow", "link2", lengths[1]))
    if n >= 4:
        out.append(_marker("wrist", f"link{n - 1}", lengths[n - 2]))
    out.append(_marker("hand", f"link{n}", lengths[n - 1]))
    out.append(f"""
  <link name="payload">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="{payload_kg:.12g}"/>
      <inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="payload_mat"><color rgba="0.85 0.15 0.1 1"/></material>
    </visual>
  </link>
  <joint name="payload_joint" type="fixed">
    <parent link="hand"/><child link="payload"/><origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>""")
    out.append("</robot>\n")
    return "\n".join(out)


def carriage_arm_urdf(
    carriage_kg: float = 2.0,
    com_m: Sequence[float] = (0.0, 0.0, 0.0),
    inertia_kgm2: Sequence[float] = (0.01, 0.01, 0.01),
) -> str:
    """URDF of the paper's arm (:func:`planar_arm_urdf`, no payload) on a carriage that slides
    along y: a prismatic joint in the arm's plane (limits +-1 m), before joint 1.

    Args:
        carriage_kg: carriage mass [kg], > 0.
        com_m: carriage centre of mass in its frame (3,) [m].
        inertia_kgm2: carriage principal inertias ixx, iyy, izz [kg m^2].

    Returns:
        The URDF as a string.
    """
    if not carriage_kg > 0:
        raise InvalidParameter(f"carriage_kg: must be > 0 kg, got {carriage_kg}")
    x, y, z = (float(c) for c in com_m)
    ixx, iyy, izz = (float(c) for c in inertia_kgm2)
    carriage = f"""
  <link name="carriage">
    <inertial><origin xyz="{x} {y} {z}"/><mass value="{carriage_kg}"/>
      <inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="base_link"/><child link="carriage"/><origin xyz="0 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="500" velocity="5"/>
  </joint>"""
    xml = planar_arm_urdf(payload_kg=0.0)
    xml = xml.replace('<link name="base_link"/>', '<link name="base_link"/>' + carriage, 1)
    return xml.replace('<parent link="base_link"/><child link="link1"/>',
                       '<parent link="carriage"/><child link="link1"/>', 1)
