"""The DC motor and reducer (Eq. 20-21, Sec. 4.1) against exact solutions, and its validation."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from helpers import D_JOINT, DM, IM, JM, K_RED, KM, KT, KV, L_H, R_OHM

from bracing.errors import InvalidParameter
from bracing.integrate import IntegratorStats, dopri5
from bracing.motor import DriveParameters


def _integrate(f, y0, t):  # type: ignore[no-untyped-def]
    out = np.empty((len(t), len(y0)))

    def keep(k, _t, y):  # type: ignore[no-untyped-def]
        out[k] = y

    stats = IntegratorStats()
    dopri5(f, np.asarray(y0, float), t, rtol=1e-11, atol=1e-13, on_sample=keep, stats=stats)
    return out, stats


@pytest.mark.parametrize("per_joint", [False, True], ids=["paper", "per-joint"])
def test_locked_rotor_current_is_the_exact_rl_step_response(per_joint: bool) -> None:
    """dq = 0 held, constant v: i(t) = v/R (1 - exp(-R t / L))."""
    if per_joint:
        R, L = np.array([0.6, 1.0, 2.0, 0.3]), np.array([0.1, 0.05, 0.2, 0.01])
        drive = DriveParameters.from_paper(4, R=R.tolist(), L=L.tolist())
    else:
        R, L = np.full(4, R_OHM), np.full(4, L_H)
        drive = DriveParameters.from_paper(4)
    v = np.array([1.0, -2.0, 0.5, 3.0])
    t = np.linspace(0.0, 1.5, 151)
    dq0 = np.zeros(4)
    i_num, stats = _integrate(lambda _t, i: drive.current_rate(v, i, dq0), np.zeros(4), t)
    i_exact = v / R * (1.0 - np.exp(-np.outer(t, R / L)))
    err = np.abs(i_num - i_exact).max()
    print(
        f"locked rotor ({'per joint' if per_joint else 'paper'}): max |i - exact| = {err:.2e} A "
        f"({stats.steps} steps)"
    )
    assert err < 1e-8
    # the response really approached its steady state v / R (not a trivially small signal)
    np.testing.assert_allclose(i_num[-1], v / R, rtol=2 * np.exp(-(R / L).min() * t[-1]))


def test_motor_driving_a_rotor_matches_the_matrix_exponential() -> None:
    """One joint, pure inertia J = J_m + J_l with viscosity D + D_m, Eq. 20-21 (no gravity):
    J ddq = K_m i - (D + D_m) dq, L di/dt = v - R i - K_m dq. Linear: x(t) from expm."""
    drive = DriveParameters.from_paper(1)
    J = JM + 0.05  # a load of 0.05 kg·m^2 [kg·m^2]
    v = 2.0  # [V]

    def f(_t, x):  # type: ignore[no-untyped-def]
        _q, dq, i = x
        ddq = (drive.torque(np.array([i]))[0] - drive.D_total[0] * dq) / J
        di = drive.current_rate(np.array([v]), np.array([i]), np.array([dq]))[0]
        return np.array([dq, ddq, di])

    t = np.linspace(0.0, 2.0, 41)
    x_num, _ = _integrate(f, [0.0, 0.0, 0.0], t)
    Dt = D_JOINT + DM
    A = np.array([[0, 1, 0], [0, -Dt / J, KM / J], [0, -KM / L_H, -R_OHM / L_H]])
    b = np.array([0.0, 0.0, v / L_H])
    # augmented exponential for the constant input
    Aug = np.zeros((4, 4))
    Aug[:3, :3], Aug[:3, 3] = A, b
    x_exact = np.array([(scipy.linalg.expm(Aug * tk) @ np.array([0, 0, 0, 1.0]))[:3] for tk in t])
    err = np.abs(x_num - x_exact).max()
    print(f"motor + rotor: max |x - expm| = {err:.2e}")
    assert err < 1e-8
    # steady speed: K_m v / (R Dt + K_m^2)
    assert x_exact[-1, 1] == pytest.approx(KM * v / (R_OHM * Dt + KM**2), rel=1e-3)


def test_derived_constants_follow_the_reducer_ratio() -> None:
    d = DriveParameters.from_paper(4)
    np.testing.assert_allclose(d.Km, K_RED * KT, rtol=1e-15)
    np.testing.assert_allclose(d.Jm, K_RED**2 * IM, rtol=1e-15)
    np.testing.assert_allclose(d.Dm, K_RED**2 * 0.1, rtol=1e-15)  # d_m = 0.1 N·m·s/rad
    np.testing.assert_allclose(d.Jm, JM, rtol=1e-15)
    np.testing.assert_allclose(d.Kv, R_OHM / (K_RED * KT), rtol=1e-15)
    np.testing.assert_allclose(d.Kv, KV, rtol=1e-15)
    np.testing.assert_allclose(d.D, D_JOINT)
    np.testing.assert_allclose(d.R, R_OHM)
    np.testing.assert_allclose(d.L, L_H)
    np.testing.assert_allclose(d.D_total, D_JOINT + DM, rtol=1e-15)
    np.testing.assert_allclose(
        d.torque(np.array([1.0, 2.0, -1.0, 0.0])), [0.6, 1.2, -0.6, 0.0], rtol=1e-15
    )
    # explicit joint-side values replace the derived ones; per-joint lists are kept in order
    e = DriveParameters.from_paper(
        4, Km=0.5, Jm=[1e-3, 2e-3, 3e-3, 4e-3], Dm=0.0, Kv=2.0, k=[1.0, 2.0, 3.0, 4.0]
    )
    np.testing.assert_allclose(e.Km, 0.5)
    np.testing.assert_allclose(e.Jm, [1e-3, 2e-3, 3e-3, 4e-3])
    np.testing.assert_allclose(e.Dm, 0.0)
    np.testing.assert_allclose(e.Kv, 2.0)
    f = DriveParameters.from_paper(4, k=[1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(f.Km, [0.2, 0.4, 0.6, 0.8], rtol=1e-15)
    np.testing.assert_allclose(f.Jm, IM * np.array([1.0, 4.0, 9.0, 16.0]), rtol=1e-15)
    np.testing.assert_allclose(f.Kv, R_OHM / np.array([0.2, 0.4, 0.6, 0.8]), rtol=1e-15)


@pytest.mark.parametrize(
    "field,value",
    [
        ("R", 0.0),
        ("R", -0.6),
        ("L", 0.0),
        ("L", -0.1),
        ("Kt", 0.0),
        ("Kt", -0.2),
        ("k", 0.0),
        ("Km", 0.0),
        ("Kv", -1.0),
        ("D", -2.9),
        ("dm", -0.1),
        ("Im", -1e-4),
        ("Jm", -1e-3),
        ("Dm", -1.0),
        ("R", [0.6, 0.6]),
        ("L", [0.1] * 5),
        ("Kt", [[0.2] * 4]),
        ("R", float("nan")),
        ("L", float("inf")),
        ("R", [0.6, 0.6, 0.0, 0.6]),
    ],
)
def test_bad_motor_constants_are_refused_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(InvalidParameter) as exc:
        DriveParameters.from_paper(4, **{field: value})
    msg = str(exc.value)
    assert f"motor.{field}:" in msg
    assert "\n" not in msg
