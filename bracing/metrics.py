"""Energies and errors of the paper's Sec. 4: E_i(T), E(T) (Eq. 29-30), the hand error e(t)
(Eq. 32), the error between two runs e_ij(t) (Eq. 33) and E*(T) after t = 3 s (Eq. 34-35)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from bracing.result import SimulationResult


def hand_error(result: SimulationResult) -> np.ndarray:
    """e(t) of Eq. 32 [m]: distance of the hand from its target in the task directions, (N,)."""
    d = (result.hand - result.hand_d) @ result.hand_projection.T
    return np.sqrt(np.sum(d * d, axis=1))


def pair_error(a: SimulationResult, b: SimulationResult) -> np.ndarray:
    """e_ij(t) of Eq. 33 [m]: distance between the hands of two runs at equal times, (N,)."""
    n = min(len(a.t), len(b.t))
    d = (a.hand[:n] - b.hand[:n]) @ a.hand_projection.T
    return np.sqrt(np.sum(d * d, axis=1))


def energy(result: SimulationResult) -> np.ndarray:
    """E(t) of Eq. 30 [J]: the running electrical input sum_j int_0^t v_j i_j dt, (N,)."""
    return result.energy_in.sum(axis=1)


def energy_between(result: SimulationResult, t_start: float, t_end: float | None = None) -> float:
    """int_{t_start}^{t_end} sum_j v_j i_j dt [J]; Eq. 35 with t_start = 3 s is E*(T)."""
    E = energy(result)
    k0 = int(np.argmin(np.abs(result.t - t_start)))
    k1 = len(result.t) - 1 if t_end is None else int(np.argmin(np.abs(result.t - t_end)))
    return float(E[k1] - E[k0])


def bound_after(t: np.ndarray, err: np.ndarray, t_from: float) -> float | None:
    """max of err over t >= t_from (None when the run ends before)."""
    mask = t >= t_from - 1e-12
    return float(np.max(err[mask])) if mask.any() else None


def settle_time(t: np.ndarray, err: np.ndarray, bound: float) -> float:
    """The earliest time after which err stays below ``bound`` [s] (inf when it never does)."""
    above = np.nonzero(err >= bound)[0]
    if above.size == 0:
        return float(t[0])
    k = int(above[-1])
    return float(t[k + 1]) if k + 1 < len(t) else float("inf")


def _fn_error_after(result: SimulationResult, t_from: float) -> float | None:
    """max |f_n - f_nd| [N] over t >= t_from and the samples where that brace is in contact
    (its constraint residual is recorded); None without braces or contact samples."""
    if not result.p:
        return None
    fnd = np.array([b.fn_desired_N for b in result.scenario.braces])[None, :]
    mask = (result.t >= t_from)[:, None] & np.isfinite(result.constraint)
    err = np.abs(result.fn - fnd)[mask]
    return float(np.max(err)) if err.size else None


def _voltage_limit(result: SimulationResult) -> dict[str, Any]:
    """``{"voltage_limit_V": [...]}`` (per joint, None where none) beside the peak |v| when the
    scenario sets ``motor.voltage_limit_V``, else nothing (the summary of a run without one is
    as it was)."""
    if result.scenario.motor.voltage_limit_V is None:
        return {}
    joints = result.limits.get("joints", [])
    return {"voltage_limit_V": [j.get("voltage_limit_V") for j in joints]}


def summarize(result: SimulationResult) -> dict[str, Any]:
    """Headline numbers of a run, all SI."""
    sc = result.scenario
    e = hand_error(result)
    E = energy(result)
    t_e = sc.numerics.energy_start_s
    out: dict[str, Any] = {
        "scenario": sc.name,
        "mode": sc.mode,
        "payload_kg": sc.payload_kg,
        "energy_J": float(E[-1]),
        "energy_per_joint_J": result.energy_in[-1].tolist(),
        "energy_after_3s_J": energy_between(result, t_e) if result.t[-1] >= t_e else None,
        "energy_start_s": t_e,
        "rms_hand_error_m": float(np.sqrt(np.mean(e * e))),
        "final_hand_error_m": float(e[-1]),
        "max_hand_error_after_3s_m": bound_after(result.t, e, 3.0),
        "mean_fn_N": float(np.mean(result.fn[:, 0])) if result.p else None,
        "fn_mean_N": np.mean(result.fn, axis=0).tolist() if result.p else [],
        "max_fn_error_after_1s_N": _fn_error_after(result, 1.0),
        "max_constraint_violation_m": (float(np.nanmax(np.abs(result.constraint)))
                                       if result.p and np.isfinite(result.constraint).any()
                                       else None),
        "max_abs_current_A": np.max(np.abs(result.i), axis=0).tolist(),
        "max_abs_voltage_V": np.max(np.abs(result.v), axis=0).tolist(),
        **_voltage_limit(result),
        "sim_time_s": float(result.t[-1]),
        "wall_time_s": result.wall_time_s,
        "engine": result.engine,
        "rhs_evaluations": result.stats.evaluations,
        "steps": result.stats.steps,
        "rejected_steps": result.stats.rejected,
        "jacobians": result.stats.jacobians,
        "stop_reason": result.stop_reason,
        "stop_message": result.stop_message,
        "events": result.events,
        "limits": result.limits,
    }
    if sc.payload_schedule or sc.estimator.enabled:
        out["final_payload_kg"] = float(result.payload_kg[-1])
    if sc.estimator.enabled:
        out["final_payload_est_kg"] = float(result.payload_est_kg[-1])
    if any(b.placement == "seek" for b in sc.braces[:result.brace.shape[1]]):
        out["final_brace_target_m"] = result.brace_target[-1].tolist()
        out["seek_plans"] = result.plans
    return out
