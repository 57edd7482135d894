"""The robot model against independent readers and engines.

The shipped URDF is read by three parsers (urdfdom via Pinocchio, yourdfpy, MuJoCo); its numbers
are checked against the paper's Sec. 4.1 (m = 1 kg, l = 0.5 m, COM at mid-length, I = m l^2 / 12);
M(q), h(q, dq) + g(q) and g(q) of :class:`bracing.model.RobotModel` are compared with MuJoCo at
random states; the run-time payload and the motor armature are compared with models parsed from
URDF files that carry them.
"""

from __future__ import annotations

import io

import mujoco
import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from helpers import JM, LINK_L, LINK_M, URDF_PATH, analytic_point, reference_model

from bracing.arms import planar_arm_urdf
from bracing.dynamics import CoupledDynamics
from bracing.model import BracePointSpec, RobotModel
from bracing.motor import DriveParameters

N_STATES = 50
TOL_ENGINE = 1e-9  # Pinocchio vs MuJoCo, two engines (measured ~1e-14)
TOL_SAME = 1e-12  # two Pinocchio models that must be the same numbers

# frame -> (link index k, distance along link k) of the analytic planar FK
FRAMES = {
    "tip1": (1, LINK_L),
    "tip2": (2, LINK_L),
    "elbow": (2, LINK_L),
    "tip3": (3, LINK_L),
    "wrist": (3, LINK_L),
    "tip4": (4, LINK_L),
    "hand": (4, LINK_L),
    "payload": (4, LINK_L),
}


def _states(seed: int, n: int = N_STATES) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-np.pi, np.pi, 4), rng.normal(scale=2.0, size=4)) for _ in range(n)]


def _mujoco(xml: str, armature: float = 0.0) -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_string(xml)
    m.dof_armature[:] = armature
    return m, mujoco.MjData(m)


