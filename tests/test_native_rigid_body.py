"""The native core's rigid-body terms against Pinocchio's own algorithms (Python API).

The C++ core takes M + J_m, the placements and the world joint Jacobians from Pinocchio's crba
and computes h + g, g and the classical drifts of the brace and payload points itself, in one
world-frame Newton-Euler pass over crba's placements (src/rigid_body.cpp). Here they are held
against ``pin.nonLinearEffects``, ``pin.computeGeneralizedGravity`` and
``pin.getFrameClassicalAcceleration`` at random states, on every joint kind bracing.model takes:
revolute about the axes (the paper's arm), unaligned revolute axes in 3-D (the UR5), continuous
joints (q = cos, sin) and a prismatic joint.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from bracing.arms import carriage_arm_urdf, planar_arm_urdf
from bracing.engines import native, probes, python
from bracing.problem import Problem
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _problem(name: str, tmp_path: Path) -> Problem:
    if name == "fig4 (revolute)":
        return Simulation(load_scenario("fig4_braced", ["payload_kg=0.6"])).problem()
    if name == "ur5 (3-D)":
        return Simulation(load_scenario("ur5_table_braced")).problem()
    if name == "continuous":
        path = tmp_path / "cont.urdf"
        path.write_text(planar_arm_urdf(joint_types=["continuous", "revolute", "continuous",
                                                     "continuous"]))
        sc = load_scenario("fig4_braced", [f"robot={json.dumps(str(path))}"])
        return Simulation(sc).problem()
    path = tmp_path / "slide.urdf"
    path.write_text(carriage_arm_urdf(com_m=(0.01, 0.02, 0.03), inertia_kgm2=(0.01, 0.02, 0.03)))
    sc = load_scenario("fig4_free", [f"robot={json.dumps(str(path))}",
                                     "initial_q_rad=[0.1,-0.41151685,-2.31855896,2.73007581,"
                                     "-1.57079633]"])
    return Simulation(sc).problem()


@pytest.mark.parametrize("name", ["fig4 (revolute)", "ur5 (3-D)", "continuous", "prismatic"])
def test_body_terms_equal_pinocchios_algorithms(name: str, tmp_path: Path) -> None:
    pb = _problem(name, tmp_path)
    model = pb.model
    data = model.createData()
    rng = np.random.default_rng(4)
    frames = {"hand": int(pb.hand_fid), "payload": int(pb.payload_fid)}
    for _ in range(5):
        theta = pb.theta0 + rng.normal(scale=0.5, size=pb.n)
        q = pb.q_of(theta)
        v = rng.normal(scale=2.0, size=pb.n)
        got = probes.body_terms(pb, q, v)
        M = pin.crba(model, data, q)
        nle = pin.nonLinearEffects(model, data, q, v)
        g = pin.computeGeneralizedGravity(model, data, q)
        scale = np.abs(nle).max() + np.abs(g).max()
        assert np.abs(got["M"] - M).max() < 1e-12 * np.abs(M).max()
        assert np.abs(got["nle"] - nle).max() < 1e-12 * scale, name
        assert np.abs(got["g"] - g).max() < 1e-12 * scale, name
        pin.forwardKinematics(model, data, q, v, np.zeros(pb.n))
        pin.updateFramePlacements(model, data)
        points = [("payload", got["payload"], frames["payload"]),
                  ("hand", got["hand"], frames["hand"])]
        points += [(f"brace {k}", got["brace"][k], int(f)) for k, f in enumerate(pb.brace_fids)]
        for label, pt, fid in points:
            J = pin.computeFrameJacobian(model, model.createData(), q, fid, LWA)[:3]
            assert np.abs(pt["r"] - data.oMf[fid].translation).max() < 1e-14, label
            assert np.abs(pt["J"] - J).max() < 1e-14, label
            if label != "hand":   # the hand's drift is not needed (Eq. 24)
                a0 = pin.getFrameClassicalAcceleration(model, data, fid, LWA).linear
                assert np.abs(pt["a0"] - a0).max() < 1e-12 * (1.0 + np.abs(a0).max()), label


def test_a_prismatic_arm_runs_like_the_python_engine(tmp_path: Path) -> None:
    pb = _problem("prismatic", tmp_path)
    pb = dataclasses.replace(pb, t_out=pb.t_out[pb.t_out <= 2.0])
    s = native.run(pb)
    r = python.run(pb)
    assert s.stop_reason is None and r.stop_reason is None
    assert np.abs(s.theta - r.theta).max() < 1e-6 * np.abs(r.theta).max()
    assert s.energy_in[-1].sum() == pytest.approx(r.energy_in[-1].sum(), rel=1e-6)
