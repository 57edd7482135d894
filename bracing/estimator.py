"""The payload estimator of the online bracing controller: a generalised-momentum observer (the
Python twin of ``src/estimator.cpp``, ``observer_rates``).

The controller is not told the payload. It sees its currents i (so tau_m = K_m i), its joint
states (theta, theta_dot) and the contact torque tau_c = (J_c^T - J_t^T K) f_n of the brace
(Eq. 20). On the arm's payload-0 model (M_0, C_0, g_0), the generalised momentum p_0 = M_0 theta_dot
obeys dp_0/dt = tau_m + tau_c - D theta_dot + C_0^T theta_dot - g_0 - tau_P, where tau_P is the
torque the payload point mass costs. The observer

    dp_hat/dt = tau_m + tau_c - D theta_dot + C_0^T theta_dot - g_0 + r,   r = K_O (p_0 - p_hat)

gives dr/dt = K_O (-tau_P - r): r follows -tau_P with the time constant 1/K_O, without any joint
acceleration. The payload's static torque is m phi with phi = -J_P^T g_w (J_P the payload point's
Jacobian, g_w the gravity vector), so m_raw = -(phi . r) / (phi . phi), and the estimate follows
it through a first-order filter, dm_hat/dt = (sclip(m_raw) - m_hat) / tau_m (a smooth clip into
[0, m_max], :func:`bracing.problem.smooth_clip`). Neglecting
the payload's acceleration in phi costs |a_P| / g of the estimate (under 1 % on the paper's
circle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from bracing.errors import InvalidParameter
from bracing.problem import smooth_clip

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class ObserverGains:
    """Gains of the payload estimator.

    Attributes:
        observer_gain_per_s: K_O [1/s], > 0.
        time_constant_s: tau_m of the estimate's filter [s], > 0.
        max_kg: largest estimate [kg], > 0.
    """

    observer_gain_per_s: float = 20.0
    time_constant_s: float = 0.2
    max_kg: float = 10.0

    def __post_init__(self) -> None:
        for name in ("observer_gain_per_s", "time_constant_s", "max_kg"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val > 0):
                raise InvalidParameter(f"estimator.{name}: must be > 0, got {val}")


class PayloadObserver:
    """The observer of the module docstring on one Pinocchio model.

    Args:
        model: the arm without payload, armature = J_m (its Data is created here).
        payload_fid: frame id of the payload point.
        D: joint + reducer viscous friction (n,) [N·m·s/rad].
        gains: the observer's gains.
    """

    def __init__(self, model: pin.Model, payload_fid: int, D: np.ndarray,
                 gains: ObserverGains) -> None:
        self.model, self.data = model, model.createData()
        self.payload_fid = int(payload_fid)
        self.D = np.asarray(D, dtype=float)
        self.gains = gains
        self.g_w = np.asarray(model.gravity.linear, dtype=float).copy()

    def momentum(self, q: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
        """p_0 = M_0 theta_dot [N·m·s]."""
        return pin.crba(self.model, self.data, q).dot(dtheta)

    def rates(self, q: np.ndarray, dtheta: np.ndarray, tau_m: np.ndarray, tau_c: np.ndarray,
              p_hat: np.ndarray, m_hat: float) -> tuple[np.ndarray, float, float]:
        """(dp_hat/dt [N·m], dm_hat/dt [kg/s], m_raw [kg]) at one state."""
        model, data = self.model, self.data
        gains = self.gains
        p0 = pin.crba(model, data, q).dot(dtheta)
        C0 = pin.computeCoriolisMatrix(model, data, q, dtheta)
        g0 = pin.computeGeneralizedGravity(model, data, q)
        r = gains.observer_gain_per_s * (p0 - p_hat)
        dp_hat = tau_m + tau_c - self.D * dtheta + C0.T.dot(dtheta) - g0 + r
        J_P = pin.computeFrameJacobian(model, data, q, self.payload_fid, LWA)[:3]
        phi = -J_P.T.dot(self.g_w)
        m_raw = -float(phi.dot(r)) / (float(phi.dot(phi)) + 1e-12)
        dm_hat = (smooth_clip(m_raw, gains.max_kg) - m_hat) / gains.time_constant_s
        return dp_hat, dm_hat, m_raw
