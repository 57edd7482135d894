// The arm with its payload point mass, the coupled plant of Eq. 1 and 20-22 and the plastic
// impact (bracing/problem.py; the Python twin is bracing/dynamics.py: PayloadArm,
// CoupledDynamics.accelerations, CoupledDynamics.impact):
//   M(m) = M_0 + m J_P^T J_P,  nle(m) = nle_0 + m J_P^T (a_P0 - g_w),  g(m) = g_0 - m J_P^T g_w
//   theta_ddot = M^-1 (K_m i - bias + (J_c^T - J_t^T K) f_n),  f_n = A^-1 (a - B K_m i)  (Eq. 1, 20)
//   theta_dot+ = theta_dot - M^-1 Cq^T (Cq M^-1 Cq^T)^-1 min(Cq theta_dot, 0)   (plastic impact)
// (the current rate of Eq. 21 is in motor.hpp)
#pragma once

#include "constraint.hpp"
#include "problem.hpp"
#include "rigid_body.hpp"
#include "spd.hpp"

namespace bracing {

//! The arm with the payload m [kg]: M, nle, bias = nle + D theta_dot and M^-1.
struct PayloadArm {
  double m = 0.0;
  Mat M;                 //!< (n, n) [kg m^2]
  SpdInverse Minv;       //!< M^-1 [1/(kg m^2)] for the products with it (spd.hpp)
  Vec nle;               //!< (n,) h + g [N m]
  Vec bias;              //!< (n,) nle + D theta_dot [N m]

  bool valid = false;    //!< M and Minv hold the payload m of the configuration of ``body``
  long stamp = 0;        //!< counts the inversions (a ForceRelation keeps its own part while the
                         //!< stamp is the one it was computed with)

  //! Returns false when M is not positive definite. ``same_configuration``: body's q is the one
  //! of the last build, so M and its factor stay when m does too.
  bool build(const BodyTerms& body, const Vec3& g_w, double m, const Vec& D, const Vec& dtheta,
             bool same_configuration = false);
};

//! g(m) [N m] of the payload-m arm (needs body.g0).
Vec gravity_torque(const BodyTerms& body, const Vec3& g_w, double m);

//! theta_ddot [rad/s^2] of Eq. 20 (``rel`` null or empty: no contact, f_n unused).
void plant_acceleration(const PayloadArm& plant, const ForceRelation* rel, const Vec& tau_m,
                        const Vec& fn, Vec& ddtheta, Vec& scratch);

//! The plastic impact over the points of ``Cq`` (rows n_k^T J_k, M the plant's): theta_dot+.
Vec plastic_impact(const Mat& M, const Mat& Cq, const Vec& dtheta);

}  // namespace bracing
