"""Every path of the native core once, short, for a memory checker (docs/native.md).

    PYTHONMALLOC=malloc valgrind --tool=memcheck --leak-check=full \
        --suppressions=/usr/lib/valgrind/python3.supp .venv/bin/python tools/memcheck_native.py

Runs: fig4 braced and free; lift-off with "continue" and with "stop"; a Painleve stop; two
braces; the UR5 (a spatial arm, weighted inverse); the Panda (locked joints); the online brace
with the estimator and a payload step; saturation at voltage limits, with a current loop; the
free law with gravity compensation; a waypoint path; the posture term of the joint limits
(free and braced) and a start with the currents of the command; the seek's plans and
predictions; noisy current sensors and a believed friction; a 12-link chain (the inverse of
M above the unrolled sizes); the finite-difference Jacobian of the route before; run_many on two
threads; every debug entry point of bracing._native.probes (rhs, jacobian, linearize,
derivative_terms, impact, body_terms, ode_test); a bad input that the core refuses and a dict
with a key the binding's table does not know. Prints one line per case.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np

from bracing.arms import planar_arm_urdf
from bracing.engines import native, probes
from bracing.errors import BracingError
from bracing.scenario import load_scenario
from bracing.simulation import Simulation

CASES: list[tuple[str, list[str]]] = [
    ("fig4_braced", ["duration_s=1.0"]),
    ("fig4_free", ["duration_s=1.0"]),
    ("fig4_free_gc", ["duration_s=0.5"]),
    ("lift_off_fast_circle", ["duration_s=2.2", "lift_off=continue"]),
    ("lift_off_fast_circle", ["duration_s=2.2", "lift_off=stop"]),
    ("planar6r_two_braces", ["duration_s=0.5"]),
    ("ur5_table_braced", ["duration_s=0.5"]),
    ("panda_table_braced", ["duration_s=0.3"]),
    ("pickup_online", ["duration_s=10.5"]),
    ("fig4_braced", ["duration_s=0.5", "limits=saturate", "motor.voltage_limit_V=2.0"]),
    ("fig4_braced", ["duration_s=0.5", "limits=saturate", "motor.voltage_limit_V=8.0",
                     "motor.current_loop_gain_V_per_A=2.0"]),
    ("fig16_base", ["braces.0.initial_m=[0.2,0.0]", "braces.0.target_m=[0.2,0.0]",
                    "target.center_m=[0.8,0.5]", "hand.initial_m=[0.8,0.5]",
                    "payload_kg=1.0"]),   # the sweep point that stops with Painleve
    ("ur5_table_square", ["duration_s=0.5"]),   # a waypoint path (the spline's pieces)
    ("panda_table_free", ["duration_s=0.3", "limit_avoidance.enabled=true",
                          "limit_avoidance.margin=0.5"]),   # the posture term, in its bands
    ("fig4_braced", ["duration_s=0.3", 'motor.initial_current="command"',
                     "limit_avoidance.enabled=true", "limit_avoidance.margin=0.5"]),
    ("seek_case_a", ["duration_s=1.0", "placement.settle_s=0.5"]),   # plans and predictions
    ("fig4_braced", ["duration_s=0.3", "sensors.current_noise_A=0.5",
                     "braces.0.controller_friction_K=0.3"]),   # noise, the believed friction
]


def main() -> None:
    for name, sets in CASES:
        try:
            pb = Simulation(load_scenario(name, sets)).problem()
        except BracingError as exc:   # a field this scenario lacks: say so, go on
            print(f"{name} {sets}: skipped ({exc})")
            continue
        s = native.run(pb)
        print(f"{name} {sets}: {s.steps} steps, stop {s.stop_reason}, "
              f"E {float(np.sum(s.energy_in[-1])):.6g} J")
    with tempfile.TemporaryDirectory() as tmp:
        urdf = Path(tmp) / "chain12.urdf"
        urdf.write_text(planar_arm_urdf(masses=[1 / 3] * 12, lengths=[1 / 6] * 12))
        chain = Simulation(load_scenario("fig4_free", [f"robot={json.dumps(str(urdf))}",
                                                       "duration_s=0.3"])).problem()
    s = native.run(chain)
    print(f"12-link chain: {s.steps} steps, stop {s.stop_reason}")
    fig4 = Simulation(load_scenario("fig4_braced", ["duration_s=0.5"])).problem()
    s = native.run(fig4, jacobian="fd")
    print(f"finite-difference Jacobian: {s.steps} steps, {s.evaluations} evaluations")
    many = native.run_many([fig4, chain, fig4], threads=2)
    print(f"run_many on 2 threads: {[r.steps for r in many]} steps")
    pb = Simulation(load_scenario("fig4_braced", ["duration_s=0.1"])).problem()
    _, ny = probes.state_size(pb)
    y = np.zeros(ny)
    y[: pb.n] = pb.theta0
    out = probes.rhs(pb, 0.0, y, [0], [0])
    jac = probes.jacobian(pb, 0.0, y, [0], [0])
    lin = probes.linearize(pb, 0.0, y, [0], [0])
    der = probes.derivative_terms(pb, pb.q_of(pb.theta0), np.ones(pb.n), np.ones(pb.n), 0.5)
    after = probes.impact(pb, 0.0, y, [0])
    body = probes.body_terms(pb, pb.q_of(pb.theta0), np.ones(pb.n))
    ode = probes.ode_test(-np.eye(2), np.ones(2), 1.0, np.ones(2), np.linspace(0.0, 1.0, 5))
    print(f"debug entry points: |f| {np.linalg.norm(out['f']):.4g}, J {jac['fd'].shape}, "
          f"exact J {lin['J'].shape}, d tau/dq {der['dtau_dq'].shape}, "
          f"impact {after.shape}, M {body['M'].shape}, ode_test {ode['steps']} steps")
    try:
        probes.rhs(pb, 0.0, np.zeros(3), [0], [0])
    except BracingError as exc:
        print(f"bad input refused: {exc}")
    try:
        native._native().run({**pb.to_native(), "unknown": 1})
    except ValueError as exc:
        print(f"unknown key refused: {exc}")


if __name__ == "__main__":
    main()
