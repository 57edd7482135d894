// Brace points on planes: the constraint of Eq. 2-13, the force relation A f_n = a - B tau of
// Eq. 1 and 15-19 and the Painlevé margin (bracing/problem.py; the Python twin is
// bracing/constraint.py: ConstraintTerms, ForceRelation, force_relation, painleve_margin).
#pragma once

#include <vector>

#include <Eigen/LU>

#include "problem.hpp"
#include "rigid_body.hpp"
#include "spd.hpp"

namespace bracing {

//! Eq. 2-13 for the p brace points (C for all, the rest valid for the points computed); the
//! positions r_k, Jacobians J_k and drifts a_k0 are the BodyTerms' (rigid_body.hpp).
struct ConstraintTerms {
  std::vector<Vec3> rdot;      //!< r_dot_k = J_k theta_dot [m/s]
  std::vector<Vec3> slip_dir;  //!< regularised sliding direction s_k of Eq. 6 [-]
  Vec C;                       //!< C_k = n_k . r_k - d_k (Eq. 2) [m |n|]
  Vec Cdot;                    //!< n_k . r_dot_k [m/s |n|]
  Vec drift;                   //!< n_k . a_k0 (Eq. 12) [m/s^2 |n|]
  Mat Cq;                      //!< (p, n) rows n_k^T J_k
  Mat Jt_T;                    //!< (n, p) columns J_k^T s_k (Eq. 6, 8)
};

//! Fills ``kin`` from ``body``: C for every brace point, the rest for the points with
//! ``which[k]`` (their J and a0 are in ``body``); ``same_configuration``: C and Cq are those of
//! the last call (body's q did not change), only the velocity terms are computed again.
void constraint_terms(const Problem& pb, const BodyTerms& body, const Vec& dtheta,
                      const std::vector<char>& which, ConstraintTerms& kin,
                      bool same_configuration = false);

//! Eq. 15-19 over a set of brace points, with the Baumgarte drift of problem.py. The
//! configuration part (Cq, B^T, M_c and B B^T) depends on q and the mass matrix only; it is kept
//! while the set and the factor of M (``factor``, its ``stamp``) stay the same, so the
//! theta_dot probes of the Jacobian compute only the velocity part (J_t, A, W, a).
struct ForceRelation {
  std::vector<int> set;  //!< the points, in order
  Mat Cq;                //!< (s, n)
  Mat BT;                //!< (n, s) B^T = M^-1 Cq^T (Eq. 16)
  Mat Mc;                //!< (s, s) M_c = Cq M^-1 Cq^T (Eq. 15)
  Mat BBt;               //!< (s, s) B B^T (the Moore-Penrose inverse of Eq. 23)
  Mat A;                 //!< (s, s) A = M_c P - B J_t^T K (Eq. 19)
  Mat WT;                //!< (n, s) J_c^T - J_t^T K: the columns Cq_k^T P_k - J_k^T s_k K_k
                         //!< (Eq. 5-8, 13)
  Vec a;                 //!< (s,) a = B bias - drift_total (Eq. 17)
  int size() const { return static_cast<int>(set.size()); }
  //! LU factors of A, M_c, B B^T for s > 1 (M_c's and B B^T's with the configuration part)
  Eigen::PartialPivLU<Mat> A_lu, Mc_lu, BBt_lu;
  // what the configuration part was computed with
  const void* factor = nullptr;
  long stamp = -1;
  // scratch (kept to avoid allocations in the hot path)
  Mat Jt_T, BJt, CqT;
  Vec drift_total;
};

//! ``K``: the friction coefficients (p,) (the plant's friction_K, or the controller's
//! control_friction_K); ``Minv``: M^-1; ``factor`` and ``stamp`` identify it (PayloadArm's
//! address and stamp), so that the configuration part is computed only when M or the set changed.
void force_relation(const Problem& pb, const ConstraintTerms& kin, const std::vector<int>& set,
                    const Vec& K, const SpdInverse& Minv, const void* factor, long stamp,
                    const Vec& bias, ForceRelation& out);

//! f_n [N] = A^-1 (a - B tau) (Eq. 1).
void brace_force(const ForceRelation& rel, const Vec& tau, Vec& fn);

//! (a_min, r_min) of the Painlevé test: smallest real part of eig(A), smallest eigenvalue of
//! sym(M_c P) (A[0,0] and M_c[0,0] P_0 for one point).
void painleve_margin(const Problem& pb, const ForceRelation& rel, double& a_min, double& r_min);

}  // namespace bracing
