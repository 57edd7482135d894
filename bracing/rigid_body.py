"""The rigid-body terms of the arm from Pinocchio's Python API (the Python twin of
``src/rigid_body.cpp``): M + J_m, h + g, M^-1 and g(q) of Eq. 20, and the point kinematics of
the hand and the brace points, r (Eq. 3), their linear world Jacobians J (Eq. 4) and classical
drifts J_dot theta_dot (the a_k0 of Eq. 12).

The model carries the motor inertia as armature, so crba gives M + J_m (Eq. 20). The payload is
part of the model passed in (:class:`bracing.dynamics.PayloadArm` sets it as inertia of its
link; the C++ core adds the point-mass formula of :mod:`bracing.problem` instead). The C++ core
computes the same terms with its own recursions on 3-vectors and Pinocchio's kinematics;
tests/test_native_rigid_body.py holds the two equal.

Names: q is Pinocchio's configuration (:meth:`bracing.problem.Problem.q_of`), dtheta the joint
rates theta_dot = v [rad/s or m/s].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from bracing.model import LWA


class BodyTerms(NamedTuple):
    """Pinocchio's terms at one state (q, dtheta).

    Attributes:
        M: M + J_m (n, n) [kg m^2] (a copy of ``data.M``).
        Minv: its inverse (n, n) [1/(kg m^2)].
        nle: h + g (n,) [N m] (a copy of ``data.nle``).
        hand: the hand's position r_4 (3,) [m].
        J_hand: its linear world Jacobian (3, n) [m/rad].
        brace_r: the brace points' positions (p, 3) [m] (Eq. 3), None when not asked for.
        brace_J: their linear world Jacobians (p, 3, n) [m/rad] (Eq. 4).
        brace_a0: their classical accelerations at theta_ddot = 0 (p, 3) [m/s^2] (Eq. 12).
        g: the generalised gravity g(q) (n,) [N m], None when not asked for.
    """

    M: np.ndarray
    Minv: np.ndarray
    nle: np.ndarray
    hand: np.ndarray
    J_hand: np.ndarray
    brace_r: np.ndarray | None
    brace_J: np.ndarray | None
    brace_a0: np.ndarray | None
    g: np.ndarray | None


def body_terms(model: pin.Model, data: pin.Data, q: np.ndarray, dtheta: np.ndarray,
               hand_fid: int, brace_fids: list[int] | None, gravity: bool) -> BodyTerms:
    """Every rigid-body term at (q, dtheta [rad/s]) for the hand frame ``hand_fid`` and the brace
    frames ``brace_fids`` (None: none), with g(q) when ``gravity``."""
    # M + J_m, h + g, joint Jacobians, velocities and the zero-ddq accelerations (drift)
    pin.computeAllTerms(model, data, q, dtheta)
    M = data.M.copy()   # data.M / data.nle are views into Data
    nle = data.nle.copy()
    Minv = pin.computeMinverse(model, data, q)   # a new array
    hand = pin.updateFramePlacement(model, data, hand_fid).translation   # of a new SE3
    J_hand = pin.getFrameJacobian(model, data, hand_fid, LWA)[:3]
    r = J = acc = None
    if brace_fids is not None:
        r = np.array([pin.updateFramePlacement(model, data, f).translation for f in brace_fids])
        J = np.array([pin.getFrameJacobian(model, data, f, LWA)[:3] for f in brace_fids])
        acc = np.array([pin.getFrameClassicalAcceleration(model, data, f, LWA).linear
                        for f in brace_fids])
    g = pin.computeGeneralizedGravity(model, data, q).copy() if gravity else None
    return BodyTerms(M=M, Minv=Minv, nle=nle, hand=hand, J_hand=J_hand, brace_r=r, brace_J=J,
                     brace_a0=acc, g=g)


def positions(model: pin.Model, data: pin.Data, q: np.ndarray,
              frame_ids: list[int]) -> np.ndarray:
    """The positions (len(frame_ids), 3) [m] of frames at q alone (forward kinematics)."""
    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[int(fid)].translation for fid in frame_ids]).reshape(-1, 3)
