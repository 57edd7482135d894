"""The stages of a run (bracing/stages/): the robot's payload and armature are values of each
run, the parsed URDF that runs share is never changed, and a run's problem does not depend on
the runs built before it. The references are Pinocchio models parsed from URDF text with the
payload written in (tests/conftest.py), not the code under test."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from helpers import JM, reference_model

from bracing.model import parse_robot
from bracing.scenario import load_scenario
from bracing.simulation import Simulation, cached_robot
from bracing.stages.robot import parsed_robot

Q = np.array([0.3, -0.7, 1.1, 0.4])   # a configuration of the planar arm [rad]


def _mass_matrix(model: pin.Model) -> np.ndarray:
    return pin.crba(model, model.createData(), Q)


def test_runs_built_from_one_parse_keep_their_own_payload_and_armature() -> None:
    heavy = load_scenario("fig16_base", ["payload_kg=1.2"])
    light = load_scenario("fig16_base", ["payload_kg=0.0", "motor.Im=3e-4"])
    a = Simulation(heavy, robot=cached_robot(heavy))
    b = Simulation(light, robot=cached_robot(light))   # built after a, on the same parse
    assert a.robot.parsed is b.robot.parsed and a.robot.model is not b.robot.model
    # a still has its own payload and J_m (Eq. 20): the URDF with 1.2 kg written in, plus J_m
    ref = reference_model(payload_kg=1.2, armature=JM)
    assert np.abs(_mass_matrix(a.robot.model) - _mass_matrix(ref)).max() < 1e-12
    np.testing.assert_array_equal(a.robot.armature, np.full(4, JM))
    np.testing.assert_allclose(b.robot.armature, np.full(4, 3.0**2 * 3e-4), rtol=1e-15)
    ref_b = reference_model(payload_kg=0.0, armature=3.0**2 * 3e-4)
    assert np.abs(_mass_matrix(b.robot.model) - _mass_matrix(ref_b)).max() < 1e-12
    # a robot with other values is a new robot; the first keeps its own
    c = a.robot.with_values(payload_kg=0.0, armature=np.full(4, 3.0**2 * 3e-4))
    assert np.abs(_mass_matrix(c.model) - _mass_matrix(ref_b)).max() < 1e-12
    assert np.abs(_mass_matrix(a.robot.model) - _mass_matrix(ref)).max() < 1e-12


def test_the_shared_parse_is_never_changed() -> None:
    sc = load_scenario("fig16_base", ["payload_kg=0.8"])
    parsed = parsed_robot(sc)
    fresh = parse_robot("planar4r", "hand", parsed.brace_specs, None, (), False, (0.0,) * 3)
    sim = Simulation(sc, robot=cached_robot(sc))
    sim.terms_at(sim.q0, np.zeros(4))          # the readable model API sets J_m on its model
    sim.robot.set_payload_mass(0.3)            # and a robot's own payload may be changed
    assert np.all(parsed.model.armature == 0.0)
    for j in range(1, parsed.model.njoints):
        assert parsed.model.inertias[j] == fresh.model.inertias[j]
    # the template carries no payload: it is the URDF with a massless payload link
    ref = reference_model(payload_kg=0.0)
    assert np.abs(_mass_matrix(parsed.model) - _mass_matrix(ref)).max() < 1e-12


def test_a_problem_does_not_depend_on_the_runs_built_before_it() -> None:
    sc = load_scenario("fig16_base", ["payload_kg=0.6"])
    alone = Simulation(sc).problem()            # a parse of its own
    other = load_scenario("fig16_base", ["payload_kg=1.2", "motor.Im=3e-4"])
    Simulation(other, robot=cached_robot(other)).problem()
    again = Simulation(sc, robot=cached_robot(sc)).problem()
    for j in range(1, alone.model.njoints):
        assert alone.model.inertias[j] == again.model.inertias[j]
    np.testing.assert_array_equal(alone.model.armature, again.model.armature)
    for name in ("theta0", "payload_schedule_kg", "brace_target_m", "circle_center_m", "Km"):
        np.testing.assert_array_equal(getattr(alone, name), getattr(again, name))
    # the problem's model is the arm without payload (the engines add m(t)), with J_m
    ref = reference_model(payload_kg=0.0, armature=JM)
    assert np.abs(_mass_matrix(alone.model) - _mass_matrix(ref)).max() < 1e-12


def test_with_scenario_reuses_the_parse_only_for_the_same_robot_fields() -> None:
    sim = Simulation(load_scenario("fig16_base", ["duration_s=1"]))
    same = sim.with_scenario(payload_kg=0.4)
    assert same.robot.parsed is sim.robot.parsed and same.robot.payload_kg == 0.4
    assert sim.robot.payload_kg == 0.0
    other = sim.with_scenario(hand_frame="tip4")
    assert other.robot.parsed is not sim.robot.parsed
