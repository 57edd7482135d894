#include "constraint.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>

namespace bracing {

void constraint_terms(const Problem& pb, const BodyTerms& body, const Vec& dtheta,
                      const std::vector<char>& which, ConstraintTerms& kin,
                      bool same_configuration) {
  const int p = pb.p, n = pb.n;
  if (!same_configuration || kin.Cq.rows() != p) {
    kin.C.resize(p);
    kin.Cq.resize(p, n);
    for (int k = 0; k < p; ++k) {
      const PointTerms& pt = body.brace[k];
      const Vec3& nk = pb.normals[k];
      kin.C[k] = nk.dot(pt.r) - pb.offsets[k];                          // Eq. 2
      if (which[k]) kin.Cq.row(k).noalias() = nk.transpose() * pt.J;    // Eq. 12
    }
  }
  kin.rdot.resize(p);
  kin.slip_dir.resize(p);
  kin.Cdot.resize(p);
  kin.drift.resize(p);
  kin.Jt_T.resize(n, p);
  const double w2 = pb.slip_width_mps * pb.slip_width_mps;
  for (int k = 0; k < p; ++k) {
    if (!which[k]) continue;
    const PointTerms& pt = body.brace[k];
    const Vec3& nk = pb.normals[k];
    kin.rdot[k].noalias() = pt.J * dtheta;
    kin.Cdot[k] = nk.dot(kin.rdot[k]);
    kin.drift[k] = nk.dot(pt.a0);                                        // Eq. 12
    const Vec3& u = pb.unit_normals[k];
    const Vec3 vt = kin.rdot[k] - u.dot(kin.rdot[k]) * u;
    kin.slip_dir[k] = vt / std::sqrt(vt.squaredNorm() + w2);                    // Eq. 6
    kin.Jt_T.col(k).noalias() = pt.J.transpose() * kin.slip_dir[k];             // Eq. 8
  }
}

void force_relation(const Problem& pb, const ConstraintTerms& kin, const std::vector<int>& set,
                    const Vec& K, const SpdInverse& Minv, const void* factor, long stamp,
                    const Vec& bias, ForceRelation& out) {
  const int s = static_cast<int>(set.size()), n = pb.n;
  if (out.factor != factor || out.stamp != stamp || out.set != set) {
    // the configuration part: Cq, B^T = M^-1 Cq^T (Eq. 16), M_c = Cq M^-1 Cq^T (Eq. 15), B B^T
    out.set = set;
    out.Cq.resize(s, n);
    for (int j = 0; j < s; ++j) out.Cq.row(j) = kin.Cq.row(set[j]);
    out.BT.resize(n, s);
    out.CqT = out.Cq.transpose();
    Minv.apply(out.CqT, out.BT);
    out.Mc.resize(s, s);
    out.Mc.noalias() = out.Cq * out.BT;
    out.BBt.resize(s, s);
    out.BBt.noalias() = out.BT.transpose() * out.BT;
    if (s > 1) {
      out.Mc_lu.compute(out.Mc);
      out.BBt_lu.compute(out.BBt);
    }
    out.factor = factor;
    out.stamp = stamp;
  }
  // the velocity part: J_t^T, W, the Baumgarte drift, A (Eq. 19) and a (Eq. 17)
  out.WT.resize(n, s);
  out.a.resize(s);
  Mat& Jt_T = out.Jt_T;
  Vec& drift_total = out.drift_total;
  Jt_T.resize(n, s);
  drift_total.resize(s);
  for (int j = 0; j < s; ++j) {
    const int k = set[j];
    Jt_T.col(j) = kin.Jt_T.col(k);
    out.WT.col(j) = out.Cq.row(j).transpose() * pb.P[k] - kin.Jt_T.col(k) * K[k];
    drift_total[j] = kin.drift[k] + 2.0 * pb.baumgarte_alpha * kin.Cdot[k] +
                     pb.baumgarte_beta * pb.baumgarte_beta * kin.C[k];  // Baumgarte
  }
  Mat& BJt = out.BJt;
  BJt.resize(s, s);
  BJt.noalias() = out.BT.transpose() * Jt_T;
  out.A.resize(s, s);
  for (int i = 0; i < s; ++i)
    for (int j = 0; j < s; ++j)
      out.A(i, j) = out.Mc(i, j) * pb.P[set[j]] - BJt(i, j) * K[set[j]];  // Eq. 19
  if (s > 1) out.A_lu.compute(out.A);
  out.a.noalias() = out.BT.transpose() * bias;
  out.a -= drift_total;                                                 // Eq. 17
}

void brace_force(const ForceRelation& rel, const Vec& tau, Vec& fn) {
  fn = rel.a;
  fn.noalias() -= rel.BT.transpose() * tau;
  if (rel.size() == 1)
    fn[0] /= rel.A(0, 0);
  else
    fn = rel.A_lu.solve(Vec(fn));  // p >= 2 only
}

void painleve_margin(const Problem& pb, const ForceRelation& rel, double& a_min, double& r_min) {
  const int s = rel.size();
  if (s == 1) {
    a_min = rel.A(0, 0);
    r_min = rel.Mc(0, 0) * pb.P[rel.set[0]];
    return;
  }
  Mat ref(s, s);
  for (int j = 0; j < s; ++j) ref.col(j) = rel.Mc.col(j) * pb.P[rel.set[j]];
  const Mat sym = 0.5 * (ref + ref.transpose());
  Eigen::EigenSolver<Mat> eig(rel.A, false);
  a_min = eig.eigenvalues().real().minCoeff();
  Eigen::SelfAdjointEigenSolver<Mat> seig(sym, Eigen::EigenvaluesOnly);
  r_min = seig.eigenvalues().minCoeff();
  if (eig.info() != Eigen::Success || seig.info() != Eigen::Success)
    a_min = r_min = std::numeric_limits<double>::quiet_NaN();
}

}  // namespace bracing
