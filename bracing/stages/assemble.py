"""Stage 6: the :class:`bracing.problem.Problem` of a run, the numeric contract both engines
solve (its docstring states every equation). Arrays are copies: the problem owns them."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from bracing.control import CircleTarget, PathTarget
from bracing.problem import Problem
from bracing.stages.checks import current_gain, limit_avoidance
from bracing.stages.setup import RunSetup
from bracing.stages.tables import placement_tables


def payload_schedule(setup: RunSetup) -> tuple[np.ndarray, np.ndarray]:
    """(times (k,) [s], payloads (k,) [kg]) of the plant's payload m(t), a step function."""
    sc = setup.scenario
    if sc.payload_schedule:
        return (np.array([float(a) for a, _ in sc.payload_schedule]),
                np.array([float(m) for _, m in sc.payload_schedule]))
    return np.array([0.0]), np.array([float(sc.payload_kg)])


def assemble_problem(setup: RunSetup) -> Problem:
    """The numeric problem of the run (see :mod:`bracing.problem`)."""
    sc, robot, drv, task, cons = (setup.scenario, setup.robot, setup.drive, setup.task,
                                  setup.constraint)
    n, p = robot.n, robot.p
    times, masses = payload_schedule(setup)
    est, target, num, pl = sc.estimator, task.target, sc.numerics, sc.placement
    n_out = round(sc.duration_s / sc.output_dt_s)
    payload_grid, table = placement_tables(setup)
    return Problem(
        model=robot.unloaded_model(), n=n, joint_q_index=robot.q_index.astype(np.int64),
        joint_unbounded=robot.unbounded, hand_fid=int(robot.hand_fid),
        brace_fids=np.array(robot.brace_fids, dtype=np.int64),
        payload_fid=int(robot.payload_fid),
        payload_schedule_t_s=times, payload_schedule_kg=masses,
        D=drv.D_total.copy(), Km=drv.Km.copy(), R=drv.R.copy(), L=drv.L.copy(),
        Kv=drv.Kv.copy(),
        normals=cons.normals.copy(), offsets=cons.offsets.copy(),
        friction_K=cons.K.copy(),
        control_friction_K=np.array([b.friction_K if b.controller_friction_K is None
                                     else b.controller_friction_K for b in sc.braces[:p]],
                                    dtype=float),
        slip_width_mps=float(num.slip_width_mps),
        baumgarte_alpha=float(num.baumgarte_alpha),
        baumgarte_beta=float(num.baumgarte_beta), painleve_ratio=float(num.painleve_ratio),
        **target_fields(target),
        hand_Kp=task.hand_Kp.copy(), hand_Kd=task.hand_Kd.copy(),
        brace_Kp=task.brace_Kp[:p].copy(), brace_Kd=task.brace_Kd[:p].copy(),
        brace_target_m=task.brace_targets[:p].copy(),
        fn_desired_N=task.fn_desired[:p].copy(),
        weighted_inverse=sc.pseudo_inverse == "inertia_weighted", braced=setup.braced,
        free_gravity_compensation=sc.free_controller == "gravity_compensated",
        saturate=sc.limits == "saturate", effort_limit_Nm=robot.effort_limits(),
        current_loop_gain_V_per_A=current_gain(sc, n),
        voltage_limit_V=setup.voltage_limit.copy(),
        **limit_fields(setup),
        lift_off_continue=sc.lift_off == "continue", lift_off_gap_m=float(sc.lift_off_gap_m),
        estimator=bool(est.enabled), observer_gain_per_s=float(est.observer_gain_per_s),
        estimate_time_constant_s=float(est.time_constant_s),
        estimate_initial_kg=float(masses[0] if est.initial_kg is None else est.initial_kg),
        estimate_max_kg=float(est.max_kg),
        current_noise_A=float(sc.sensors.current_noise_A), noise_seed=int(sc.sensors.noise_seed),
        noise_dt_s=float(sc.sensors.noise_dt_s),
        online=np.array([b.placement == "online" for b in sc.braces[:p]], dtype=bool),
        placement_payload_kg=payload_grid, placement_target_m=table,
        placement_time_constant_s=float(sc.placement.time_constant_s),
        placement_speed_mps=float(sc.placement.speed_mps),
        seek=np.array([setup.braced and b.placement == "seek" for b in sc.braces[:p]],
                      dtype=bool),
        seek_directions=task.seek_directions.copy(), seek_replan_s=float(pl.replan_s),
        seek_settle_s=float(pl.settle_s),
        seek_window_s=(float(pl.window_periods * 2.0 * math.pi / target.omega)
                       if isinstance(target, CircleTarget) else 0.0),   # (no seek on a path)
        seek_radius_max_m=float(pl.radius_max_m), seek_radius_min_m=float(pl.radius_min_m),
        seek_candidates=int(pl.candidates), seek_replan_payload_kg=float(pl.replan_payload_kg),
        seek_refresh_s=float(pl.refresh_s), seek_range_m=float(pl.range_m),
        rtol=float(num.rtol), atol=float(num.atol), max_step_s=float(num.max_step_s),
        t_out=np.linspace(0.0, n_out * sc.output_dt_s, n_out + 1),
        theta0=np.asarray(setup.q0, dtype=float).copy(),
        current_from_command=initial_current_rule(setup))


def target_fields(target: CircleTarget | PathTarget) -> dict[str, Any]:
    """The Problem fields of the hand target: the circle of Eq. 26-27 (no path pieces), or a
    path's spline pieces (the circle's fields then unused: the first waypoint, no radius)."""
    if isinstance(target, CircleTarget):
        return dict(circle_center_m=target.center.copy(), circle_u_m=target.rho_u.copy(),
                    circle_v_m=target.rho_v.copy(), circle_omega=float(target.omega),
                    target_t_s=np.zeros(0), target_coeffs=np.zeros((0, 4, 3)))
    return dict(circle_center_m=target.coeffs[0, 0].copy(), circle_u_m=np.zeros(3),
                circle_v_m=np.zeros(3), circle_omega=0.0,
                target_t_s=np.array(target.times_s, dtype=float),
                target_coeffs=target.coeffs.copy())


def limit_fields(setup: RunSetup) -> dict[str, Any]:
    """The Problem fields of the joint-limit avoidance (``[limit_avoidance]``): the URDF's
    position limits, K_j and the band delta_j = margin x range."""
    robot, n = setup.robot, setup.robot.n
    lower, upper = (np.asarray(x, dtype=float).copy() for x in robot.position_limits())
    on = setup.scenario.limit_avoidance.enabled
    gain = limit_avoidance(setup.scenario, n) if on else np.zeros(n)
    finite = np.isfinite(lower) & np.isfinite(upper)
    span = np.where(finite, upper - lower, 0.0)
    margin = np.where(finite, setup.scenario.limit_avoidance.margin * span, 0.0)
    return dict(limit_avoidance=bool(on), limit_gain=np.where(finite, gain, 0.0),
                limit_lower=lower, limit_upper=upper, limit_margin=margin)


def initial_current_rule(setup: RunSetup) -> np.ndarray:
    """Where i(0) = K_m^-1 tau(0) (n,) (``motor.initial_current``): everywhere (``command``),
    nowhere (``zero``, the paper's i(0) = 0) or at the current-controlled joints (``auto``)."""
    rule, n = setup.scenario.motor.initial_current, setup.robot.n
    if rule == "auto":
        return current_gain(setup.scenario, n) > 0
    return np.full(n, rule == "command")
