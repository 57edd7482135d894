#include "control.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>


namespace bracing {

void circle_target(const Problem& pb, double t, Vec3& rd, Vec3& drd) {
  const double c = std::cos(pb.circle_omega * t), s = std::sin(pb.circle_omega * t);
  rd = pb.circle_center_m + c * pb.circle_u_m + s * pb.circle_v_m;                 // Eq. 26
  drd = (pb.circle_omega * c) * pb.circle_v_m - (pb.circle_omega * s) * pb.circle_u_m;    // Eq. 27
}

void path_target(const Problem& pb, double t, Vec3& rd, Vec3& drd) {
  // piece k: the last with t_k <= t (0 before the first time), s = max(t - t_k, 0)
  const Vec& ts = pb.target_t_s;
  const double* begin = ts.data();
  const long k = std::max<long>(
      static_cast<long>(std::upper_bound(begin, begin + ts.size(), t) - begin) - 1, 0);
  const double s = std::max(t - ts[k], 0.0);
  const std::vector<Vec3>& c = pb.target_coeffs[static_cast<std::size_t>(k)];
  for (int a = 0; a < 3; ++a) {
    const double c0 = c[0][a], c1 = c[1][a], c2 = c[2][a], c3 = c[3][a];
    rd[a] = c0 + s * (c1 + s * (c2 + s * c3));
    drd[a] = c1 + s * (2.0 * c2 + s * (3.0 * c3));
  }
}

Vec3 target_acceleration(const Problem& pb, double t, const Vec3& rd) {
  if (!pb.path) return -pb.circle_omega * pb.circle_omega * (rd - pb.circle_center_m);
  const Vec& ts = pb.target_t_s;
  const double* begin = ts.data();
  const long k = std::max<long>(
      static_cast<long>(std::upper_bound(begin, begin + ts.size(), t) - begin) - 1, 0);
  if (t < ts[k]) return Vec3::Zero();  // s = max(t - t_0, 0) is held before the first time
  const double s = t - ts[k];
  const std::vector<Vec3>& c = pb.target_coeffs[static_cast<std::size_t>(k)];
  return 2.0 * c[2] + (6.0 * s) * c[3];
}

void hand_torque(const Problem& pb, const BodyTerms& body, const Vec& dtheta, const Vec3& rd,
                 const Vec3& drd, Vec& out) {
  const Mat3X& J = body.hand.J;
  const Vec3 hand_vel = J * dtheta;
  const Vec3 f = pb.hand_Kp * (rd - body.hand.r) + pb.hand_Kd * (drd - hand_vel);
  out.resize(J.cols());
  out.noalias() = J.transpose() * f;
}

void add_brace_torque(const Problem& pb, const BodyTerms& body, const ConstraintTerms& kin,
                      const std::vector<int>& set, const std::vector<Vec3>& b,
                      const std::vector<Vec3>& bdot, Vec& p_vec) {
  for (const int k : set) {
    const Vec3 f = pb.brace_Kp[k] * (b[k] - body.brace[k].r) +
                   pb.brace_Kd[k] * (bdot[k] - kin.rdot[k]);
    p_vec.noalias() += body.brace[k].J.transpose() * f;
  }
}

void bracing_torque(const Problem& pb, const ForceRelation& rel, const Vec& p_vec, Vec& tau,
                    ControlScratch& sc) {
  const int s = rel.size();
  sc.fnd.resize(s);
  for (int j = 0; j < s; ++j) sc.fnd[j] = pb.fn_desired_N[rel.set[j]];
  Vec& w = sc.w;
  w = rel.a;
  w.noalias() -= rel.A * sc.fnd;
  w.noalias() -= rel.BT.transpose() * p_vec;                  // a - A f_nd - B p
  tau = p_vec;
  if (pb.weighted_inverse) {
    // tau = C_q^T M_c^-1 (a - A f_nd - B p) + p
    if (s == 1)
      sc.lam = w / rel.Mc(0, 0);
    else
      sc.lam = rel.Mc_lu.solve(w);
    tau.noalias() += rel.Cq.transpose() * sc.lam;
    return;
  }
  // tau = B^+ (a - A f_nd) + (I - B^+ B) p = p + B^T (B B^T)^-1 (a - A f_nd - B p)
  if (s == 1)
    sc.lam = w / rel.BBt(0, 0);
  else
    sc.lam = rel.BBt_lu.solve(w);
  tau.noalias() += rel.BT * sc.lam;
}

void null_space_rows(const Problem& pb, const BodyTerms& body, const ConstraintTerms& kin,
                     const std::vector<int>& set, Mat& rows) {
  const Eigen::Index n = body.hand.J.cols();
  rows.resize(3 + 4 * static_cast<Eigen::Index>(set.size()), n);
  Eigen::Index r = 0;
  const double hand_scale = pb.hand_Kp.cwiseAbs().maxCoeff();
  if (hand_scale > 0.0) {
    rows.middleRows(r, 3).noalias() = (pb.hand_Kp / hand_scale) * body.hand.J;
    r += 3;
  }
  for (const int k : set) {
    const double scale = pb.brace_Kp[k].cwiseAbs().maxCoeff();
    if (scale > 0.0) {
      rows.middleRows(r, 3).noalias() = (pb.brace_Kp[k] / scale) * body.brace[k].J;
      r += 3;
    }
    rows.row(r++) = kin.Cq.row(k);
  }
  rows.conservativeResize(r, n);
}

void add_limit_torque(const Problem& pb, const Eigen::Ref<const Vec>& theta, const Mat& Minv,
                      const Mat& rows, Vec& out, ControlScratch& sc) {
  // tau_U = -grad U: -K s_up^2 + K s_lo^2 inside the bands delta of the limits
  Vec& tau = sc.tau_u;
  tau.setZero(pb.n);
  bool any = false;
  for (int j = 0; j < pb.n; ++j) {
    const double k = pb.limit_gain[j], lo = pb.limit_lower[j], hi = pb.limit_upper[j];
    if (k == 0.0 || !std::isfinite(lo) || !std::isfinite(hi)) continue;
    const double dlt = pb.limit_margin[j], x = theta[j];
    const double up = (x - (hi - dlt)) / dlt, down = ((lo + dlt) - x) / dlt;
    double t = 0.0;
    if (up > 0.0) t -= k * up * up;
    if (down > 0.0) t += k * down * down;
    tau[j] = t;
    any = any || t != 0.0;
  }
  if (!any) return;
  out += tau;
  if (rows.rows() == 0) return;
  // N tau_U = tau_U - X^T G^+ X M^-1 tau_U, G = X M^-1 X^T (G^+ over its eigenvalues above
  // 1e-10 of the largest: rows of an axis no task holds, a singular configuration)
  sc.XMinv.noalias() = rows * Minv;
  sc.G.noalias() = sc.XMinv * rows.transpose();
  Eigen::SelfAdjointEigenSolver<Mat> eig(sc.G);
  const Vec& lam = eig.eigenvalues();  // ascending
  const double cut = 1e-10 * std::max(lam[lam.size() - 1], 0.0);
  sc.xw.noalias() = eig.eigenvectors().transpose() * (sc.XMinv * tau);
  for (Eigen::Index i = 0; i < lam.size(); ++i) sc.xw[i] = lam[i] > cut ? sc.xw[i] / lam[i] : 0.0;
  out.noalias() -= rows.transpose() * (eig.eigenvectors() * sc.xw);
}

void saturate_torque(const Problem& pb, Vec& tau) {
  if (!pb.saturate) return;
  for (int j = 0; j < pb.n; ++j) {
    const double lim = pb.effort_limit_Nm[j];
    if (!std::isinf(lim)) tau[j] = std::fmin(std::fmax(tau[j], -lim), lim);
  }
}

}  // namespace bracing
