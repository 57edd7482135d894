#include "closed_loop.hpp"

#include <cmath>
#include <cstdio>

#include <Eigen/LU>

#include "control.hpp"
#include "estimator.hpp"
#include "placement.hpp"

namespace bracing {

ClosedLoop::ClosedLoop(const Problem& problem)
    : pb(problem),
      body(problem.model, problem.hand_fid, problem.payload_fid, problem.brace_fids),
      n(problem.n),
      p(problem.p) {
  if (body.nv() != n)
    throw std::invalid_argument("problem.n: " + std::to_string(n) + " joints, the model has nv = " +
                                std::to_string(body.nv()));
  for (int k = 0; k < n; ++k) {
    const int j = pb.joint_q_index[k];
    if (j < 0 || j + (pb.joint_unbounded[k] ? 2 : 1) > body.nq())
      throw std::invalid_argument("problem.joint_q_index[" + std::to_string(k) +
                                  "]: outside the model's q (nq = " + std::to_string(body.nq()) + ")");
  }
  int off = 3 * n;
  i_phat = i_mhat = i_b = -1;
  if (pb.estimator) {
    i_phat = off;
    i_mhat = off + n;
    off += n + 1;
  }
  if (pb.n_online > 0) {
    i_b = off;
    off += 3 * pb.n_online;
  }
  nd = off;
  nquad = n + 4;
  ny = nd + nquad;
  g_w = body.gravity();
  which_.assign(p, 0);
  b_.assign(p, Vec3::Zero());
  bdot_.assign(p, Vec3::Zero());
  q_ = Vec::Zero(body.nq());
  needs_payload_ = pb.estimator || pb.payload_schedule_kg.cwiseAbs().maxCoeff() > 0.0;
  own_friction_ = pb.control_friction_K != pb.friction_K;
  goals = pb.brace_target_m;
  if (pb.current_noise_A > 0.0)
    noise_ = std::make_unique<SensorNoise>(pb.noise_seed, n, pb.noise_dt_s);
  if (pb.braced) {
    for (int k = 0; k < p; ++k) contact.push_back(k);
    control = contact;
  }
}

void ClosedLoop::set_sets(const std::vector<int>& contact_set, const std::vector<int>& control_set) {
  contact = contact_set;
  control = control_set;
}

Vec ClosedLoop::q_of(const Vec& theta) const {
  Vec q;
  q_into(theta, q);
  return q;
}

void ClosedLoop::q_into(const Eigen::Ref<const Vec>& theta, Vec& q) const {
  q.setZero(body.nq());
  for (int k = 0; k < n; ++k) {
    const int j = pb.joint_q_index[k];
    if (pb.joint_unbounded[k]) {
      q[j] = std::cos(theta[k]);
      q[j + 1] = std::sin(theta[k]);
    } else {
      q[j] = theta[k];
    }
  }
}

void ClosedLoop::measured_current(double t, const Eigen::Ref<const Vec>& i, Vec& out) {
  if (!noise_) {
    out = i;
    return;
  }
  noise_->at(t, noise_v_);
  out = i + pb.current_noise_A * noise_v_;
}

Vec ClosedLoop::initial_state() const {
  Vec y = Vec::Zero(ny);
  y.head(n) = pb.theta0;
  if (pb.estimator) y[i_mhat] = pb.estimate_initial_kg;  // p_hat(0) = M_0 theta_dot(0) = 0
  for (int k = 0; k < p; ++k)
    if (pb.online_slot[k] >= 0) y.segment<3>(i_b + 3 * pb.online_slot[k]) = pb.brace_target_m[k];
  return y;
}

void ClosedLoop::start_currents(Vec& y) {
  bool any = false;
  for (int j = 0; j < n; ++j) any = any || pb.current_from_command[j];
  if (!any) return;
  Vec f;
  eval(0.0, y, f, nullptr, false);  // tau(0): the command does not depend on i
  for (int j = 0; j < n; ++j) y[2 * n + j] = pb.current_from_command[j] ? tau_[j] / pb.Km[j] : 0.0;
}

namespace {

[[noreturn]] void painleve(double a_min, double r_min, double t) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "Painlevé: A of Eq. 19 fell to %.3g (M_c P = %.3g); friction would make the "
                "brace force grow without bound",
                a_min, r_min);
  throw Stop("painleve", buf, t);
}

}  // namespace

