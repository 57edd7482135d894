// The controllers of Eq. 23-24 and 31 with the hand target of Eq. 26-27 and the torque clip
// (bracing/problem.py; the Python twin is bracing/control.py: CircleTarget.position,
// HandTask.torque, BracingController.p_term, bracing_torque, FreeController.torque, Saturation):
//   p = J_h^T [Kp_h (r_d - r_h) + Kd_h (rdot_d - J_h theta_dot)]
//     + sum_{k in control} J_k^T [Kp_k (b_k - r_k) + Kd_k (bdot_k - rdot_k)]        (Eq. 24)
//   braced: tau = B^+ (a - A f_nd) + (I - B^+ B) p, or C_q^T M_c^-1 (a - A f_nd - B p) + p (Eq. 23)
//   free:   tau = J_h^T [...] (+ g(m))                                              (Eq. 31)
//   with ``saturate``: tau_j clipped to +-effort_limit_Nm[j]
// (the voltage of Eq. 25 that the command becomes is motor.hpp's voltage_law)
#pragma once

#include <vector>

#include "constraint.hpp"
#include "problem.hpp"
#include "rigid_body.hpp"

namespace bracing {

//! r_d [m] and rdot_d [m/s] of Eq. 26-27 at t [s].
void circle_target(const Problem& pb, double t, Vec3& rd, Vec3& drd);

//! out = the hand term of Eq. 24 / Eq. 31 [N m].
void hand_torque(const Problem& pb, const BodyTerms& body, const Vec& dtheta, const Vec3& rd,
                 const Vec3& drd, Vec& out);

//! Adds the brace terms of Eq. 24 for the points ``set`` to ``p_vec`` [N m]; b, bdot (p,).
void add_brace_torque(const Problem& pb, const BodyTerms& body, const ConstraintTerms& kin,
                      const std::vector<int>& set, const std::vector<Vec3>& b,
                      const std::vector<Vec3>& bdot, Vec& p_vec);

//! Scratch of bracing_torque (no allocation in the hot path).
struct ControlScratch {
  Vec fnd, w, lam;
};

//! tau = Eq. 23 on the controller's force relation [N m].
void bracing_torque(const Problem& pb, const ForceRelation& rel, const Vec& p_vec, Vec& tau,
                    ControlScratch& scratch);

//! tau [N m] clipped to +-effort_limit_Nm with ``saturate`` (an infinite limit: none).
void saturate_torque(const Problem& pb, Vec& tau);

}  // namespace bracing
