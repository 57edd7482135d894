// Exact first derivatives of the rigid-body terms with respect to the configuration and the joint
// velocities, in the world frame of rigid_body.cpp (every motion at the world origin), for the
// closed loop's analytic Jacobian (linearize.cpp). O(n d) for a tree of depth d (O(n^2) for a
// chain); Pinocchio's computeRNEADerivatives and finite differences hold them in
// tests/test_native_jacobian.py.
//
// World-frame facts (joint screw S_j = (sw_j, sv_j), body twist V_i = sum_{j <= i} S_j qd_j):
//   dS_j/dq_k = S_k x S_j for k an ancestor of j (or j itself), 0 otherwise;
//   dV_i/dq_k = S_k x (V_i - V_parent(k)) for k <= i.
// For a point r on body b with Jacobian columns u_j = sv_j + sw_j x r (j on b's path):
//   du_j/dq_k = sw_a x u_b, a the one of (j, k) nearer the root, b the other (symmetric).
#pragma once

#include <vector>

#include "problem.hpp"
#include "rigid_body.hpp"

namespace bracing {

//! A spatial motion (angular w, linear v at the world origin) and a spatial force (moment n about
//! the world origin, force f).
struct Motion {
  Vec3 w = Vec3::Zero(), v = Vec3::Zero();
};
struct Force {
  Vec3 n = Vec3::Zero(), f = Vec3::Zero();
};

//! A point of the tree: its joint's path from the root (joint indices, root first), the
//! position r and the Jacobian columns u_j along the path.
struct PointPath {
  std::vector<int> path;  //!< joints from the root to the point's joint
  Vec3 r = Vec3::Zero();
  std::vector<Vec3> u;    //!< (path size) J columns u_j = sv_j + sw_j x r
};

//! Fills ``pt`` for a point at r on the body of ``joint``.
void point_path(const ChainState& chain, int joint, const Vec3& r, PointPath& pt);

//! d(J x)/dq (3, n) of the point for a fixed x (n,) [per velocity column]: the columns of
//! J's directional derivative, d/dq_k (J x) = (sum_{j<k} x_j sw_j) x u_k + sw_k x (sum_{j>=k} x_j u_j).
//! Written into ``out`` (3, n), zero outside the path.
void jx_dq(const ChainState& chain, const PointPath& pt, const Vec& x, Mat3X& out);

//! d a0/dq (3, n) of the point's classical drift a0 = J_dot qd at the chain's velocities:
//! with a_l = w_parent(l) + w_l, d a0/dq_k = Q_k u_k - c_k u_k + sw_k x P_k
//! - 2 (sw_k x w_parent(k)) x U_k (prefix sums Q, c over l < k; suffix sums P, U over l >= k).
//! (d a0/d qd = 2 d(J qd)/dq.)
void drift_dq(const ChainState& chain, const PointPath& pt, const Vec& qd, Mat3X& out);

//! out += scale * d(J^T F)/dq (n, n) for a fixed world vector F: G_jk = sw_j . (u_k x F), j
//! nearer the root than k (symmetric).
void jtf_dq(const ChainState& chain, const PointPath& pt, const Vec3& F, double scale, Mat& out);

//! The payload point mass of one model: m [kg] at r on the body of ``joint`` (m = 0: none).
struct PointMass {
  double m = 0.0;
  int joint = 0;
  Vec3 r = Vec3::Zero();
};

//! The tree's spatial inertias at the current configuration with one point mass added: per body
//! (m, h = m c, I_O about the origin) and the subtree composites, and I^c_k S_k per joint. Built
//! once per configuration and payload; the passes below read it.
struct InertiaTree {
  std::vector<double> mc;
  std::vector<Vec3> hc;
  std::vector<Mat3> Ioc;
  std::vector<Force> IS;  //!< I^c_k S_k
  void build(const ChainState& chain, const PointMass& payload);
  // the bodies' own (m, h, I_O): the chain's, or a copy with the point mass
  double m(std::size_t i) const { return (*m_)[i]; }
  const Vec3& h(std::size_t i) const { return (*h_)[i]; }
  const Mat3& Io(std::size_t i) const { return (*Io_)[i]; }