void ClosedLoop::eval(double t, const Vec& y, Vec& f, Aux* aux, bool checks) {
  ++evaluations;
  dtheta_ = y.segment(n, n);
  cur_ = y.segment(2 * n, n);
  const Vec& dtheta = dtheta_;
  const Vec& cur = cur_;
  q_into(y.head(n), q_);
  const bool free_law = control.empty();
  const bool need_g = pb.estimator || (free_law && pb.free_gravity_compensation);
  // the brace points of the control set (it holds the contact set) need J and the drift
  std::fill(which_.begin(), which_.end(), 0);
  for (const int k : control) which_[k] = 1;
  // at the q of the last evaluation (the Jacobian's theta_dot and t probes) the configuration
  // terms are kept: M and M^-1, the brace rows Cq, B^T, M_c (see rigid_body.hpp)
  body.compute(q_, dtheta, need_g, pb.estimator, bt_, needs_payload_, &which_);
  const bool same_q = bt_.same_q;

  const double m_plant = pb.payload_in(interval, t);
  const double m_hat = pb.estimator ? y[i_mhat] : m_plant;
  if (!plant_.build(bt_, g_w, m_plant, pb.D, dtheta, same_q) && checks)
    throw Stop("diverged", "diverged: the mass matrix is not positive definite", t);
  const bool own_ctrl = pb.estimator && m_hat != m_plant;
  if (!own_ctrl) ctrl_.valid = false;  // its M would belong to an older configuration
  if (own_ctrl && !ctrl_.build(bt_, g_w, m_hat, pb.D, dtheta, same_q && ctrl_.valid) && checks)
    throw Stop("diverged", "diverged: the controller's mass matrix is not positive definite", t);
  const PayloadArm& ctrl = own_ctrl ? ctrl_ : plant_;
  constraint_terms(pb, bt_, dtheta, which_, kin_, same_q);

  // brace targets b_k and their rates
  for (int k = 0; k < p; ++k) {
    const int slot = pb.online_slot[k];
    if (slot >= 0) {
      b_[k] = y.segment<3>(i_b + 3 * slot);
      bdot_[k] = pb.seek[k] ? goal_rate(pb, b_[k], goals[k]) : placement_rate(pb, k, b_[k], m_hat);
    } else {
      b_[k] = pb.brace_target_m[k];
      bdot_[k].setZero();
    }
  }

  // the plant's force relation (contact set)
  const bool in_contact = !contact.empty();
  if (in_contact)
    force_relation(pb, kin_, contact, pb.friction_K, plant_.Minv, &plant_, plant_.stamp,
                   plant_.bias, rel_plant_);

  // the controller (control set, its own payload)
  Vec3 rd, drd;
  hand_target(pb, t, rd, drd);                                                 // Eq. 26-27
  Vec& tau = tau_;
  if (!free_law) {
    const ForceRelation* rel = &rel_plant_;
    if (own_ctrl || own_friction_ || control != contact) {
      force_relation(pb, kin_, control, pb.control_friction_K, ctrl.Minv, &ctrl, ctrl.stamp,
                     ctrl.bias, rel_ctrl_);
      rel = &rel_ctrl_;
    }
    Vec& p_vec = p_;
    hand_torque(pb, bt_, dtheta, rd, drd, p_vec);
    add_brace_torque(pb, bt_, kin_, control, b_, bdot_, p_vec);                // Eq. 24
    if (pb.limit_avoidance) {                                                  // + N tau_U
      null_space_rows(pb, bt_, kin_, control, control_scratch_.rows);
      add_limit_torque(pb, y.head(n), ctrl.Minv.matrix(), control_scratch_.rows, p_vec,
                       control_scratch_);
    }
    bracing_torque(pb, *rel, p_vec, tau, control_scratch_);                    // Eq. 23
    ctrl_rel_ = rel;
  } else {
    hand_torque(pb, bt_, dtheta, rd, drd, tau);                                // Eq. 31
    if (pb.limit_avoidance) {                                                  // + N tau_U
      null_space_rows(pb, bt_, kin_, control, control_scratch_.rows);
      add_limit_torque(pb, y.head(n), ctrl.Minv.matrix(), control_scratch_.rows, tau, control_scratch_);
    }
    p_ = tau;
    if (pb.free_gravity_compensation) tau += gravity_torque(bt_, g_w, m_hat);
    ctrl_rel_ = nullptr;
  }
  rd_ = rd;
  drd_ = drd;
  m_plant_ = m_plant;
  m_hat_ = m_hat;
  own_ctrl_ = own_ctrl;
  saturate_torque(pb, tau);
  measured_current(t, cur, cur_meas_);                       // what the controller reads
  Vec& v = v_;
  voltage_law(pb, tau, dtheta, cur_meas_, v, dv_di_);                          // Eq. 25

  // the plant (Eq. 1, 20, 21)
  motor_torque(pb, cur, tau_m_);                                               // Eq. 20
  double a_min = 0.0, r_min = 0.0;
  if (in_contact) {
    brace_force(rel_plant_, tau_m_, fn_);                                      // Eq. 1
    if (checks || aux != nullptr) painleve_margin(pb, rel_plant_, a_min, r_min);
    if (checks && !(a_min > pb.painleve_ratio * r_min)) painleve(a_min, r_min, t);
  } else {
    fn_.resize(0);
  }
  plant_acceleration(plant_, in_contact ? &rel_plant_ : nullptr, tau_m_, fn_, ddtheta_,
                     scratch_);

  f.resize(ny);
  f.head(n) = dtheta;
  f.segment(n, n) = ddtheta_;
  current_rate(pb, v, cur, dtheta, f.segment(2 * n, n));                      // Eq. 21
  if (pb.estimator) {
    tau_c_.setZero(n);
    if (in_contact) tau_c_.noalias() = rel_plant_.WT * fn_;
    Vec dp_hat;
    double dm_hat = 0.0;
    const Vec tau_meas = noise_ ? Vec(pb.Km.cwiseProduct(cur_meas_)) : tau_m_;
    observer_rates(pb, bt_, g_w, dtheta, tau_meas, tau_c_, y.segment(i_phat, n), y[i_mhat],
                   dp_hat, dm_hat);
    f.segment(i_phat, n) = dp_hat;
    f[i_mhat] = dm_hat;
  }
  for (int k = 0; k < p; ++k)
    if (pb.online_slot[k] >= 0) f.segment<3>(i_b + 3 * pb.online_slot[k]) = bdot_[k];

  // energy quadratures (Eq. 29-30 and the power balance)
  const int qo = nd;
  f.segment(qo, n) = v.cwiseProduct(cur);
  f[qo + n] = (pb.R.array() * cur.array().square()).sum();
  f[qo + n + 1] = (pb.D.array() * dtheta.array().square()).sum();
  double fric = 0.0, work = 0.0;
  for (int j = 0; j < static_cast<int>(contact.size()); ++j) {
    const int k = contact[j];
    fric += pb.friction_K[k] * fn_[j] * kin_.slip_dir[k].dot(kin_.rdot[k]);
    work += fn_[j] * pb.P[k] * kin_.Cdot[k];
  }
  f[qo + n + 2] = fric;
  f[qo + n + 3] = work;

  if (aux != nullptr) {
    aux->fn.setZero(p);
    for (int j = 0; j < static_cast<int>(contact.size()); ++j) aux->fn[contact[j]] = fn_[j];
    aux->v = v;
    aux->gap.resize(p);
    aux->brace_r.resize(p);
    for (int k = 0; k < p; ++k) {
      aux->gap[k] = kin_.C[k] * pb.P[k];
      aux->brace_r[k] = bt_.brace[k].r;
    }
    aux->b = b_;
    aux->hand = bt_.hand.r;
    aux->hand_d = rd;
    aux->m_plant = m_plant;
    aux->m_hat = m_hat;
    aux->a_min = a_min;
    aux->r_min = r_min;
  }
}

