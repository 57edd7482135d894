"""Scenario files: TOML in ``scenarios/`` (or any path) -> validated, typed, frozen parameters.

Every field has a unit in its name or docstring. Unknown keys, wrong types, NaN and infinities
are refused with a one-line :class:`ScenarioError` that names the field. ``--set KEY=VALUE``
overrides use dotted keys (``target.center_m=[1.0,0.5]``, ``braces.0.fn_desired_N=20``); VALUE is
read as JSON when it parses, otherwise as a string.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import reprlib
import tomllib
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

from bracing.errors import ScenarioError
from bracing.resources import data_dir, data_root, packaged_file

SCENARIO_DIR = data_dir("scenarios")

Vec = tuple[float, ...]

#: the most output samples one run may record (memory: ~200 bytes per sample and joint)
MAX_SAMPLES = 1_000_000
#: the deepest nesting of lists and tables a scenario may hold (its deepest field,
#: ``braces[k].online_targets``, is 4 levels down); deeper values are refused before anything
#: recursive (a parser, repr) meets them
MAX_NESTING = 16


def check_axes(axes: Sequence[int], field: str) -> None:
    """World axes of a task (``hand.axes``, ``braces.N.axes``): indices 0 (x), 1 (y), 2 (z),
    each at most once. A list such as [1, 1, 1] reads like a mask of x, y, z but would select y
    alone (and used to weigh it thrice): it is refused, not guessed."""
    if any(isinstance(a, bool) or a not in (0, 1, 2) for a in axes) or len(set(axes)) < len(
            axes):
        raise ScenarioError(
            f"{field}: world axes as indices 0 (x), 1 (y), 2 (z), each at most once (not a "
            f"mask: [1, 2] is y and z), or [] for the default; got {list(axes)}")


@dataclass(frozen=True)
class Brace:
    """One brace point and its surface (Eq. 2, 13, 24, 28).

    Attributes:
        frame: name of an existing frame at the brace point (or use ``link`` + ``point_m``).
        link: link that carries the brace point.
        point_m: offset [m] of the point in the coordinates of ``link`` (or of ``frame``).
        normal: surface normal n (3,) [-], towards the robot.
        surface_offset_m: d [m] of the plane n · r = d.
        initial_m: brace point position at t = 0 [m]: (y, z) for planar arms, (x, y, z) spatial.
        target_m: brace position target r_d2 [m] (y_d2 of Eq. 24 is its y); default: initial_m.
        fn_desired_N: f_nd [N] (Eq. 28).
        friction_K: sliding friction coefficient K [-] (Eq. 13), 0 <= K < 1.
        controller_friction_K: the K [-] the controller believes (its Eq. 19 and the seek's
            predictions); empty: ``friction_K`` (the paper's controller knows it).
        kp: K_p2y [N/m] of Eq. 24.
        kd: K_d2y [N·s/m] of Eq. 24.
        axes: world axes (0 = x, 1 = y, 2 = z) on which the brace position term of Eq. 24
            acts, always within the surface plane; empty: the hand's task axes (y for the
            paper's arm, both surface directions for a spatial arm on a horizontal table).
        placement: ``fixed`` (the target stays at ``target_m``), ``online`` (the target
            follows the energy-optimal brace position of ``map`` for the payload the controller
            believes it carries) or ``seek`` (no map: the target moves towards the least energy
            the controller predicts with its own model from its measurements); see
            ``[placement]``.
        map: with ``online``: an optimal-brace map file (Parquet, made by ``bracing optimize
            --map``), a path relative to the scenario file or the project; or ``online_targets``
            (``seek`` reads neither).
        online_targets: with ``online`` and no map: [[payload_kg, h, w], ...] (planar) or
            [[payload_kg, x, y, z], ...] brace targets [m] per payload [kg].
    """

    frame: str | None = None
    link: str | None = None
    point_m: Vec = (0.0, 0.0, 0.0)
    normal: Vec = (0.0, 0.0, 1.0)
    surface_offset_m: float = 0.0
    initial_m: Vec | None = None
    target_m: Vec | None = None
    fn_desired_N: float = 30.0
    friction_K: float = 0.1
    controller_friction_K: float | None = None
    kp: float = 150.0
    kd: float = 75.0
    axes: tuple[int, ...] = ()
    placement: Literal["fixed", "online", "seek"] = "fixed"
    map: str = ""
    online_targets: tuple[tuple[float, ...], ...] = ()

    def __post_init__(self) -> None:
        check_axes(self.axes, "axes")
        K = self.controller_friction_K
        if K is not None and not (math.isfinite(K) and 0 <= K < 1):
            raise ScenarioError(f"controller_friction_K: must be in [0, 1) or empty, got {K}")


@dataclass(frozen=True)
class Placement:
    """How an online or seeking brace target moves (``braces.N.placement = "online"`` or
    ``"seek"``), and how the seek plans (docs/assumptions.md; the rules in bracing/problem.py,
    "Seek placement").

    Attributes:
        time_constant_s: tau_b of the target's first-order lag towards its goal [s], > 0.
        speed_mps: largest speed of the target along the surface [m/s], > 0.
        method: the seek's method: ``predict`` (the controller predicts the energy of a few
            candidate goals with its own model from its present state and steps towards the
            least; the only one).
        replan_s: period of the seek's re-plan instants [s], > 0.
        settle_s: predicted time before the scored window [s], >= 0.
        window_periods: the scored window, in whole periods of the hand's circle (>= 1; a whole
            period cancels the circle's phase).
        radius_max_m: the largest search radius R (trust region) [m], > 0.
        radius_min_m: the smallest R [m], in (0, radius_max_m]; a search at R_min whose step
            keeps R at R_min is convergence.
        candidates: predictions per search (odd, >= 3).
        replan_payload_kg: an estimate change [kg] that restarts the search, > 0.
        refresh_s: a converged seek searches again after this long [s] (0: never).
        range_m: the goal stays within this distance of ``target_m`` along each search
            direction [m], > 0.
    """

    time_constant_s: float = 1.0
    speed_mps: float = 0.05
    method: Literal["predict"] = "predict"
    replan_s: float = 0.5
    settle_s: float = 10.0
    window_periods: int = 1
    radius_max_m: float = 0.2
    radius_min_m: float = 0.01
    candidates: int = 5
    replan_payload_kg: float = 0.05
    refresh_s: float = 30.0
    range_m: float = 0.5

    def __post_init__(self) -> None:
        for name in ("time_constant_s", "speed_mps", "replan_s", "radius_max_m",
                     "replan_payload_kg", "range_m"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                raise ScenarioError(f"placement.{name}: must be > 0, got {val}")
        for name in ("settle_s", "refresh_s"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ScenarioError(f"placement.{name}: must be >= 0 s, got {val}")
        if not (math.isfinite(self.radius_min_m) and 0 < self.radius_min_m <= self.radius_max_m):
            raise ScenarioError(f"placement.radius_min_m: must be in (0, radius_max_m = "
                                f"{self.radius_max_m}] m, got {self.radius_min_m}")
        if self.window_periods < 1:
            raise ScenarioError(f"placement.window_periods: must be >= 1 whole period, got "
                                f"{self.window_periods}")
        if self.candidates < 3 or self.candidates % 2 == 0:
            raise ScenarioError(f"placement.candidates: must be odd and >= 3, got "
                                f"{self.candidates}")


@dataclass(frozen=True)
class Sensors:
    """The controller's current sensors (beyond the paper: the paper's controller reads exact
    currents; bracing/sensors.py).

    Attributes:
        current_noise_A: the rms noise sigma of every current sensor [A], >= 0 (0: none); the
            controller reads i + sigma n(t) in its estimator, its current loop and the seek's
            predictions.
        noise_seed: the seed of the noise (an integer >= 0).
        noise_dt_s: the knot spacing of the band-limited noise [s], > 0 (flat up to about
            1 / (2 noise_dt_s)).
    """

    current_noise_A: float = 0.0
    noise_seed: int = 0
    noise_dt_s: float = 0.01

    def __post_init__(self) -> None:
        if not (math.isfinite(self.current_noise_A) and self.current_noise_A >= 0):
            raise ScenarioError(f"sensors.current_noise_A: must be >= 0 A, got "
                                f"{self.current_noise_A}")
        if self.noise_seed < 0:
            raise ScenarioError(f"sensors.noise_seed: must be >= 0, got {self.noise_seed}")
        if not (math.isfinite(self.noise_dt_s) and self.noise_dt_s > 0):
            raise ScenarioError(f"sensors.noise_dt_s: must be > 0 s, got {self.noise_dt_s}")


@dataclass(frozen=True)
class Estimator:
    """The payload estimator (a generalised-momentum observer, bracing/estimator.py).

    Attributes:
        enabled: the controller estimates the payload from its currents, joint states and the
            brace force instead of being told it.
        observer_gain_per_s: K_O [1/s], > 0.
        time_constant_s: tau_m of the estimate's filter [s], > 0.
        initial_kg: the estimate at t = 0 [kg]; empty: the payload at t = 0.
        max_kg: largest estimate [kg], > 0.
    """

    enabled: bool = False
    observer_gain_per_s: float = 20.0
    time_constant_s: float = 0.2
    initial_kg: float | None = None
    max_kg: float = 10.0

    def __post_init__(self) -> None:
        for name in ("observer_gain_per_s", "time_constant_s", "max_kg"):
            if not getattr(self, name) > 0:
                raise ScenarioError(f"estimator.{name}: must be > 0, got {getattr(self, name)}")
        if self.initial_kg is not None and not self.initial_kg >= 0:
            raise ScenarioError(f"estimator.initial_kg: must be >= 0 kg, got {self.initial_kg}")


@dataclass(frozen=True)
class Hand:
    """The hand task (Eq. 24, 31).

    Attributes:
        initial_m: hand position at t = 0 [m]: (y, z) planar, (x, y, z) spatial.
        kp: K_p4 [N/m].
        kd: K_d4 [N·s/m].
        axes: world axes of the task (0 = x, 1 = y, 2 = z); empty: (1, 2) for an arm that moves
            in the y-z plane, (0, 1, 2) otherwise.
        point_m: offset [m] of the hand point in ``hand_frame`` (e.g. a pen tip held off the
            flange axis); zero: the frame's origin.
    """

    initial_m: Vec = (0.9, 0.5)
    kp: float = 300.0
    kd: float = 100.0
    axes: tuple[int, ...] = ()
    point_m: Vec = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        check_axes(self.axes, "hand.axes")


#: what a hand target may be (``target.kind``)
TARGET_KINDS = ("circle", "waypoints", "csv")


@dataclass(frozen=True)
class Target:
    """The hand target r_d(t) of Eq. 24: the paper's circle (Eq. 26-27) or a path through
    points (beyond the paper; docs/assumptions.md, row 62).

    Attributes:
        kind: ``circle`` (the default, Eq. 26-27), ``waypoints`` (``times_s`` and ``points_m``)
            or ``csv`` (``file``). A path passes through each point at its time: a cubic spline
            at rest at its first and last point (clamped, twice continuously differentiable),
            held at the first point before its first time and at the last after its last.
        center_m: (y_c, z_c) planar or (x, y, z) spatial [m] (circle).
        radius_m: circle radius [m] (circle).
        period_s: time of one turn [s] (circle).
        u, v: in-plane axes for a spatial circle (3,) [-]; planar: (y, z) (circle).
        times_s: the waypoints' times [s], increasing, the first >= 0 (waypoints).
        points_m: the waypoints [m], one per time: (h, w) in the plane of a planar arm, (x, y,
            z) for a spatial one (waypoints).
        file: a CSV file with the header ``t_s,x_m,y_m,z_m`` (spatial arms) or ``t_s`` and the
            two plane coordinates of a planar arm (``t_s,y_m,z_m`` for the paper's), one
            waypoint per row; a path relative to the scenario file (csv).
    """

    kind: Literal["circle", "waypoints", "csv"] = "circle"
    center_m: Vec = (0.9, 0.5)
    radius_m: float = 0.2
    period_s: float = 10.0
    u: Vec = (1.0, 0.0, 0.0)
    v: Vec = (0.0, 1.0, 0.0)
    times_s: tuple[float, ...] = ()
    points_m: tuple[tuple[float, ...], ...] = ()
    file: str = ""

    def __post_init__(self) -> None:
        given = [name for name, value in (("times_s", self.times_s),
                                          ("points_m", self.points_m), ("file", self.file))
                 if value]
        allowed = {"circle": (), "waypoints": ("times_s", "points_m"), "csv": ("file",)}
        wrong = [name for name in given if name not in allowed[self.kind]]
        if wrong:
            used = {"times_s": "waypoints", "points_m": "waypoints", "file": "csv"}[wrong[0]]
            raise ScenarioError(f"target.{wrong[0]}: only for kind = '{used}', but kind = "
                                f"'{self.kind}'")
        if self.kind == "csv" and not self.file:
            raise ScenarioError("target.file: kind = 'csv' needs a CSV file of waypoints "
                                "(t_s and the coordinates in m)")
        if self.kind == "waypoints":
            check_waypoints(self.times_s, [len(p) for p in self.points_m], "target")


def require_circle(sc: Scenario, command: str) -> None:
    """Refuse, in one line, a scenario whose target is not a circle in a study that moves the
    circle's centre (``bracing sweep``, ``bracing brace-map``): its centre would be ignored."""
    if sc.target.kind != "circle":
        raise ScenarioError(
            f"target.kind: {command} varies the centre of the target circle (Eq. 26-27), but "
            f"scenario {sc.name} has a '{sc.target.kind}' target; use `bracing optimize "
            f"SCENARIO --vary KEY=LO:HI`, which varies any scenario field")


def check_waypoints(times: Sequence[float], sizes: Sequence[int], where: str) -> None:
    """Waypoints of a path target: at least 2, increasing times from >= 0 s, one point of 2 or
    3 coordinates per time, all of the same size; else one line naming ``where``'s field."""
    if len(times) < 2:
        raise ScenarioError(f"{where}.times_s: need at least 2 waypoints, got {len(times)}")
    if len(sizes) != len(times):
        raise ScenarioError(f"{where}.points_m: need one point per time ({len(times)}), got "
                            f"{len(sizes)}")
    if times[0] < 0:
        raise ScenarioError(f"{where}.times_s: the first time must be >= 0 s, got {times[0]}")
    for k in range(1, len(times)):
        if not times[k] > times[k - 1]:
            raise ScenarioError(f"{where}.times_s: times must increase, got {times[k]} s after "
                                f"{times[k - 1]} s (waypoint {k})")
    if any(s not in (2, 3) for s in sizes) or len(set(sizes)) > 1:
        raise ScenarioError(f"{where}.points_m: every point needs 2 (planar) or 3 (spatial) "
                            f"coordinates in m, the same for all; got sizes {sorted(set(sizes))}")


@dataclass(frozen=True)
class Motor:
    """Motor and drive constants of Sec. 4.1 (each a number or one value per joint).

    Attributes:
        D: joint viscous friction [N·m·s/rad].
        Kt: motor torque constant [N·m/A].
        R: resistance [ohm].
        L: inductance [H].
        Im: rotor inertia [kg·m^2].
        k: reduction ratio [-].
        dm: reducer viscous friction (motor side) [N·m·s/rad].
        Km: joint torque constant [N·m/A]; default k·Kt.
        Jm: joint-side rotor inertia [kg·m^2]; default k^2·Im.
        Dm: joint-side reducer friction [N·m·s/rad]; default k^2·dm.
        Kv: torque-to-voltage gain [V/(N·m)]; default R/Km.
        voltage_limit_V: the drives' voltage limit |v| [V] (see ``limits``); empty: none.
        current_loop_gain_V_per_A: 0 (the default): the paper's voltage-driven motors, v = K_v
            tau (Eq. 25). K_i > 0 [V/A]: current-controlled drives, v = K_v tau + K_m dq +
            K_i (tau / K_m - i), whose current follows tau / K_m within L / (R + K_i).
        initial_current: the currents i(0) [A]: ``zero`` (the paper's start, i(0) = 0),
            ``command`` (i(0) = K_m^-1 tau(0), the currents of the initial torque command: the
            drive starts in electrical equilibrium) or ``auto`` (the default: ``command`` at the
            joints with a current loop, K_i > 0, ``zero`` at the voltage-driven ones of Eq. 25;
            docs/assumptions.md, row 64).
    """

    D: float | tuple[float, ...] = 2.9
    Kt: float | tuple[float, ...] = 0.2
    R: float | tuple[float, ...] = 0.6
    L: float | tuple[float, ...] = 0.1
    Im: float | tuple[float, ...] = 1.64e-4
    k: float | tuple[float, ...] = 3.0
    dm: float | tuple[float, ...] = 0.1
    Km: float | tuple[float, ...] | None = None
    Jm: float | tuple[float, ...] | None = None
    Dm: float | tuple[float, ...] | None = None
    Kv: float | tuple[float, ...] | None = None
    voltage_limit_V: float | tuple[float, ...] | None = None
    current_loop_gain_V_per_A: float | tuple[float, ...] = 0.0
    initial_current: Literal["auto", "zero", "command"] = "auto"


@dataclass(frozen=True)
class LimitAvoidance:
    """Joint-limit avoidance in the null space of the task (beyond the paper; Eq. 24 extended,
    docs/assumptions.md, row 63).

    A posture torque -K_lim grad U(theta) of a smooth barrier U on the URDF position limits,
    projected into the null space of the task (the hand's task axes, the brace points' position
    terms and, when braced, B of Eq. 16): it moves the arm's self-motion away from its limits
    without changing the hand's, the brace points' or the brace force's accelerations.

    Attributes:
        enabled: add the posture torque (off: the paper's controllers as they are).
        gain: K_lim, the torque [N·m] (a force [N] at a prismatic joint) at a limit, > 0; a
            number or one per joint.
        margin: the band inside each limit where the barrier acts, as a fraction of the
            joint's range, in (0, 0.5].
    """

    enabled: bool = False
    gain: float | tuple[float, ...] = 20.0
    margin: float = 0.1

    def __post_init__(self) -> None:
        gains = self.gain if isinstance(self.gain, tuple) else (self.gain,)
        if not all(g > 0 for g in gains):
            raise ScenarioError(f"limit_avoidance.gain: must be > 0 (N·m or N), got "
                                f"{_shown(self.gain)}")
        if not 0 < self.margin <= 0.5:
            raise ScenarioError(f"limit_avoidance.margin: a fraction of the joint range in "
                                f"(0, 0.5], got {self.margin}")


@dataclass(frozen=True)
class Numerics:
    """Integration and regularisation settings.

    Attributes:
        rtol, atol: error tolerances of the Dormand-Prince integrator.
        max_step_s: largest integration step [s].
        slip_width_mps: width w [m/s] of the smooth sign of the sliding direction (Eq. 6).
        baumgarte_alpha, baumgarte_beta: constraint stabilisation gains [1/s].
        painleve_ratio: stop when A of Eq. 19 falls below this fraction of M_c P.
        energy_start_s: start time [s] of E* (Eq. 34).
    """

    rtol: float = 1e-6
    atol: float = 1e-8
    max_step_s: float = 0.05
    slip_width_mps: float = 0.005
    baumgarte_alpha: float = 20.0
    baumgarte_beta: float = 20.0
    painleve_ratio: float = 1e-3
    energy_start_s: float = 3.0

    def __post_init__(self) -> None:
        positive = ("rtol", "atol", "max_step_s", "slip_width_mps")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ScenarioError(f"numerics.{name}: must be > 0, got {getattr(self, name)}")
        if self.rtol >= 1:
            raise ScenarioError(f"numerics.rtol: must be < 1, got {self.rtol}")
        for name in ("baumgarte_alpha", "baumgarte_beta", "energy_start_s"):
            if getattr(self, name) < 0:
                raise ScenarioError(f"numerics.{name}: must be >= 0, got {getattr(self, name)}")
        if not 0 < self.painleve_ratio < 1:
            raise ScenarioError(
                f"numerics.painleve_ratio: must be in (0, 1), got {self.painleve_ratio}")


@dataclass(frozen=True)
class Scenario:
    """One simulation: robot, tasks, drives, numerics.

    Attributes:
        name: scenario name.
        description: free text.
        robot: a name in ``robots/``, a URDF path, or an example-robot-data arm (``erd:ur5``).
        hand_frame: the hand frame.
        payload_frame: frame of the payload point mass; empty: the frame named ``payload`` if
            the robot has one, else the hand point.
        payload_kg: payload mass M [kg], >= 0 (constant; see ``payload_schedule``).
        payload_schedule: the payload as a function of time, [[t_s, kg], ...] with increasing
            (or equal: a step) times; linear between the pairs and constant outside; empty:
            ``payload_kg`` throughout.
        locked_joints: joints held at their neutral value.
        mode: ``braced`` (Eq. 25) or ``free`` (Eq. 31).
        free_controller: the law of a free arm (and of a released brace point):
            ``jacobian_transpose`` (Eq. 31, the paper's) or ``gravity_compensated``
            (v = K_v (J_4^T [...] + g(q)), a fair free baseline).
        limits: what a joint or actuator limit does: ``report`` (an event in the summary),
            ``stop`` (the run ends there) or ``saturate`` (the command is clipped at the effort
            and voltage limits; position and velocity breaches are reported).
        duration_s: T [s].
        output_dt_s: sampling interval of the outputs [s].
        lift_off: what a brace force below zero does: ``stop`` the run, or ``continue`` as a free
            arm that can touch down again.
        lift_off_gap_m: with ``continue``, the height [m] a lifted brace point must rise above
            its surface before the controller lets it go (Eq. 31 for it instead of Eq. 25);
            below it a brief flight ends in a touch-down under the bracing controller.
        initial_q_rad: an explicit initial configuration [rad]; empty: inverse kinematics.
        ik_branch: for planar two-link segments, the side of the middle joint: ``up`` (above the
            chord, the paper's pose) or ``down``.
        pseudo_inverse: the inverse of B in Eq. 23: ``moore_penrose`` (the paper's
            B^+ = B^T (B B^T)^-1) or ``inertia_weighted`` (B^# = M B^T (B M B^T)^-1 =
            C_q^T M_c^-1, whose force term loads the joints that move the brace points instead
            of the lightest ones; for spatial arms with light wrists).
        ik_seed_q_rad: the configuration [rad] whose nearest solution the inverse kinematics
            of a spatial arm takes; empty: the robot's SRDF ``default``, else q = 0 (clipped
            into the joint limits).
        braces, hand, target, motor, numerics, estimator, placement, sensors,
            limit_avoidance: see their classes.
    """

    name: str = "unnamed"
    description: str = ""
    robot: str = "planar4r"
    hand_frame: str = "hand"
    payload_frame: str = ""
    payload_kg: float = 0.0
    payload_schedule: tuple[tuple[float, ...], ...] = ()
    locked_joints: tuple[str, ...] = ()
    mode: Literal["braced", "free"] = "braced"
    free_controller: Literal["jacobian_transpose", "gravity_compensated"] = "jacobian_transpose"
    limits: Literal["report", "stop", "saturate"] = "report"
    duration_s: float = 30.0
    output_dt_s: float = 0.01
    lift_off: Literal["stop", "continue"] = "stop"
    lift_off_gap_m: float = 1e-3
    initial_q_rad: tuple[float, ...] = ()
    ik_branch: Literal["up", "down"] = "up"
    ik_seed_q_rad: tuple[float, ...] = ()
    pseudo_inverse: Literal["moore_penrose", "inertia_weighted"] = "moore_penrose"
    braces: tuple[Brace, ...] = (Brace(frame="elbow", initial_m=(0.4, 0.0)),)
    hand: Hand = field(default_factory=Hand)
    target: Target = field(default_factory=Target)
    motor: Motor = field(default_factory=Motor)
    numerics: Numerics = field(default_factory=Numerics)
    estimator: Estimator = field(default_factory=Estimator)
    placement: Placement = field(default_factory=Placement)
    sensors: Sensors = field(default_factory=Sensors)
    limit_avoidance: LimitAvoidance = field(default_factory=LimitAvoidance)

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ScenarioError(f"duration_s: must be > 0 s, got {self.duration_s}")
        if not 0 < self.output_dt_s <= self.duration_s:
            raise ScenarioError(
                f"output_dt_s: must be in (0, duration_s], got {self.output_dt_s}")
        if self.duration_s / self.output_dt_s > MAX_SAMPLES:
            raise ScenarioError(
                f"duration_s: {self.duration_s} s at output_dt_s = {self.output_dt_s} s makes "
                f"{self.duration_s / self.output_dt_s:.3g} samples; at most {MAX_SAMPLES:.0e} "
                "(raise output_dt_s)")
        if self.payload_kg < 0:
            raise ScenarioError(f"payload_kg: must be >= 0 kg, got {self.payload_kg}")
        if not self.lift_off_gap_m > 0:
            raise ScenarioError(f"lift_off_gap_m: must be > 0 m, got {self.lift_off_gap_m}")
        prev = -math.inf
        for k, pair in enumerate(self.payload_schedule):
            if len(pair) != 2 or not (math.isfinite(pair[0]) and math.isfinite(pair[1])):
                raise ScenarioError(f"payload_schedule[{k}]: need [t_s, kg], got {list(pair)}")
            if pair[0] < prev or pair[0] < 0:
                raise ScenarioError(f"payload_schedule[{k}]: times must be >= 0 s and not "
                                    f"decrease, got {pair[0]} after {prev}")
            if pair[1] < 0:
                raise ScenarioError(f"payload_schedule[{k}]: the payload must be >= 0 kg, "
                                    f"got {pair[1]}")
            prev = pair[0]
        if self.payload_schedule and self.payload_kg != 0:
            raise ScenarioError("payload_kg: give either payload_kg or payload_schedule, not "
                                "both")

    def to_dict(self) -> dict[str, Any]:
        return _to_plain(dataclasses.asdict(self))

    def with_overrides(self, overrides: Sequence[str] | str) -> Scenario:
        """This scenario with ``KEY=VALUE`` overrides (a list of them, or one string)."""
        return from_dict(apply_overrides(self.to_dict(), overrides))


# ------------------------------------------------------------------------------- conversion
def _to_plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_to_plain(v) for v in obj]
    return obj


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is str:
        return "a string"
    if tp is bool:
        return "true or false"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in get_args(tp) if a is not type(None))
    if origin is tuple:
        return f"a list of {_type_name(get_args(tp)[0]).removeprefix('a ').removeprefix('an ')}s"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


