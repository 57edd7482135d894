#include "control.hpp"

#include <cmath>


namespace bracing {

void circle_target(const Problem& pb, double t, Vec3& rd, Vec3& drd) {
  const double c = std::cos(pb.circle_omega * t), s = std::sin(pb.circle_omega * t);
  rd = pb.circle_center_m + c * pb.circle_u_m + s * pb.circle_v_m;                 // Eq. 26
  drd = (pb.circle_omega * c) * pb.circle_v_m - (pb.circle_omega * s) * pb.circle_u_m;    // Eq. 27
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

void saturate_torque(const Problem& pb, Vec& tau) {
  if (!pb.saturate) return;
  for (int j = 0; j < pb.n; ++j) {
    const double lim = pb.effort_limit_Nm[j];
    if (!std::isinf(lim)) tau[j] = std::fmin(std::fmax(tau[j], -lim), lim);
  }
}

}  // namespace bracing