 private:
  std::vector<double> own_m;
  std::vector<Vec3> own_h;
  std::vector<Mat3> own_Io;
  const std::vector<double>* m_ = nullptr;
  const std::vector<Vec3>* h_ = nullptr;
  const std::vector<Mat3>* Io_ = nullptr;
};

//! Work arrays of the passes (no allocation after the first call).
struct PassScratch {
  std::vector<Vec3> wA, vA;
  std::vector<Force> F, H, Phi, Psi, SH, BS;
  std::vector<Motion> X, Z;
  std::vector<Mat3> B11;
  std::vector<Vec3> b12;
};

//! out += scale * d/dq [M(q) a] (n, n) (qd = 0, no gravity; a null: 0) plus, with ``gravity``,
//! the gravity torque's derivative d g/dq: the static Newton-Euler pass, with Y_k = S_k x A_p(k)
//! (A the spatial accelerations of a, minus a_g), F^c the subtree forces I A:
//!   k <= j: d tau_j/dq_k = -(I^c_j S_j).Y_k;   j < k: d tau_j/dq_k = S_j . (S_k x* F^c_k - I^c_k Y_k)
void static_derivative(const ChainState& chain, const InertiaTree& tree, const Vec* a,
                       bool gravity, double scale, Mat& out, PassScratch& scratch);

//! Derivatives of tau = RNEA(q, qd, a) = M(q) a + h(q, qd) (Featherstone's world-frame Newton-
//! Euler with gravity, the chain's velocities; a null: 0): adds scale * d tau/dq to ``dq`` and
//! scale * d tau/d qd to ``dv`` (n, n). With Z_k = S_k x V_p(k), Y_k = S_k x (A_p(k) - a_g),
//! X_k = Y_k - Z_k x V_p(k) and the subtree composites I^c, H^c = sum I V, F^c,
//! B^c = sum (V x*) I - I (V x):
//!   k <= j: dtau_j/dq_k = -(I^c_j S_j).X_k + (S_j x* H^c_j).Z_k - (B^c_j^T S_j).Z_k
//!           dtau_j/dqd_k = (B^c_j^T S_j).S_k - (S_j x* H^c_j).S_k - 2 (I^c_j S_j).Z_k
//!   j < k:  dtau_j/dq_k = S_j . (S_k x* F^c_k - I^c_k X_k - Z_k x* H^c_k - B^c_k Z_k)
//!           dtau_j/dqd_k = S_j . (B^c_k S_k + S_k x* H^c_k - 2 I^c_k Z_k)
void rnea_derivatives(const ChainState& chain, const InertiaTree& tree, const Vec* a,
                      double scale, Mat& dq, Mat& dv, PassScratch& scratch);

//! The estimator's C_0^T qd [N m] of the arm without payload (Pinocchio's Coriolis matrix,
//! M_dot = C + C^T, so C^T qd = dT/dq): c_k = -Z_k . H^c_k, and adds scale * dc/dq, scale * dc/dqd
//! to ``dq``, ``dv`` (n, n). With IZ_k = I^c_k Z_k, SH_k = S_k x* H^c_k, IS_k = I^c_k S_k:
//!   j <= k: dc_k/dq_j = (IZ_k - SH_k).Z_j,   dc_k/dqd_j = S_j . (SH_k - IZ_k)
//!   k < j:  dc_k/dq_j = Z_k . (IZ_j - SH_j), dc_k/dqd_j = -Z_k . IS_j
void coriolis_t_derivatives(const ChainState& chain, const InertiaTree& tree, Vec& c,
                            double scale, Mat& dq, Mat& dv, PassScratch& scratch);

}  // namespace bracing