void ClosedLoop::current_columns(const Vec& y, Mat& out) {
  const auto cur = y.segment(2 * n, n);
  out.setZero(ny, n);
  // G = K_m + (J_c^T - J_t^T K) d f_n / d i,  d f_n / d i = -A^-1 B K_m  (Eq. 1)
  Mat& G = G_;     // (n, n)
  Mat& dfn = dfn_;  // (s, n)
  G = pb.Km.asDiagonal();
  const int s = static_cast<int>(contact.size());
  if (s > 0) {
    dfn.noalias() = rel_plant_.BT.transpose() * pb.Km.asDiagonal();
    if (s == 1)
      dfn *= -1.0 / rel_plant_.A(0, 0);
    else
      dfn = -rel_plant_.A_lu.solve(Mat(dfn));
    G.noalias() += rel_plant_.WT * dfn;
  }
  plant_.Minv.apply(G, dfn_cols_);
  out.middleRows(n, n) = dfn_cols_;                                           // Eq. 20
  for (int k = 0; k < n; ++k) out(2 * n + k, k) = (dv_di_[k] - pb.R[k]) / pb.L[k];  // Eq. 21
  if (pb.estimator) out.middleRows(i_phat, n) = G;
  const int qo = nd;
  for (int k = 0; k < n; ++k) {
    out(qo + k, k) = v_[k] + dv_di_[k] * cur[k];   // v_k i_k (v depends on i_k in a loop)
    out(qo + n, k) = 2.0 * pb.R[k] * cur[k];       // R i^2
  }
  for (int j = 0; j < s; ++j) {
    const int c = contact[j];
    const double slip_power = pb.friction_K[c] * kin_.slip_dir[c].dot(kin_.rdot[c]);
    const double cdot = pb.P[c] * kin_.Cdot[c];
    out.row(qo + n + 2) += slip_power * dfn.row(j);
    out.row(qo + n + 3) += cdot * dfn.row(j);
  }
}