_SHOWN = reprlib.Repr()
_SHOWN.maxlist = _SHOWN.maxtuple = 12
_SHOWN.maxdict = 8
_SHOWN.maxstring = _SHOWN.maxother = 80


def _shown(value: Any) -> str:
    """``repr(value)`` for a message, shortened when long (``[1, 2, ...]``, ``'abc...xyz'``)."""
    return _SHOWN.repr(value)


def _convert(value: Any, tp: Any, where: str) -> Any:
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, where)
            except ScenarioError as exc:
                errors.append(str(exc))
        if isinstance(value, float) and not math.isfinite(value):
            raise ScenarioError(f"{where}: must be finite, got {_shown(value)}")
        if isinstance(value, (list, tuple)):
            bad = [v for v in value if isinstance(v, float) and not math.isfinite(v)]
            if bad:
                raise ScenarioError(f"{where}: must be finite, got {_shown(list(value))}")
        if len(errors) == 1:   # one real alternative (X | None): its own, precise message
            raise ScenarioError(errors[0])
        raise ScenarioError(f"{where}: must be {_type_name(tp)}, got {_shown(value)}")
    if origin is Literal:
        if value not in get_args(tp):
            raise ScenarioError(f"{where}: must be {_type_name(tp)}, got {_shown(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: must be a number, got {_shown(value)}")
        if isinstance(value, int) and abs(value) >= 2**1024:   # float() would overflow
            raise ScenarioError(f"{where}: must be finite, got an integer beyond 1.8e308")
        if not math.isfinite(value):
            raise ScenarioError(f"{where}: must be finite, got {_shown(value)}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where}: must be an integer, got {_shown(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where}: must be a string, got {_shown(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where}: must be true or false, got {_shown(value)}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"{where}: must be {_type_name(tp)}, got {_shown(value)}")
        item = get_args(tp)[0]
        return tuple(_convert(v, item, f"{where}[{k}]") for k, v in enumerate(value))
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ScenarioError(f"{where}: must be a table, got {_shown(value)}")
        return _build(tp, value, where)
    raise ScenarioError(f"{where}: unsupported field type {tp}")  # pragma: no cover


@functools.cache
def _type_hints(cls: Any) -> dict[str, Any]:
    """typing.get_type_hints of a scenario dataclass, once per class (it evaluates every
    annotation's string each call: 60 % of loading a scenario before)."""
    return typing.get_type_hints(cls)


def _build(cls: Any, data: dict[str, Any], where: str = "") -> Any:
    hints = _type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    kwargs = {}
    for key, value in data.items():
        path = f"{where}.{key}" if where else key
        if key not in names:
            raise ScenarioError(f"{path}: unknown field; allowed: {', '.join(names)}")
        kwargs[key] = _convert(value, hints[key], path)
    try:
        return cls(**kwargs)
    except ScenarioError as exc:
        msg = str(exc)
        if where and not msg.startswith((f"{where}.", f"{where}:")):
            msg = f"{where}.{msg}"   # the class's own check names its fields without the table
        raise ScenarioError(msg) from None


def from_dict(data: dict[str, Any]) -> Scenario:
    """A :class:`Scenario` from plain data (as read from TOML or JSON), strictly validated."""
    if not isinstance(data, dict):
        raise ScenarioError("scenario: must be a table of fields")
    check_nesting(data)
    return typing.cast(Scenario, _build(Scenario, data))


# ---------------------------------------------------------------------------------- nesting
Path_ = list[str | int]


def field_name(path: Sequence[str | int]) -> tuple[str, int]:
    """The scenario field a path of keys and list indices lies in, as the messages write it
    (``motor.D``, ``braces[0].online_targets``), and how many parts of the path it takes: the
    path is followed while it names fields of the scenario's tables; the first part that is no
    table (a value, or an unknown key) ends it."""
    tp: Any = Scenario
    out, used = "", 0
    for part in path:
        if isinstance(part, int):
            inner = get_args(tp)[0] if get_origin(tp) is tuple and get_args(tp) else None
            if inner is None or not dataclasses.is_dataclass(inner):
                break
            out, tp, used = f"{out}[{part}]", inner, used + 1
            continue
        out, used = (f"{out}.{part}" if out else str(part)), used + 1
        hints = typing.get_type_hints(tp) if dataclasses.is_dataclass(tp) else {}
        if part not in hints:
            break
        tp = hints[part]
        if not dataclasses.is_dataclass(tp) and not (
                get_origin(tp) is tuple and get_args(tp)
                and dataclasses.is_dataclass(get_args(tp)[0])):
            break
    return out or "scenario", used


def _deepest(value: Any, limit: int = MAX_NESTING) -> tuple[int, Path_]:
    """(the nesting depth of lists and tables in ``value``, the path to the first list or table
    found more than ``limit`` levels down, or [] when none is); iterative, so any depth is
    measured."""
    deepest, first = 0, None
    stack: list[tuple[Any, int, Path_]] = [(value, 0, [])]
    while stack:
        v, depth, path = stack.pop()
        if isinstance(v, dict):
            items: Any = v.items()
        elif isinstance(v, (list, tuple)):
            items = enumerate(v)
        else:
            continue
        depth += 1
        deepest = max(deepest, depth)
        if depth > limit and first is None:
            first = path
        stack.extend((child, depth, [*path, key]) for key, child in items)
    return deepest, first or []


def _too_deep(field: str, depth: int | None) -> ScenarioError:
    levels = f"{depth} levels" if depth else "too deeply to parse"
    return ScenarioError(f"{field}: lists or tables nested {levels}; no scenario field nests "
                         f"more than {MAX_NESTING}")


def check_nesting(data: Any, where: str = "") -> None:
    """Refuse plain data nested more than :data:`MAX_NESTING` levels deep in one line that
    names the field (``where``: the field whose value ``data`` is; empty: ``data`` is a whole
    scenario, whose fields sit up to 3 levels down: its table, ``braces``, a brace's table)."""
    limit = MAX_NESTING + (0 if where else 3)
    depth, path = _deepest(data, limit)
    if depth <= limit:
        return
    if where:
        raise _too_deep(where, depth)
    field, used = field_name(path)
    value = data
    for part in path[:used]:
        value = value[part]
    raise _too_deep(field, _deepest(value)[0])


def _nesting_path(text: str, toml: bool) -> Path_:
    """The keys and indices down to the first list or table nested more than
    :data:`MAX_NESTING` levels deep in JSON or TOML text (for the message of a file too deep
    for its parser; best effort: strings, comments and table headers are skipped, keys
    followed)."""
    stack: list[list[Any]] = []   # [kind, key or index, expecting a key]
    table: Path_ = []             # TOML: the current [table] header
    key: Path_ = []               # the key being assigned (TOML: at the top of a value)
    pending: list[str] = []       # the last bare or quoted key read
    seen: dict[str, int] = {}     # TOML: [[array]] headers met so far
    i, n, line_start = 0, len(text), True
    while i < n:
        c = text[i]
        if c == "\n":
            line_start, i = True, i + 1
            continue
        if c in " \t\r":
            i += 1
            continue
        if toml and c == "#":
            i = text.find("\n", i) if "\n" in text[i:] else n
            continue
        if toml and not stack and line_start and c == "[":
            end = text.find("\n", i)
            end = n if end < 0 else end
            header = text[i:end].split("#")[0].strip()
            table = [part.strip().strip("\"'") for part in header.strip("[]").split(".")]
            if header.startswith("[["):   # an array of tables: its k-th entry
                seen[header] = seen.get(header, -1) + 1
                table.append(seen[header])
            i = end
            continue
        line_start = False
        if c in "\"'":
            quote = text[i:i + 3] if text[i:i + 3] in ('"""', "'''") else c
            j = i + len(quote)
            while j < n and not text.startswith(quote, j):
                j += 2 if c == '"' and text[j] == "\\" else 1
            pending = [text[i + len(quote):j]]
            i = j + len(quote)
            continue
        if c in "[{":
            stack.append([c, 0 if c == "[" else None, c == "{"])
            if len(stack) > MAX_NESTING:
                return [*table, *key, *(e[1] for e in stack[:-1] if e[1] is not None)]
        elif c in "]}":
            if stack:
                stack.pop()
            if toml and not stack:
                key = []
        elif c == ",":
            if stack and stack[-1][0] == "[":
                stack[-1][1] += 1
            elif stack:
                stack[-1][2] = True
        elif c in ":=":
            if stack and stack[-1][0] == "{" and stack[-1][2]:
                stack[-1][1], stack[-1][2] = ".".join(pending), False
            elif toml and not stack:
                key = [part.strip().strip("\"'") for part in ".".join(pending).split(".")]
        else:
            j = i
            while j < n and (text[j].isalnum() or text[j] in "_-."):
                j += 1
            pending = [text[i:max(j, i + 1)]]
            i = max(j, i + 1)
            continue
        i += 1
    return [*table, *key]


# -------------------------------------------------------------------------------- overrides
def _parse_value(text: str, key: str) -> Any:
    """VALUE of ``--set KEY=VALUE``: JSON when it parses, else the text itself."""
    try:
        value = json.loads(text)
    except ValueError:   # JSONDecodeError, or an integer of more than 4300 digits
        return text
    except RecursionError:   # thousands of [ or {: too deep for the parser itself
        raise _too_deep(f"--set {key}", None) from None
    check_nesting(value, f"--set {key}")
    return value


def apply_overrides(data: dict[str, Any], overrides: Sequence[str] | str) -> dict[str, Any]:
    """Apply ``KEY=VALUE`` overrides (dotted keys, list indices) to complete scenario data
    (as :meth:`Scenario.to_dict` gives): every key must already exist. A single string is one
    override (``"payload_kg=0.4"``), not a sequence of characters."""
    check_nesting(data)
    out = json.loads(json.dumps(data))
    items = [overrides] if isinstance(overrides, str) else list(overrides)
    for item in items:
        if not isinstance(item, str):
            raise ScenarioError(f"overrides: each must be a 'KEY=VALUE' string, got {item!r}")
        key, eq, text = item.partition("=")
        if not eq:
            raise ScenarioError(f"--set {item}: must be KEY=VALUE")
        parts = key.strip().split(".")
        if not all(parts):
            raise ScenarioError(f"--set {item}: empty key")
        node: Any = out
        for depth, part in enumerate(parts):
            here = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ScenarioError(f"--set {key}: '{here}' needs an index 0..{len(node) - 1}")
                slot: Any = int(part)
            elif isinstance(node, dict):
                if part not in node:
                    raise ScenarioError(
                        f"--set {key}: unknown key '{here}'; allowed here: {', '.join(node)}")
                slot = part
            else:
                raise ScenarioError(f"--set {key}: '{'.'.join(parts[:depth])}' has no fields")
            if depth == len(parts) - 1:
                node[slot] = _parse_value(text, key.strip())
            else:
                node = node[slot]
    return out


# ---------------------------------------------------------------------------------- loading
#: the fields that hold a path, as (table, key) with "*" for each entry of a list, and the data
#: folder (:mod:`bracing.resources`) where a packaged file of that kind is found by name;
#: ``target.file`` is the trajectory file of a target that has one
PATH_FIELDS: tuple[tuple[tuple[str, ...], str | None], ...] = (
    (("robot",), "robots"), (("braces", "*", "map"), "maps"), (("target", "file"), None))


def _is_robot_path(spec: str) -> bool:
    """Whether a ``robot`` value is a path (a ``.urdf`` file, or any value with a folder in it)
    rather than a name (``planar4r``, ``ur5``, ``erd:panda``)."""
    return spec.lower().endswith(".urdf") or "/" in spec or "\\" in spec or spec.startswith("~")


def _resolved(value: str, base: Path, kind: str | None) -> str:
    """A path field's value made absolute: relative to ``base`` (the scenario file's folder)
    where that file exists, else the packaged file of ``kind`` it names, else ``base / value``
    (whose "no such file" then names the folder it was looked for in)."""
    path = Path(value).expanduser()
    if path.is_absolute():
        return str(path)
    here = base / path
    if not here.exists() and kind is not None:
        packaged = packaged_file(kind, value)
        if packaged is not None:
            return str(packaged.resolve())
    return os.path.normpath(here)


def map_paths(data: dict[str, Any], fn: Callable[[str, str | None], str]) -> dict[str, Any]:
    """Replace, in place, every path of :data:`PATH_FIELDS` in scenario data by ``fn(path,
    kind)`` (a robot's name is not a path: left as it is); returns ``data``."""
    def visit(node: Any, keys: tuple[str, ...], kind: str | None) -> None:
        head, rest = keys[0], keys[1:]
        items = (list(enumerate(node)) if head == "*" and isinstance(node, list) else
                 [(head, node[head])] if isinstance(node, dict) and head in node else [])
        for slot, value in items:
            if rest:
                visit(value, rest, kind)
            elif isinstance(value, str) and value and (kind != "robots"
                                                        or _is_robot_path(value)):
                node[slot] = fn(value, kind)

    for keys, kind in PATH_FIELDS:
        visit(data, keys, kind)
    return data


def resolve_paths(data: dict[str, Any], base: Path) -> dict[str, Any]:
    """Scenario data (as read from its file) with every path field of :data:`PATH_FIELDS`
    relative to ``base`` [an absolute folder] made absolute; names (a robot's) stay names."""
    return map_paths(data, lambda value, kind: _resolved(value, base, kind))


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load_scenario(spec: str, overrides: Sequence[str] | str | None = None) -> Scenario:
    """Load a scenario by name (``scenarios/NAME.toml``, from any folder) or path, then apply
    overrides (a list of ``KEY=VALUE`` strings, or one such string).

    Paths in the file (``robot``, ``braces.N.map``, ``target.file``) are relative to the file's
    folder; a packaged scenario's to the packaged data folder (:func:`bracing.resources.data_root`),
    where a path that is not in the file's folder is also looked for. They come out absolute.
    """
    path = SCENARIO_DIR / f"{spec}.toml"
    packaged = path.is_file()
    if not packaged:
        path = Path(spec).expanduser()
    if not path.is_file():
        found = packaged_file("scenarios", spec)
        if found is None:
            raise ScenarioError(
                f"scenario: '{spec}' is neither a scenario name ({', '.join(scenario_names())}) "
                "nor a file")
        path, packaged = found, True
    try:
        text = path.read_text(encoding="utf-8")
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (OSError, ValueError) as exc:   # unreadable, not UTF-8, TOML/JSON errors, huge ints
        raise ScenarioError(f"scenario: {path.name} does not parse: {exc}") from None
    except RecursionError:   # thousands of [ or {: too deep for the parser itself
        where = field_name(_nesting_path(text, toml=path.suffix != ".json"))[0]
        raise ScenarioError(f"scenario: {path.name}: {_too_deep(where, None)}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario: {path.name} must hold a table of fields")
    try:
        check_nesting(data)
    except ScenarioError as exc:
        raise ScenarioError(f"scenario: {path.name}: {exc}") from None
    data.setdefault("name", path.stem)
    base = data_root() if packaged else Path(os.path.abspath(path)).parent
    scenario = from_dict(resolve_paths(data, base))
    return scenario.with_overrides(overrides) if overrides else scenario

