// The controllers of Eq. 23-24 and 31 with the hand target of Eq. 26-27 and the torque clip
// (bracing/problem.py; the Python twin is bracing/control.py: CircleTarget.position,
// PathTarget.position, HandTask.torque, BracingController.p_term, null_space_rows,
// limit_torque, bracing_torque, FreeController.torque, Saturation):
//   p = J_h^T [Kp_h (r_d - r_h) + Kd_h (rdot_d - J_h theta_dot)]
//     + sum_{k in control} J_k^T [Kp_k (b_k - r_k) + Kd_k (bdot_k - rdot_k)]        (Eq. 24)
//     (+ N tau_U, the posture torque of the joint limits in the null space of the task rows X:
//      tau_U - X^T (X M^-1 X^T)^+ X M^-1 tau_U, with ``limit_avoidance``; beyond the paper)
//   braced: tau = B^+ (a - A f_nd) + (I - B^+ B) p, or C_q^T M_c^-1 (a - A f_nd - B p) + p (Eq. 23)
//   free:   tau = J_h^T [...] (+ N tau_U) (+ g(m))                                   (Eq. 31)
//   with ``saturate``: tau_j clipped to +-effort_limit_Nm[j]
// r_d is the circle of Eq. 26-27, or a path's clamped cubic spline piece (beyond the paper).
// (the voltage of Eq. 25 that the command becomes is motor.hpp's voltage_law)
#pragma once

#include <vector>

#include "constraint.hpp"
#include "problem.hpp"
#include "rigid_body.hpp"

namespace bracing {

//! r_d [m] and rdot_d [m/s] of Eq. 26-27 at t [s].
void circle_target(const Problem& pb, double t, Vec3& rd, Vec3& drd);

//! r_d [m] and rdot_d [m/s] of a path target at t [s]: its spline piece (problem.py).
void path_target(const Problem& pb, double t, Vec3& rd, Vec3& drd);

//! The hand target at t [s]: the path when the problem has one, else the circle.
inline void hand_target(const Problem& pb, double t, Vec3& rd, Vec3& drd) {
  if (pb.path)
    path_target(pb, t, rd, drd);
  else
    circle_target(pb, t, rd, drd);
}

//! d(rdot_d)/dt [m/s^2] of the hand target at t [s] (the exact Jacobian's time column):
//! -w^2 (r_d - c) on the circle (Eq. 26-27), 2 c2 + 6 c3 s on a path's piece (0 before t_0).
Vec3 target_acceleration(const Problem& pb, double t, const Vec3& rd);

//! out = the hand term of Eq. 24 / Eq. 31 [N m].
void hand_torque(const Problem& pb, const BodyTerms& body, const Vec& dtheta, const Vec3& rd,
                 const Vec3& drd, Vec& out);

//! Adds the brace terms of Eq. 24 for the points ``set`` to ``p_vec`` [N m]; b, bdot (p,).
void add_brace_torque(const Problem& pb, const BodyTerms& body, const ConstraintTerms& kin,
                      const std::vector<int>& set, const std::vector<Vec3>& b,
                      const std::vector<Vec3>& bdot, Vec& p_vec);

//! Scratch of bracing_torque and limit_torque (no allocation in the hot path).
struct ControlScratch {
  Vec fnd, w, lam, tau_u, xw;
  Mat rows, XMinv, G;
};

//! The task rows X (r, n) of the null space the posture torque keeps to: the hand's
//! (Kp_h / max|Kp_h| J_h) and, per point of ``set``, its position term's (Kp_k / max|Kp_k| J_k,
//! when Kp_k != 0) and its constraint row Cq_k.
void null_space_rows(const Problem& pb, const BodyTerms& body, const ConstraintTerms& kin,
                     const std::vector<int>& set, Mat& rows);

//! Adds N tau_U [N m or N], the posture torque of the joint limits at theta projected into the
//! null space of ``rows`` with the controller's M^-1, to ``out`` (problem.py, "Controller").
void add_limit_torque(const Problem& pb, const Eigen::Ref<const Vec>& theta, const Mat& Minv,
                      const Mat& rows, Vec& out, ControlScratch& scratch);

//! tau = Eq. 23 on the controller's force relation [N m].
void bracing_torque(const Problem& pb, const ForceRelation& rel, const Vec& p_vec, Vec& tau,
                    ControlScratch& scratch);

//! tau [N m] clipped to +-effort_limit_Nm with ``saturate`` (an infinite limit: none).
void saturate_torque(const Problem& pb, Vec& tau);

}  // namespace bracing
