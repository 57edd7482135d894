// The exact Jacobian of the closed loop (ClosedLoop::linearize): every term of ClosedLoop::eval()
// differentiated by hand, forward mode, over the tangent columns
//   [theta (n) | theta_dot (n) | m_hat (estimator) | b (3 per online brace) | t]
// (the currents' columns are ClosedLoop::current_columns(), the observer state p_hat enters
// linearly). The rigid-body derivatives are derivatives.hpp's; the plant is differentiated as
// the KKT system of Eq. 1 and 20,
//   M thdd - W f = K_m i - bias,  Cq thdd = -drift_total  (A = B W),
// and the controller (Eq. 23-25 / 31) through z = M^-1 (bias - W f_nd - p), w = Cq z - drift_total.
// tests/test_native_jacobian.py holds the result to finite differences on every scenario.
#include <algorithm>
#include <cmath>

#include <Eigen/LU>

#include "derivatives.hpp"
#include "estimator.hpp"
#include "closed_loop.hpp"
#include "placement.hpp"

namespace bracing {

using M3T = Eigen::Matrix<double, 3, Eigen::Dynamic>;
using Row = Eigen::RowVectorXd;

struct ClosedLoop::Lin {
  PointPath hand, payload;
  std::vector<PointPath> brace;
  std::vector<Mat3X> Jv, D0;    // d(J qd)/dq and d a0/dq of each control-set brace point (3, n)
  std::vector<Mat> Gn;          // d(J^T n)/dq of each control-set brace point (n, n)
  std::vector<M3T> dr, ds;      // d rdot_k, d s_k (3, T)
  std::vector<Mat> Dx;          // d(M x_k)/dq of the controller's columns x_k (Moore-Penrose)
  Mat3X Jv_h, Jv_P, t3, a3;
  M3T da, dfh, dfb, du;
  std::vector<M3T> dbdot;
  InertiaTree tree_p, tree_c, tree_0;
  PassScratch ps;
  Mat A1, A2, G, Gl, R1, R2, dWf, dF, Y, dthdd, dp, dg, dz, dw, dXl, rhs, dlam, dtau, dvolt,
      cur_cols, zc, dph, dr0, MG;
  Vec fnd, zr, z, a2, u, ut, xk, phi, r, cT, invL;
  Row row, row2;
};

namespace {

//! d/dm of the piecewise linear placement map T_k (the segment the value uses).
Vec3 placement_slope(const Problem& pb, int k, double m) {
  const Vec& grid = pb.placement_payload_kg;
  const std::vector<Vec3>& T = pb.placement_target_m[k];
  const Eigen::Index size = grid.size();
  if (size == 1 || m <= grid[0] || m >= grid[size - 1]) return Vec3::Zero();
  const double* begin = grid.data();
  const Eigen::Index j = std::upper_bound(begin, begin + size, m) - begin;
  return (T[j] - T[j - 1]) / (grid[j] - grid[j - 1]);
}

//! d bdot = D du of goal_rate (bdot = u min(1, v/|u|)) towards ``goal`` (the map's T_k(m), or
//! a seek's goal), du = (T'(m) dm - db) / tau.
Mat3 placement_gain(const Problem& pb, const Vec3& goal, const Vec3& b) {
  const Vec3 u = (goal - b) / pb.placement_time_constant_s;
  const double speed = u.norm();
  if (speed <= pb.placement_speed_mps) return Mat3::Identity();
  const Vec3 e = u / speed;
  return (pb.placement_speed_mps / speed) * (Mat3::Identity() - e * e.transpose());
}

//! The payload schedule's slope dm/dt [kg/s] in the interval of the current segment.
double payload_rate(const Problem& pb, int k) {
  const int size = static_cast<int>(pb.payload_schedule_t_s.size());
  if (k <= 0 || k >= size) return 0.0;
  const double t0 = pb.payload_schedule_t_s[k - 1], t1 = pb.payload_schedule_t_s[k];
  if (t1 == t0) return 0.0;
  return (pb.payload_schedule_kg[k] - pb.payload_schedule_kg[k - 1]) / (t1 - t0);
}

}  // namespace

void ClosedLoop::linearize(double t, const Vec& y, Mat& J, Vec& ft, Mat* Gz, Vec* dzdt) {
  if (!lin_) lin_ = std::make_shared<Lin>();
  Lin& L = *lin_;
  const ChainState& ch = body.chain();
  const Vec& dth = dtheta_;
  const Vec& cur = cur_;
  // tangent columns: q, qd, then the extras (m_hat, b: the last nd - i_mhat states), then t
  const int cq = 0, cv = n;
  const int ne = pb.estimator ? nd - i_mhat : (pb.n_online > 0 ? nd - i_b : 0);
  const int cm = pb.estimator ? 2 * n : -1;
  const int cb = 2 * n + (pb.estimator ? 1 : 0);
  const int ct = 2 * n + ne;
  const int T = ct + 1;
  const double mdot = payload_rate(pb, interval);  // dm/dt of the plant's payload
  const Vec3& wg = g_w;

  // ------------------------------------------------------------------ points
  point_path(ch, bt_.hand.joint, bt_.hand.r, L.hand);
  jx_dq(ch, L.hand, dth, L.Jv_h);
  if (needs_payload_) {
    point_path(ch, bt_.payload.joint, bt_.payload.r, L.payload);
    jx_dq(ch, L.payload, dth, L.Jv_P);
  }
  L.brace.resize(p);
  L.Jv.resize(p);
  L.D0.resize(p);
  L.Gn.resize(p);
  L.dr.resize(p);
  L.ds.resize(p);
  const double w2 = pb.slip_width_mps * pb.slip_width_mps;
  for (const int k : control) {
    const PointTerms& pt = bt_.brace[k];
    point_path(ch, pt.joint, pt.r, L.brace[k]);
    jx_dq(ch, L.brace[k], dth, L.Jv[k]);
    drift_dq(ch, L.brace[k], dth, L.D0[k]);  // d a0/dq: the plant's and the controller's
    M3T& dr = L.dr[k];
    dr.setZero(3, T);
    dr.middleCols(cq, n) = L.Jv[k];
    dr.middleCols(cv, n) = pt.J;
    // s = vt / rho, vt = Pi rdot, rho = sqrt(|vt|^2 + w^2) (Eq. 6): ds = (I - s s^T) Pi dr / rho
    const Vec3& un = pb.unit_normals[k];
    const Vec3& s = kin_.slip_dir[k];
    const Vec3 vt = kin_.rdot[k] - un.dot(kin_.rdot[k]) * un;
    const double rho = std::sqrt(vt.squaredNorm() + w2);
    const Mat3 S = ((Mat3::Identity() - s * s.transpose()) * (Mat3::Identity() - un * un.transpose())) / rho;
    L.ds[k].noalias() = S * dr;
  }

  // ------------------------------------------------------------------ plant (Eq. 1, 20)
  // R1 = -d(M thdd + bias)|_{thdd} + d(W f)|_f,  R2 = -d(Cq thdd + drift_total)|_{thdd}
  const int s = static_cast<int>(contact.size());
  const PointMass pm_p{needs_payload_ ? m_plant_ : 0.0, bt_.payload.joint, bt_.payload.r};
  L.tree_p.build(ch, pm_p);
  L.A1.setZero(n, n);
  L.A2.setZero(n, n);
  rnea_derivatives(ch, L.tree_p, &ddtheta_, 1.0, L.A1, L.A2, L.ps);
  L.dWf.setZero(n, T);  // d(W f)|_f: the contact torque's own part
  L.R2.resize(s, T);
  if (s > 0) {
    L.G.setZero(n, n);
    for (int j = 0; j < s; ++j) {
      const int k = contact[j];
      const double f = fn_[j];
      const Vec3& nk = pb.normals[k];
      const PointTerms& pt = bt_.brace[k];
      jtf_dq(ch, L.brace[k], f * (nk * pb.P[k] - pb.friction_K[k] * kin_.slip_dir[k]), 1.0, L.G);
      L.dWf.noalias() -= (pb.friction_K[k] * f) * (pt.J.transpose() * L.ds[k]);
      // the classical acceleration of the point at thdd: d(J thdd)/dq + d a0/dq, 2 d(J qd)/dq
      jx_dq(ch, L.brace[k], ddtheta_, L.a3);
      L.a3 += L.D0[k];
      auto r2 = L.R2.row(j);
      r2.noalias() = (-2.0 * pb.baumgarte_alpha) * (nk.transpose() * L.dr[k]);
      r2.segment(cq, n).noalias() -= nk.transpose() * L.a3;
      r2.segment(cq, n).noalias() -= (pb.baumgarte_beta * pb.baumgarte_beta) * (nk.transpose() * pt.J);
      r2.segment(cv, n).noalias() -= 2.0 * (nk.transpose() * L.Jv[k]);
    }
    L.dWf.middleCols(cq, n) += L.G;
  }
  L.R1 = L.dWf;
  L.R1.middleCols(cq, n) -= L.A1;
  L.R1.middleCols(cv, n) -= L.A2;
  L.R1.middleCols(cv, n).diagonal() -= pb.D;
  if (mdot != 0.0) {  // d/dm (M thdd + bias) = J_P^T (J_P thdd + a_P0 - g)
    const Vec3 acc = bt_.payload.J * ddtheta_ + bt_.payload.a0 - wg;
    L.R1.col(ct).noalias() -= mdot * (bt_.payload.J.transpose() * acc);
  }
  L.Y = L.R1;
  if (s > 0) {
    L.dF = L.R2;
    L.dF.noalias() -= rel_plant_.BT.transpose() * L.R1;
    if (s == 1)
      L.dF /= rel_plant_.A(0, 0);
    else
      L.dF = rel_plant_.A_lu.solve(Mat(L.dF));  // (two or more contact points)
    L.Y.noalias() += rel_plant_.WT * L.dF;
  } else {
    L.dF.resize(0, T);
  }
  plant_.Minv.apply(L.Y, L.dthdd);  // (n, T)

  // ------------------------------------------------------------------ placement rates
  L.dbdot.resize(p);
  for (int k = 0; k < p; ++k) {
    const int slot = pb.online_slot[k];
    if (slot < 0) continue;
    // a seek's goal is constant between its re-plan instants (breakpoints): no slope
    const bool seek = pb.seek[k] != 0;
    const Mat3 D = placement_gain(pb, seek ? goals[k] : placement_target(pb, k, m_hat_), b_[k]);
    const Vec3 slope = seek ? Vec3::Zero()
                            : Vec3(placement_slope(pb, k, m_hat_) / pb.placement_time_constant_s);
    L.du.setZero(3, T);
    L.du.middleCols(cb + 3 * slot, 3) = -Mat3::Identity() / pb.placement_time_constant_s;
    if (pb.estimator)
      L.du.col(cm) = slope;
    else
      L.du.col(ct) = slope * mdot;
    L.dbdot[k].noalias() = D * L.du;
  }

  // ------------------------------------------------------------------ controller (Eq. 23-25, 31)
  const PayloadArm& ctrl = own_ctrl_ ? ctrl_ : plant_;
  const double m_c = m_hat_;  // the controller's payload (m(t) without the estimator)
  const int cmc = pb.estimator ? cm : ct;  // the tangent column that moves m_c, and its rate
  const double dmc = pb.estimator ? 1.0 : mdot;
  const bool same_tree = !needs_payload_ || m_c == m_plant_;
  if (!same_tree) {
    const PointMass pm_c{m_c, bt_.payload.joint, bt_.payload.r};
    L.tree_c.build(ch, pm_c);
  }
  const InertiaTree& tree_c = same_tree ? L.tree_p : L.tree_c;
  const Mat3X& JP = bt_.payload.J;
  // dp: Eq. 24's p (hand and control-set braces)
  L.dp.setZero(n, T);
  {
    const Mat3X& Jh = bt_.hand.J;
    const Vec3 fh = pb.hand_Kp * (rd_ - bt_.hand.r) + pb.hand_Kd * (drd_ - Jh * dth);
    L.G.setZero(n, n);
    jtf_dq(ch, L.hand, fh, 1.0, L.G);
    L.dfh.setZero(3, T);
    L.dfh.middleCols(cq, n).noalias() = -pb.hand_Kp * Jh;
    L.dfh.middleCols(cq, n).noalias() -= pb.hand_Kd * L.Jv_h;
    L.dfh.middleCols(cv, n).noalias() = -pb.hand_Kd * Jh;
    const Vec3 ddrd = target_acceleration(pb, t, rd_);
    L.dfh.col(ct) = pb.hand_Kp * drd_ + pb.hand_Kd * ddrd;
    L.dp.noalias() += Jh.transpose() * L.dfh;
    for (const int k : control) {
      const PointTerms& pt = bt_.brace[k];
      const Vec3 fb = pb.brace_Kp[k] * (b_[k] - pt.r) + pb.brace_Kd[k] * (bdot_[k] - kin_.rdot[k]);
      jtf_dq(ch, L.brace[k], fb, 1.0, L.G);
      L.dfb.noalias() = -pb.brace_Kd[k] * L.dr[k];
      L.dfb.middleCols(cq, n).noalias() -= pb.brace_Kp[k] * pt.J;
      const int slot = pb.online_slot[k];
      if (slot >= 0) {
        L.dfb.middleCols(cb + 3 * slot, 3) += pb.brace_Kp[k];
        L.dfb.noalias() += pb.brace_Kd[k] * L.dbdot[k];
      }
      L.dp.noalias() += pt.J.transpose() * L.dfb;
    }
    L.dp.middleCols(cq, n) += L.G;
  }
  if (control.empty()) {
    L.dtau = L.dp;  // Eq. 31
    if (pb.free_gravity_compensation) {
      L.G.setZero(n, n);
      static_derivative(ch, tree_c, nullptr, true, 1.0, L.G, L.ps);
      L.dtau.middleCols(cq, n) += L.G;
      if (needs_payload_) L.dtau.col(cmc).noalias() -= dmc * (JP.transpose() * wg);
    }
  } else {
    const ForceRelation& rel = *ctrl_rel_;
    const int sk = rel.size();
    const SpdInverse& Minv = ctrl.Minv;
    // z = M^-1 (bias - W f_nd - p); dg = d(bias - W f_nd - p) - dM z
    L.fnd.resize(sk);
    for (int j = 0; j < sk; ++j) L.fnd[j] = pb.fn_desired_N[rel.set[j]];
    L.zr = ctrl.bias - p_;
    L.zr.noalias() -= rel.WT * L.fnd;
    Minv.apply(L.zr, L.z);
    L.dg = -L.dp;
    if (same_tree) {
      // d RNEA(a = -z) = d RNEA(a = thdd) + d(M (-z - thdd))/dq
      L.a2 = -L.z - ddtheta_;
      L.G = L.A1;
      static_derivative(ch, tree_c, &L.a2, false, 1.0, L.G, L.ps);
      L.dg.middleCols(cq, n) += L.G;
      L.dg.middleCols(cv, n) += L.A2;
    } else {
      L.a2 = -L.z;
      L.G.setZero(n, n);
      L.A2.setZero(n, n);  // the plant's is no longer needed
      rnea_derivatives(ch, tree_c, &L.a2, 1.0, L.G, L.A2, L.ps);
      L.dg.middleCols(cq, n) += L.G;
      L.dg.middleCols(cv, n) += L.A2;
    }
    L.dg.middleCols(cv, n).diagonal() += pb.D;
    if (needs_payload_)  // d/dm (bias - M z) = J_P^T (a_P0 - J_P z - g)
      L.dg.col(cmc).noalias() += dmc * (JP.transpose() * (bt_.payload.a0 - JP * L.z - wg));
    L.G.setZero(n, n);
    for (int j = 0; j < sk; ++j) {  // - d(W f_nd)
      const int k = rel.set[j];
      const double Kc = pb.control_friction_K[k];  // the friction the controller believes
      jtf_dq(ch, L.brace[k], L.fnd[j] * (pb.normals[k] * pb.P[k] - Kc * kin_.slip_dir[k]),
             -1.0, L.G);
      L.dg.noalias() += (Kc * L.fnd[j]) * (bt_.brace[k].J.transpose() * L.ds[k]);
    }
    L.dg.middleCols(cq, n) += L.G;
    Minv.apply(L.dg, L.dz);  // (n, T)
    // dw = dCq z + Cq dz - d drift_total
    L.dw.noalias() = rel.Cq * L.dz;
    for (int j = 0; j < sk; ++j) {
      const int k = rel.set[j];
      const Vec3& nk = pb.normals[k];
      auto wr = L.dw.row(j);
      jx_dq(ch, L.brace[k], L.z, L.t3);
      wr.segment(cq, n).noalias() += nk.transpose() * L.t3;
      wr.segment(cq, n).noalias() -= nk.transpose() * L.D0[k];
      wr.segment(cq, n).noalias() -= (pb.baumgarte_beta * pb.baumgarte_beta) * (nk.transpose() * bt_.brace[k].J);
      wr.segment(cv, n).noalias() -= 2.0 * (nk.transpose() * L.Jv[k]);
      wr.noalias() -= (2.0 * pb.baumgarte_alpha) * (nk.transpose() * L.dr[k]);
    }
    const Mat& X = rel.BT;  // (n, sk) = M^-1 Cq^T
    const Vec& lam = control_scratch_.lam;  // lam (Moore-Penrose) or mu (inertia-weighted)
    L.u.noalias() = X * lam;
    // dX lam = M^-1 (dCq^T lam - dM u): q columns, and the payload's column
    L.Gl.setZero(n, n);
    for (int j = 0; j < sk; ++j) {
      const int k = rel.set[j];
      L.Gn[k].setZero(n, n);
      jtf_dq(ch, L.brace[k], pb.normals[k], 1.0, L.Gn[k]);
      L.Gl.noalias() += lam[j] * L.Gn[k];
    }
    L.G = L.Gl;
    if (pb.weighted_inverse) {
      static_derivative(ch, tree_c, &L.u, false, -1.0, L.G, L.ps);
    } else {
      L.Dx.resize(sk);
      for (int j = 0; j < sk; ++j) {
        L.xk = X.col(j);
        L.Dx[j].setZero(n, n);
        static_derivative(ch, tree_c, &L.xk, false, 1.0, L.Dx[j], L.ps);
        L.G.noalias() -= lam[j] * L.Dx[j];
      }
    }
    L.dXl.setZero(n, T);
    Minv.apply(L.G, L.MG);
    L.dXl.middleCols(cq, n) = L.MG;
    if (needs_payload_) {
      L.xk = JP.transpose() * (JP * L.u);
      Minv.apply(L.xk, L.ut);
      L.dXl.col(cmc) = -dmc * L.ut;
    }
    if (pb.weighted_inverse) {
      // tau = p + Cq^T mu, M_c mu = w: d mu = M_c^-1 (dw - dCq u - Cq dX mu)
      L.rhs = L.dw;
      L.rhs.noalias() -= rel.Cq * L.dXl;
      for (int j = 0; j < sk; ++j) {
        const int k = rel.set[j];
        jx_dq(ch, L.brace[k], L.u, L.t3);
        L.rhs.row(j).segment(cq, n).noalias() -= pb.normals[k].transpose() * L.t3;
      }
      if (sk == 1)
        L.dlam = L.rhs / rel.Mc(0, 0);
      else
        L.dlam = rel.Mc_lu.solve(L.rhs);
      L.dtau = L.dp;
      L.dtau.middleCols(cq, n) += L.Gl;  // dCq^T mu
      L.dtau.noalias() += rel.Cq.transpose() * L.dlam;
    } else {
      // tau = p + X lam, (X^T X) lam = w: d lam = (X^T X)^-1 (dw - dX^T u - X^T dX lam)
      L.rhs = L.dw;
      L.rhs.noalias() -= X.transpose() * L.dXl;
      Minv.apply(L.u, L.ut);  // dx_k . u = ut^T (dCq_k^T - dM x_k)
      for (int j = 0; j < sk; ++j) {
        const int k = rel.set[j];
        L.G = L.Gn[k] - L.Dx[j];
        L.rhs.row(j).segment(cq, n).noalias() -= L.ut.transpose() * L.G;
        if (needs_payload_) L.rhs(j, cmc) += dmc * (JP * L.ut).dot(JP * X.col(j));
      }
      if (sk == 1)
        L.dlam = L.rhs / rel.BBt(0, 0);
      else
        L.dlam = rel.BBt_lu.solve(L.rhs);
      L.dtau = L.dp + L.dXl;
      L.dtau.noalias() += X * L.dlam;
    }
  }

  // ------------------------------------------------------------------ voltage (Eq. 25)
  L.dvolt.resize(n, T);
  for (int j = 0; j < n; ++j) {
    const double lim = pb.effort_limit_Nm[j];
    const bool clipped_tau = pb.saturate && !std::isinf(lim) && std::fabs(tau_[j]) >= lim;  // tau_ is clipped
    double gain = clipped_tau ? 0.0 : pb.Kv[j];
    if (pb.current_loop && !clipped_tau) gain += pb.current_loop_gain_V_per_A[j] / pb.Km[j];
    L.dvolt.row(j) = gain * L.dtau.row(j);
    if (pb.current_loop) L.dvolt(j, cv + j) += pb.Km[j];
    const double vl = pb.voltage_limit_V[j];
    if (pb.saturate && !std::isinf(vl) && std::fabs(v_[j]) >= vl) L.dvolt.row(j).setZero();
  }

  // ------------------------------------------------------------------ assemble J and f_t
  current_columns(y, L.cur_cols);  // (ny, n)
  J.setZero(ny, nd);
  ft.setZero(ny);
  // rows r0.. of a tangent block (rows, T), each row scaled by scale[k] (null: 1)
  auto put_block = [&](int r0, const Mat& tg, const Vec* scale) {
    const int rows = static_cast<int>(tg.rows());
    if (scale == nullptr) {
      J.block(r0, 0, rows, 2 * n) += tg.leftCols(2 * n);
      if (ne > 0) J.block(r0, nd - ne, rows, ne) += tg.middleCols(2 * n, ne);
      ft.segment(r0, rows) += tg.col(ct);
    } else {
      J.block(r0, 0, rows, 2 * n).noalias() += scale->asDiagonal() * tg.leftCols(2 * n);
      if (ne > 0) J.block(r0, nd - ne, rows, ne).noalias() += scale->asDiagonal() * tg.middleCols(2 * n, ne);
      ft.segment(r0, rows) += scale->cwiseProduct(tg.col(ct));
    }
  };
  auto put = [&](int r, const Eigen::Ref<const Row>& tg) {
    J.row(r).head(2 * n) += tg.head(2 * n);
    if (ne > 0) J.row(r).tail(ne) += tg.segment(2 * n, ne);
    ft[r] += tg[ct];
  };
  for (int k = 0; k < n; ++k) J(k, n + k) = 1.0;  // theta' = theta_dot
  J.block(n, 0, n, 2 * n) = L.dthdd.leftCols(2 * n);
  ft.segment(n, n) = L.dthdd.col(ct);
  L.invL = pb.L.cwiseInverse();
  put_block(2 * n, L.dvolt, &L.invL);
  for (int k = 0; k < n; ++k) J(2 * n + k, n + k) -= pb.Km[k] / pb.L[k];
  J.middleCols(2 * n, n) = L.cur_cols;
  if (pb.estimator) {
    // dp_hat = tau_m + tau_c - D qd + C_0^T qd - g_0 + r,  r = K_O (M_0 qd - p_hat)
    L.dph = L.dWf;
    if (s > 0) L.dph.noalias() += rel_plant_.WT * L.dF;
    L.dph.middleCols(cv, n).diagonal() -= pb.D;
    L.tree_0.build(ch, PointMass{});
    L.A1.setZero(n, n);
    L.A2.setZero(n, n);
    coriolis_t_derivatives(ch, L.tree_0, L.cT, 1.0, L.A1, L.A2, L.ps);
    static_derivative(ch, L.tree_0, nullptr, true, -1.0, L.A1, L.ps);  // - dg_0
    L.dr0.setZero(n, T);  // K_O (dM_0 qd + M_0 dqd), the p_hat column below
    L.G.setZero(n, n);
    static_derivative(ch, L.tree_0, &dth, false, pb.observer_gain_per_s, L.G, L.ps);
    L.dr0.middleCols(cq, n) = L.G;
    L.dr0.middleCols(cv, n) = pb.observer_gain_per_s * bt_.M0;
    L.dph.middleCols(cq, n) += L.A1;
    L.dph.middleCols(cv, n) += L.A2;
    L.dph += L.dr0;
    for (int k = 0; k < n; ++k) {
      put(i_phat + k, L.dph.row(k));
      J(i_phat + k, i_phat + k) -= pb.observer_gain_per_s;
    }
    // dm_hat = (sclip(m_raw) - m_hat) / tau, m_raw = -(phi . r) / (phi . phi + 1e-12)
    L.phi.noalias() = -(JP.transpose() * wg);
    L.G.setZero(n, n);
    jtf_dq(ch, L.payload, wg, -1.0, L.G);  // d phi / dq
    L.r = pb.observer_gain_per_s * (bt_.M0 * dth - y.segment(i_phat, n));
    const double den = L.phi.dot(L.phi) + 1e-12;
    const double pr = L.phi.dot(L.r);
    const double mraw = -pr / den;
    const double eps = 0.01;
    const double lo = 0.5 * (mraw + std::sqrt(mraw * mraw + eps * eps));
    const double gap = pb.estimate_max_kg - lo;
    const double dlo = 0.5 * (1.0 + mraw / std::sqrt(mraw * mraw + eps * eps));
    const double dcl = 0.5 * (1.0 + gap / std::sqrt(gap * gap + eps * eps));
    const double gain = dlo * dcl / pb.estimate_time_constant_s;
    L.row.setZero(T);
    L.row.segment(cq, n).noalias() = (2.0 * pr / (den * den)) * (L.phi.transpose() * L.G);
    L.row.segment(cq, n).noalias() -= (L.r.transpose() * L.G) / den;
    L.row.noalias() -= (L.phi.transpose() * L.dr0) / den;
    put(i_mhat, gain * L.row);
    for (int k = 0; k < n; ++k) J(i_mhat, i_phat + k) += gain * pb.observer_gain_per_s * L.phi[k] / den;
    J(i_mhat, i_mhat) -= 1.0 / pb.estimate_time_constant_s;
  }
  for (int k = 0; k < p; ++k) {
    const int slot = pb.online_slot[k];
    if (slot < 0) continue;
    for (int a = 0; a < 3; ++a) put(i_b + 3 * slot + a, L.dbdot[k].row(a));
  }
  // quadratures: E_in = v i (n), R i^2, D qd^2, friction loss, normal-force work
  const int qo = nd;
  put_block(qo, L.dvolt, &cur);
  for (int k = 0; k < n; ++k) J(qo + n + 1, n + k) += 2.0 * pb.D[k] * dth[k];
  if (s > 0) {
    L.row.setZero(T);
    L.row2.setZero(T);
    for (int j = 0; j < s; ++j) {
      const int k = contact[j];
      const double f = fn_[j];
      const double sr = kin_.slip_dir[k].dot(kin_.rdot[k]);
      L.row.noalias() += (pb.friction_K[k] * sr) * L.dF.row(j);
      L.row.noalias() += (pb.friction_K[k] * f) * (kin_.rdot[k].transpose() * L.ds[k] +
                                                   kin_.slip_dir[k].transpose() * L.dr[k]);
      L.row2.noalias() += (pb.P[k] * kin_.Cdot[k]) * L.dF.row(j);
      L.row2.noalias() += (pb.P[k] * f) * (pb.normals[k].transpose() * L.dr[k]);
    }
    put(qo + n + 2, L.row);
    put(qo + n + 3, L.row2);
  }
  if (Gz != nullptr) {
    Gz->setZero(n + s, nd);
    if (dzdt != nullptr) dzdt->setZero(n + s);
    auto putz = [&](int r, const Eigen::Ref<const Row>& tg) {
      Gz->row(r).head(2 * n) += tg.head(2 * n);
      if (ne > 0) Gz->row(r).tail(ne) += tg.segment(2 * n, ne);
      if (dzdt != nullptr) (*dzdt)[r] += tg[ct];
    };
    for (int k = 0; k < n; ++k) putz(k, L.dvolt.row(k));
    for (int j = 0; j < s; ++j) putz(n + j, L.dF.row(j));
    output_current_columns(L.zc);
    Gz->middleCols(2 * n, n) = L.zc;
  }
}

}  // namespace bracing
