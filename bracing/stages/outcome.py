"""Stage 7: an engine's samples made the run's :class:`bracing.result.SimulationResult`, with
the limit policy of :mod:`bracing.limits`: every breach of a joint or actuator limit on the
samples is an event, and with ``limits = "stop"`` the run ends at the first one (unless the
engine stopped before it). The breaches are also summarised per joint and kind (count, worst
value, unit), the lines a command prints (:func:`limit_lines`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bracing import limits
from bracing.problem import IntegratorStats, Samples
from bracing.result import SimulationResult
from bracing.stages.setup import RunSetup


def joint_limits(setup: RunSetup) -> limits.JointLimits:
    """The robot's joint limits (URDF) and the drives' voltage limit (scenario)."""
    robot = setup.robot
    return limits.JointLimits(tuple(robot.joint_names), *robot.position_limits(),
                              robot.velocity_limits(), robot.effort_limits(),
                              setup.voltage_limit,
                              tuple(k == "prismatic" for k in robot.joint_kinds))


def limit_lines(result: SimulationResult) -> list[str]:
    """One line per joint and kind of limit that a run passed and did not stop at (``limits =
    "report"`` or ``"saturate"``): how often, the worst value and its unit. A command prints
    them on stderr (with ``limits = "stop"`` the stop reason says it instead)."""
    lim = result.limits or {}
    if lim.get("policy") == "stop":
        return []
    return [limits.summary_line(e) + f' (limits = "{lim.get("policy")}")'
            for e in lim.get("breaches", [])]


@dataclass(frozen=True)
class Cut:
    """Where a run ends after the limit policy: the samples kept (``last`` of them), its stop
    reason and message, and its events (contact and limit, in time order)."""

    last: int
    stop_reason: str | None
    stop_message: str
    events: list[dict[str, Any]]


def apply_limit_policy(policy: str, s: Samples, breaches: list[dict[str, Any]]) -> Cut:
    """``stop``: cut the samples at the first breach the engine reached (it is the stop
    reason); otherwise keep every sample and every breach."""
    stop_reason, stop_message, last = s.stop_reason, s.stop_message, len(s.t)
    if policy == "stop" and breaches:
        first = breaches[0]
        engine_end = float(s.t[-1]) if s.stop_reason else np.inf
        if first["t_s"] <= engine_end:
            last = int(np.searchsorted(s.t, first["t_s"] + 1e-12, side="right"))
            last = max(1, last)
            stop_reason = first["type"]
            stop_message = (f"{limits.message(first)} (stopped at t = "
                            f"{s.t[last - 1]:.2f} s)")
            breaches = breaches[:1]
    contact = (s.events if last == len(s.t) else
               [e for e in s.events if e["t_s"] <= s.t[last - 1] + 1e-9])
    return Cut(last, stop_reason, stop_message,
               sorted(contact + breaches, key=lambda e: e["t_s"]))


def build_result(setup: RunSetup, s: Samples) -> SimulationResult:
    """The result of the run whose engine returned ``s``."""
    sc, robot = setup.scenario, setup.robot
    lim = joint_limits(setup)
    torque = s.i * setup.drive.Km[None, :]
    cut = apply_limit_policy(sc.limits, s, limits.breaches(s.t, s.theta, s.dtheta, torque, s.v,
                                                            lim))
    k = slice(0, cut.last)
    summary = limits.breach_summary(s.t[k], s.theta[k], s.dtheta[k], torque[k], s.v[k], lim,
                                    [e for e in cut.events if e["type"] in limits.KINDS])
    return SimulationResult(
        scenario=sc, t=s.t[k], q=s.theta[k], dq=s.dtheta[k], i=s.i[k], v=s.v[k],
        fn=s.fn[k], hand=s.hand[k], hand_d=s.hand_d[k], brace=s.brace[k],
        constraint=s.constraint[k], energy_in=s.energy_in[k], losses=s.losses[k],
        payload_kg=s.payload_kg[k], payload_est_kg=s.payload_est_kg[k],
        brace_target=s.brace_target[k],
        plans=[pl for pl in s.plans if pl["t_s"] <= s.t[cut.last - 1] + 1e-9],
        stop_reason=cut.stop_reason,
        stop_message=cut.stop_message, events=cut.events,
        stats=IntegratorStats(s.steps, s.rejected, s.evaluations, s.jacobians),
        wall_time_s=s.wall_time_s, engine=s.engine, hand_axes=setup.task.hand_axes,
        hand_projection=setup.task.hand_projection.copy(),
        joint_names=list(robot.joint_names),
        limits={"policy": sc.limits, "joints": limits.peaks(
            s.theta[k], s.dtheta[k], torque[k], s.v[k], lim), "breaches": summary})
