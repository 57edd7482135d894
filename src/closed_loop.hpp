// The closed loop as one right-hand side dy/dt = f(t, y) (bracing/problem.py; the Python twin is
// bracing/closed_loop.py): the plant of Eq. 1 and 20-22 with the contact set, the controller of
// Eq. 23-25 / 31 with the control set, its own payload (m(t) or the estimate) and the friction it
// believes, the estimator and placement states, the current sensors' noise, and the energy
// quadratures of Eq. 29-30 and the power balance.
//
// State y = [theta (n), theta_dot (n), i (n), p_hat (n) and m_hat (estimator only),
//            b_k (3 per online or seeking brace), then the quadratures: E_in (n), R i^2, D theta_dot^2,
//            friction loss, normal-force work]. The first ``nd`` entries are the dynamic states
// (they carry the Jacobian); the ``n + 4`` quadratures feed nothing back.
#pragma once

#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "constraint.hpp"
#include "control.hpp"
#include "dynamics.hpp"
#include "motor.hpp"
#include "problem.hpp"
#include "rigid_body.hpp"
#include "sensors.hpp"

namespace bracing {

//! A run ends (painleve, lift_off, diverged); ``message`` is the one of problem.py without the
//! "(stopped at ...)" tail.
struct Stop : std::runtime_error {
  std::string reason;
  double t;
  Stop(std::string why, const std::string& message, double at)
      : std::runtime_error(message), reason(std::move(why)), t(at) {}
};

//! What one evaluation gives besides dy/dt (the outputs of a sample, the event functions).
struct Aux {
  Vec fn;                     //!< (p,) f_n [N] of the contact points, 0 for the others
  Vec v;                      //!< (n,) [V]
  Vec gap;                    //!< (p,) C_k / |n_k| [m]
  std::vector<Vec3> brace_r;  //!< (p,) brace point positions [m]
  std::vector<Vec3> b;        //!< (p,) brace targets [m]
  Vec3 hand = Vec3::Zero(), hand_d = Vec3::Zero();
  double m_plant = 0.0, m_hat = 0.0;
  double a_min = 0.0, r_min = 0.0;  //!< Painlevé margins (contact set non-empty)
};

class ClosedLoop {
 public:
  explicit ClosedLoop(const Problem& pb);

  const Problem& pb;
  RigidBody body;
  int n, p, nd, nquad, ny;
  int i_phat, i_mhat, i_b;  //!< offsets of p_hat, m_hat, the online targets (-1: none)
  Vec3 g_w;

  std::vector<int> contact, control;  //!< sorted; contact within control
  void set_sets(const std::vector<int>& contact_set, const std::vector<int>& control_set);
  //! the payload schedule interval of the current segment (Problem::payload_in)
  int interval = 0;

  //! the seeking braces' goals g_k [m] (p,); the run sets them at the re-plan instants
  std::vector<Vec3> goals;

  Vec initial_state() const;
  //! The currents the controller reads at t [s]: i + sigma n(t) [A] (i without noise).
  void measured_current(double t, const Eigen::Ref<const Vec>& i, Vec& out);
  //! The currents of y(0) (problem.py, "Initial state"): i_j(0) = tau_j(0) / K_m,j where
  //! ``current_from_command``, tau(0) the command at y (one evaluation; none when no joint asks).
  void start_currents(Vec& y);
  Vec q_of(const Vec& theta) const;
  void q_into(const Eigen::Ref<const Vec>& theta, Vec& q) const;

  //! f = dy/dt at (t, y); fills ``aux`` when given. ``checks``: the Painlevé test and the
  //! divergence checks throw Stop (off for the finite-difference Jacobian's probes).
  void eval(double t, const Vec& y, Vec& f, Aux* aux, bool checks);
  //! d f / d i (ny, n) at the state of the last eval() (analytic: the currents enter Eq. 1, 20,
  //! 21, the estimator and the quadratures linearly, the controller's torque not at all, the
  //! voltage only through the current loop's -K_i i).
  void current_columns(const Vec& y, Mat& out);
  //! The outputs z = (v (n), f_n of the contact set (s)) of the last eval() [V], [N].
  void outputs(Vec& z) const;
  //! d z / d i ((n + s), n) at the state of the last eval() (after current_columns()).
  void output_current_columns(Mat& out) const;
  //! The by-products of a sample at (t, y) whose outputs z (v, f_n) are known (interpolated):
  //! positions from the kinematics alone, targets, payloads. No stop checks.
  void sample_aux(double t, const Vec& y, const Vec& z, Aux& aux);
  //! The plastic impact of problem.py over ``set`` (plant M at t): y with theta_dot replaced.
  Vec impact(double t, const Vec& y, const std::vector<int>& set);

  //! The exact Jacobian at the state of the last eval() (t, y) (linearize.cpp): J (ny, nd) of
  //! every row over the dynamic states, f_t (ny,), and when asked the outputs' dz/dy_d
  //! ((n + s), nd) and dz/dt. Every term of eval() differentiated by hand; the currents' columns
  //! are current_columns()'s.
  void linearize(double t, const Vec& y, Mat& J, Vec& ft, Mat* Gz, Vec* dzdt);
  //! Whether linearize() covers every term of this loop: not the posture term of the joint
  //! limits (limit_avoidance) nor the current sensors' noise, whose steps take the Jacobian by
  //! finite differences (ClosedLoopOde).
  bool linearizable() const { return !pb.limit_avoidance && !noise_; }

  long evaluations = 0;

 private:
  // what eval() keeps for linearize()
  Vec p_;                       //!< (n,) p of Eq. 24 (the free law's hand term)
  Vec3 rd_ = Vec3::Zero(), drd_ = Vec3::Zero();
  double m_plant_ = 0.0, m_hat_ = 0.0;
  bool own_ctrl_ = false;
  const ForceRelation* ctrl_rel_ = nullptr;
  struct Lin;                   //!< linearize()'s scratch (linearize.cpp)
  std::shared_ptr<Lin> lin_;
  BodyTerms bt_;
  ConstraintTerms kin_;
  PayloadArm plant_, ctrl_;
  std::vector<char> which_;  //!< (p,) the brace points of the control set
  ForceRelation rel_plant_, rel_ctrl_;
  std::vector<Vec3> b_, bdot_;
  Vec q_, fn_, tau_m_, ddtheta_, dtheta_, cur_, tau_, v_, dv_di_, tau_c_, scratch_;
  ControlScratch control_scratch_;
  Mat G_, dfn_, dfn_cols_;
  Vec3 hand_r_ = Vec3::Zero();
  std::vector<Vec3> brace_r_;
  bool needs_payload_ = true;  //!< a payload mass or an estimate (else J_P, a_P0 are not needed)
  bool own_friction_ = false;  //!< the controller's friction differs from the plant's
  std::unique_ptr<SensorNoise> noise_;
  Vec noise_v_, cur_meas_;
};

}  // namespace bracing
