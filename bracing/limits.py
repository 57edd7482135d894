"""Joint and actuator limits, checked on the samples of a run.

The URDF gives each joint a position range, a velocity limit and an effort limit; the scenario
may give the drives a voltage limit (``motor.voltage_limit_V``). A *breach* is a sample where a
joint's position, speed, torque K_m i or voltage leaves its limit, and each breach (each time the
quantity crosses its limit outwards) is an event ``joint_limit``, ``velocity_limit``,
``effort_limit`` or ``voltage_limit`` with the crossing time (interpolated between the samples:
a cubic Hermite in the positions, which the samples' rates give, linear otherwise) and the
joint's name. With the policy ``stop`` the run ends at the first breach; with ``saturate`` the
engines clip the commanded torque and voltage at their limits (positions and speeds are still
reported); ``report`` only records them. The checks run on the samples (every ``output_dt_s``),
the same way for both engines.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

#: limit event types, with their quantity's name and unit for messages (a revolute joint's)
KINDS = {
    "joint_limit": ("position", "rad"),
    "velocity_limit": ("speed", "rad/s"),
    "effort_limit": ("torque", "N·m"),
    "voltage_limit": ("voltage", "V"),
}
#: the same for a prismatic joint
PRISMATIC_KINDS = {
    "joint_limit": ("position", "m"),
    "velocity_limit": ("speed", "m/s"),
    "effort_limit": ("force", "N"),
    "voltage_limit": ("voltage", "V"),
}


def quantity(kind: str, prismatic: bool) -> tuple[str, str]:
    """(quantity, unit) of a limit event type on a revolute or a prismatic joint."""
    return (PRISMATIC_KINDS if prismatic else KINDS)[kind]


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits (n,) (inf where none).

    Attributes:
        names: joint names (n,).
        lower, upper: position range [rad or m].
        velocity: |dq| limit [rad/s or m/s].
        effort: |K_m i| limit [N·m or N].
        voltage: |v| limit [V].
        prismatic: True for each prismatic joint (n,) (units m, m/s, N); empty: none.
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    voltage: np.ndarray
    prismatic: tuple[bool, ...] = ()

    def is_prismatic(self, j: int) -> bool:
        """Whether joint j slides (its limits in m, m/s, N)."""
        return bool(self.prismatic[j]) if self.prismatic else False


def _crossings(t: np.ndarray, s: np.ndarray) -> list[tuple[int, float]]:
    """(sample index, linear crossing time [s]) where s goes from <= 0 to > 0 (or starts > 0)."""
    out = []
    if s[0] > 0:
        out.append((0, float(t[0])))
    for k in np.flatnonzero((s[1:] > 0) & (s[:-1] <= 0)) + 1:
        a, b = s[k - 1], s[k]
        out.append((int(k), float(t[k - 1] + (t[k] - t[k - 1]) * (-a) / (b - a))))
    return out


def _hermite_root(t0: float, t1: float, x0: float, x1: float, d0: float, d1: float,
                  level: float) -> float:
    """The time in [t0, t1] where the cubic Hermite through (x0, d0), (x1, d1) crosses
    ``level`` (bisection; the crossing is bracketed by the samples)."""
    h = t1 - t0

    def x(s: float) -> float:
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * x0 + h10 * h * d0 + h01 * x1 + h11 * h * d1 - level

    lo, hi = 0.0, 1.0
    flo = x(lo)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        fm = x(mid)
        if (fm > 0) == (flo > 0):
            lo, flo = mid, fm
        else:
            hi = mid
    return t0 + h * 0.5 * (lo + hi)


def breaches(t: np.ndarray, q: np.ndarray, dq: np.ndarray, torque: np.ndarray, v: np.ndarray,
             limits: JointLimits) -> list[dict[str, Any]]:
    """Every breach of the samples, in time order (see the module docstring)."""
    events: list[dict[str, Any]] = []
    n = q.shape[1]
    for j in range(n):
        name, slides = limits.names[j], limits.is_prismatic(j)
        for sign, lim in ((1.0, limits.upper[j]), (-1.0, limits.lower[j])):
            if not np.isfinite(lim):
                continue
            for k, tc in _crossings(t, sign * (q[:, j] - lim)):
                if k > 0:
                    tc = _hermite_root(t[k - 1], t[k], q[k - 1, j], q[k, j], dq[k - 1, j],
                                       dq[k, j], lim)
                events.append({"t_s": tc, "type": "joint_limit", "joint": name,
                               "value": float(q[k, j]), "limit": float(lim),
                               "unit": quantity("joint_limit", slides)[1]})
        for kind, values, lim in (("velocity_limit", dq[:, j], limits.velocity[j]),
                                  ("effort_limit", torque[:, j], limits.effort[j]),
                                  ("voltage_limit", v[:, j], limits.voltage[j])):
            if not np.isfinite(lim):
                continue
            for k, tc in _crossings(t, np.abs(values) - lim):
                events.append({"t_s": tc, "type": kind, "joint": name,
                               "value": float(values[k]), "limit": float(lim),
                               "unit": quantity(kind, slides)[1]})
    events.sort(key=lambda e: (e["t_s"], e["type"], e["joint"]))
    return events


def message(event: dict[str, Any]) -> str:
    """One line for a breach: ``joint_limit: joint 'j3' position -3.2 rad passed its limit ..."""
    # a prismatic joint's event carries its unit (m, m/s, N); a revolute one's rad, rad/s, N·m
    what, unit = quantity(event["type"], event.get("unit") in ("m", "m/s", "N"))
    return (f"{event['type']}: joint '{event['joint']}' {what} {event['value']:.4g} {unit} "
            f"passed its limit {event['limit']:.4g} {unit} at t = {event['t_s']:.6f} s")


def breach_summary(t: np.ndarray, q: np.ndarray, dq: np.ndarray, torque: np.ndarray,
                   v: np.ndarray, limits: JointLimits, events: list[dict[str, Any]]
                   ) -> list[dict[str, Any]]:
    """One entry per joint and kind of limit breached (in the order of the first breach):
    how many times (``count``: crossings outwards, from :func:`breaches`' ``events``), the
    worst value on the samples (``worst``: the position farthest beyond its range; the largest
    |speed|, |torque| or |voltage|), its time, the limit passed there, every limit passed
    (``limits_passed``: a position may pass both ends) and the unit (m, m/s and N for a
    prismatic joint)."""
    index = {name: j for j, name in enumerate(limits.names)}
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for e in events:
        key = (e["joint"], e["type"])
        if e["type"] not in KINDS or e["joint"] not in index:
            continue
        if key in out:
            out[key]["count"] += 1
            if e["limit"] not in out[key]["limits_passed"]:
                out[key]["limits_passed"].append(e["limit"])
            continue
        j = index[e["joint"]]
        if e["type"] == "joint_limit":
            beyond = np.maximum(q[:, j] - limits.upper[j], limits.lower[j] - q[:, j])
            k = int(np.argmax(beyond))
            worst = float(q[k, j])
            lim = limits.upper[j] if q[k, j] > limits.upper[j] else limits.lower[j]
        else:
            values = {"velocity_limit": dq, "effort_limit": torque, "voltage_limit": v}[e["type"]]
            k = int(np.argmax(np.abs(values[:, j])))
            worst = float(values[k, j])
            lim = {"velocity_limit": limits.velocity, "effort_limit": limits.effort,
                   "voltage_limit": limits.voltage}[e["type"]][j]
        what, unit = quantity(e["type"], limits.is_prismatic(j))
        out[key] = {"joint": e["joint"], "type": e["type"], "quantity": what, "unit": unit,
                    "count": 1, "worst": worst, "worst_t_s": float(t[k]), "limit": float(lim),
                    "limits_passed": [float(e["limit"])]}
    return list(out.values())


def summary_line(entry: dict[str, Any]) -> str:
    """One line for an entry of :func:`breach_summary`: ``joint 'slide' position passed its
    limit 0.3 m 2 times, worst 1.009 m at t = 4.21 s``."""
    times = "once" if entry["count"] == 1 else f"{entry['count']} times"
    if entry["type"] != "joint_limit":    # speed, torque, voltage: |x| <= limit
        passed = f"its limit ±{abs(entry['limit']):.4g}"
    elif len(entry.get("limits_passed", [])) > 1:
        passed = "its limits " + " and ".join(f"{x:.4g}" for x in sorted(entry["limits_passed"]))
    else:
        passed = f"its limit {entry['limit']:.4g}"
    return (f"joint '{entry['joint']}' {entry['quantity']} passed {passed} {entry['unit']} "
            f"{times}, worst {entry['worst']:.4g} {entry['unit']} at t = "
            f"{entry['worst_t_s']:.2f} s")


def peaks(q: np.ndarray, dq: np.ndarray, torque: np.ndarray, v: np.ndarray,
          limits: JointLimits) -> list[dict[str, Any]]:
    """Each joint's extremes against its limits (None where there is no limit)."""

    def lim(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None

    out = []
    for j, name in enumerate(limits.names):
        out.append({
            "joint": name,
            "min_position": float(np.min(q[:, j])), "max_position": float(np.max(q[:, j])),
            "lower_limit": lim(limits.lower[j]), "upper_limit": lim(limits.upper[j]),
            "peak_speed": float(np.max(np.abs(dq[:, j]))),
            "velocity_limit": lim(limits.velocity[j]),
            "peak_torque_Nm": float(np.max(np.abs(torque[:, j]))),
            "effort_limit_Nm": lim(limits.effort[j]),
            "peak_voltage_V": float(np.max(np.abs(v[:, j]))),
            "voltage_limit_V": lim(limits.voltage[j]),
        })
    return out