void ClosedLoop::outputs(Vec& z) const {
  const Eigen::Index s = fn_.size();
  z.resize(n + s);
  z.head(n) = v_;
  z.tail(s) = fn_;
}

void ClosedLoop::output_current_columns(Mat& out) const {
  const Eigen::Index s = fn_.size();
  out.setZero(n + s, n);
  out.topRows(n).diagonal() = dv_di_;
  if (s > 0) out.bottomRows(s) = dfn_;
}

void ClosedLoop::sample_aux(double t, const Vec& y, const Vec& z, Aux& aux) {
  q_into(y.head(n), q_);
  body.positions(q_, hand_r_, brace_r_);
  aux.v = z.head(n);
  aux.fn.setZero(p);
  for (std::size_t j = 0; j < contact.size(); ++j)
    aux.fn[contact[j]] = z[n + static_cast<Eigen::Index>(j)];
  aux.gap.resize(p);
  aux.brace_r = brace_r_;
  aux.b.resize(p);
  for (int k = 0; k < p; ++k) {
    aux.gap[k] = (pb.normals[k].dot(brace_r_[k]) - pb.offsets[k]) * pb.P[k];  // Eq. 2
    const int slot = pb.online_slot[k];
    aux.b[k] = slot >= 0 ? Vec3(y.segment<3>(i_b + 3 * slot)) : pb.brace_target_m[k];
  }
  aux.hand = hand_r_;
  Vec3 drd;
  hand_target(pb, t, aux.hand_d, drd);
  aux.m_plant = pb.payload_in(interval, t);
  aux.m_hat = pb.estimator ? y[i_mhat] : aux.m_plant;
  aux.a_min = aux.r_min = 0.0;
}

Vec ClosedLoop::impact(double t, const Vec& y, const std::vector<int>& set) {
  const Vec dtheta = y.segment(n, n);
  std::fill(which_.begin(), which_.end(), 0);
  for (const int k : set) which_[k] = 1;
  body.compute(q_of(y.head(n)), dtheta, false, false, bt_, true, &which_);
  if (!plant_.build(bt_, g_w, pb.payload_in(interval, t), pb.D, dtheta))
    throw Stop("diverged", "diverged: the mass matrix is not positive definite", t);
  constraint_terms(pb, bt_, dtheta, which_, kin_);
  Mat Cq(set.size(), n);
  for (std::size_t j = 0; j < set.size(); ++j) Cq.row(static_cast<Eigen::Index>(j)) = kin_.Cq.row(set[j]);
  Vec out = y;
  out.segment(n, n) = plastic_impact(plant_.M, Cq, dtheta);
  return out;
}

}  // namespace bracing