def _mujoco_terms(
    m: mujoco.MjModel, d: mujoco.MjData, q: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, C(q,v) v + g, g) from MuJoCo."""
    d.qpos[:], d.qvel[:] = q, v
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    bias = d.qfrc_bias.copy()
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    return M, bias, d.qfrc_bias.copy()


def _robot() -> RobotModel:
    return RobotModel("planar4r", "hand", [BracePointSpec(frame="elbow")], payload_frame="payload")


# ------------------------------------------------------------------------------ loading
def test_shipped_urdf_loads_in_three_parsers() -> None:
    xml = URDF_PATH.read_text()
    pm = pin.buildModelFromUrdf(str(URDF_PATH))
    assert (pm.nq, pm.nv) == (4, 4)
    assert list(pm.names[1:]) == ["joint1", "joint2", "joint3", "joint4"]
    u = yourdfpy.URDF.load(str(URDF_PATH), load_meshes=False)
    assert u.actuated_joint_names == ["joint1", "joint2", "joint3", "joint4"]
    assert u.validate()
    mm = mujoco.MjModel.from_xml_string(xml)
    assert mm.nv == 4
    # the shipped file is exactly what the generator writes (the tests below rely on it)
    assert xml == planar_arm_urdf()


def test_urdf_inertial_numbers_match_the_paper() -> None:
    """Masses 1 kg, lengths 0.5 m, COM at mid-length, I = m l^2 / 12, read with yourdfpy."""
    u = yourdfpy.URDF.load(str(URDF_PATH), load_meshes=False)
    for k in range(1, 5):
        inertial = u.link_map[f"link{k}"].inertial
        assert inertial.mass == pytest.approx(LINK_M, abs=1e-12)
        np.testing.assert_allclose(inertial.origin[:3, 3], [0.0, 0.0, LINK_L / 2], atol=1e-12)
        np.testing.assert_allclose(inertial.origin[:3, :3], np.eye(3), atol=1e-12)
        rod = LINK_M * LINK_L**2 / 12.0
        inertia = np.asarray(inertial.inertia)
        assert inertia[0, 0] == pytest.approx(rod, rel=1e-10)
        assert inertia[1, 1] == pytest.approx(rod, rel=1e-10)
        assert 0.0 < inertia[2, 2] < 1e-3 * rod  # thin rod: (almost) no axial inertia
        assert np.count_nonzero(inertia - np.diag(np.diag(inertia))) == 0
        # link length = offset of the next joint (or of the hand) in this link's frame
        child = f"joint{k + 1}" if k < 4 else "hand_joint"
        np.testing.assert_allclose(u.joint_map[child].origin[:3, 3], [0, 0, LINK_L], atol=1e-12)
        np.testing.assert_allclose(u.joint_map[f"joint{k}"].axis, [1, 0, 0])
    np.testing.assert_allclose(u.joint_map["joint1"].origin[:3, 3], 0.0, atol=1e-12)


def test_frames_exist_where_the_analytic_fk_puts_them() -> None:
    """yourdfpy FK vs Pinocchio (RobotModel) vs y = -L sum sin(cumsum q), z = L sum cos(...)."""
    robot = _robot()
    u = yourdfpy.URDF.load(str(URDF_PATH), load_meshes=False)
    worst = {"yourdfpy": 0.0, "pinocchio": 0.0}
    for q, _ in _states(seed=1):
        u.update_cfg(q)
        for name, (k, s) in FRAMES.items():
            ref = analytic_point(q, k, s)
            T = u.get_transform(frame_to=name, frame_from="base_link")
            p_pin = robot.frame_position(q, robot.model.getFrameId(name))
            worst["yourdfpy"] = max(worst["yourdfpy"], np.abs(T[:3, 3] - ref).max())
            worst["pinocchio"] = max(worst["pinocchio"], np.abs(p_pin - ref).max())
    print(f"max |FK - analytic|: {worst}")
    assert worst["yourdfpy"] < 1e-12
    assert worst["pinocchio"] < 1e-12
    assert robot.hand_fid == robot.model.getFrameId("hand")
    assert robot.brace_fids == [robot.model.getFrameId("elbow")]


# ------------------------------------------------------------------------- M, h, g vs MuJoCo
def test_mass_matrix_bias_and_gravity_agree_with_mujoco() -> None:
    robot = _robot()
    robot.set_payload_mass(0.5)  # the nominal mass in the shipped file
    model, data = robot.model, robot.model.createData()
    assert np.all(model.armature == 0.0)
    mm, md = _mujoco(URDF_PATH.read_text())
    errs = np.zeros(3)
    for q, v in _states(seed=2):
        M_mj, bias_mj, g_mj = _mujoco_terms(mm, md, q, v)
        errs = np.maximum(
            errs,
            [
                np.abs(pin.crba(model, data, q) - M_mj).max(),
                np.abs(pin.nonLinearEffects(model, data, q, v) - bias_mj).max(),
                np.abs(pin.computeGeneralizedGravity(model, data, q) - g_mj).max(),
            ],
        )
    print(f"max |pin - mujoco| M, h+g, g: {errs}")
    assert np.all(errs < TOL_ENGINE)


@pytest.mark.parametrize("payload_kg", [0.0, 0.2, 0.7, 1.2])
def test_run_time_payload_equals_a_urdf_with_that_payload(payload_kg: float) -> None:
    robot = _robot()
    robot.set_payload_mass(1.7)  # an earlier change must not leave anything behind
    robot.set_payload_mass(payload_kg)
    assert robot.payload_kg == payload_kg
    xml = planar_arm_urdf(payload_kg=payload_kg)
    ref = pin.buildModelFromXML(xml)
    rd, d = ref.createData(), robot.model.createData()
    mm, md = _mujoco(xml)
    err_ref = err_mj = 0.0
    for q, v in _states(seed=3, n=20):
        M, h = pin.crba(robot.model, d, q), pin.nonLinearEffects(robot.model, d, q, v)
        err_ref = max(
            err_ref,
            np.abs(M - pin.crba(ref, rd, q)).max(),
            np.abs(h - pin.nonLinearEffects(ref, rd, q, v)).max(),
        )
        M_mj, bias_mj, _ = _mujoco_terms(mm, md, q, v)
        err_mj = max(err_mj, np.abs(M - M_mj).max(), np.abs(h - bias_mj).max())
    print(
        f"payload {payload_kg} kg: |run-time - URDF| {err_ref:.2e}, |run-time - mujoco| "
        f"{err_mj:.2e}"
    )
    assert err_ref < TOL_SAME
    assert err_mj < TOL_ENGINE


def test_payload_changes_the_total_mass_by_exactly_the_payload() -> None:
    robot = _robot()
    base = sum(robot.model.inertias[j].mass for j in range(1, 5))
    robot.set_payload_mass(0.8)
    total = sum(robot.model.inertias[j].mass for j in range(1, 5))
    assert base == pytest.approx(4 * LINK_M, abs=1e-12)
    assert total - base == pytest.approx(0.8, abs=1e-12)


# ------------------------------------------------------------------------------- armature
def test_armature_adds_exactly_diag_jm_and_matches_mujoco() -> None:
    robot = _robot()
    robot.set_payload_mass(0.4)
    plain = reference_model(payload_kg=0.4)
    drive = DriveParameters.from_paper(4)
    dyn = CoupledDynamics(robot, drive)  # sets J_m as the model's armature (Eq. 20)
    np.testing.assert_allclose(robot.model.armature, JM, rtol=1e-15)
    mm, md = _mujoco(planar_arm_urdf(payload_kg=0.4), armature=JM)
    d, pd = robot.model.createData(), plain.createData()
    err_diag = err_mj = err_terms = 0.0
    for q, v in _states(seed=4, n=20):
        M_arm = pin.crba(robot.model, d, q)
        err_diag = max(err_diag, np.abs(M_arm - pin.crba(plain, pd, q) - JM * np.eye(4)).max())
        M_mj, bias_mj, _ = _mujoco_terms(mm, md, q, v)
        err_mj = max(err_mj, np.abs(M_arm - M_mj).max())
        st = dyn.terms(q, v)  # what the dynamics actually uses
        err_terms = max(
            err_terms,
            np.abs(st.Mbar - M_mj).max(),
            np.abs(st.nle - bias_mj).max(),
            np.abs(st.Minv @ M_mj - np.eye(4)).max(),
        )
    print(
        f"armature: |diff - diag(Jm)| {err_diag:.2e}, |M+Jm - mujoco| {err_mj:.2e}, "
        f"StateTerms vs mujoco {err_terms:.2e}"
    )
    assert err_diag < TOL_SAME
    assert err_mj < TOL_ENGINE
    assert err_terms < TOL_ENGINE


def test_mujoco_reads_the_urdf_inertials_like_yourdfpy() -> None:
    """Third reader: MuJoCo's (fused) body masses equal the yourdfpy masses."""
    xml = planar_arm_urdf(payload_kg=0.3)
    m = mujoco.MjModel.from_xml_string(xml)
    u = yourdfpy.URDF.load(io.StringIO(xml), load_meshes=False)
    masses = {
        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b): m.body_mass[b] for b in range(m.nbody)
    }
    for k in range(1, 4):
        assert masses[f"link{k}"] == pytest.approx(u.link_map[f"link{k}"].inertial.mass)
    # payload fused into link4
    assert masses["link4"] == pytest.approx(LINK_M + 0.3, abs=1e-12)


@pytest.mark.parametrize("robot", ["planar4r", "planar6r", "ur5", "panda"])
def test_the_urdf_checks_read_the_inertials_as_yourdfpy_does(robot: str) -> None:
    """bracing.model reads masses and inertia tensors with the standard library's XML parser;
    yourdfpy (its own URDF object model) reads the same numbers."""
    from bracing.model import urdf_inertials
    from bracing.robots import resolve_robot

    path = resolve_robot(robot).urdf_path
    ours = urdf_inertials(path.read_text())
    u = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False,
                           load_collision_meshes=False, build_collision_scene_graph=False)
    theirs = {name: link.inertial for name, link in u.link_map.items()
              if link.inertial is not None}
    assert set(ours) == set(theirs) and ours
    for name, (mass, inertia) in ours.items():
        assert mass == pytest.approx(float(theirs[name].mass or 0.0), abs=0.0)
        assert np.array_equal(inertia, np.asarray(theirs[name].inertia))
