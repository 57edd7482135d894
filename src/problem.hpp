// The numeric problem of one run, as bracing/problem.py defines it (the contract; its module
// docstring holds every equation). Plain Eigen arrays in SI units; no Pinocchio type here.
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

namespace bracing {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat3X = Eigen::Matrix<double, 3, Eigen::Dynamic>;

//! touch-down hysteresis [m], smallest step [s], event location tolerance [s] (problem.py)
constexpr double kTouchGapM = 1e-9;
constexpr double kMinStepS = 1e-10;
constexpr double kMaxStepsPerS = 20000.0;  //!< the work bound (bracing/problem.py MAX_STEPS_PER_S)
constexpr double kEventTolS = 1e-9;

struct Problem {
  std::string model_text;             //!< Pinocchio text archive (Model.saveToString)
  int n = 0;                          //!< joints (velocity dimension)
  int p = 0;                          //!< brace points
  std::vector<int> joint_q_index;     //!< (n,) first q coordinate of each degree of freedom
  std::vector<char> joint_unbounded;  //!< (n,) continuous joint: q = (cos theta, sin theta)
  int hand_fid = 0, payload_fid = 0;  //!< frame ids
  std::vector<int> brace_fids;        //!< (p,)
  Vec sched_t, sched_m;               //!< payload schedule [s], [kg]
  Vec D, Km, R, L, Kv;                //!< (n,) [N m s/rad], [N m/A], [ohm], [H], [V/(N m)]
  std::vector<Vec3> normals;          //!< (p,) n_k [-], any length
  Vec offsets, friction_K;            //!< (p,) d_k [m], K_k [-]
  double slip_width = 0.005;          //!< w [m/s]
  double alpha = 0.0, beta = 0.0;     //!< Baumgarte gains [1/s]
  double painleve_ratio = 1e-3;
  Vec3 circle_c, circle_u, circle_v;  //!< Eq. 26-27 [m]
  double omega = 0.0;                 //!< [rad/s]
  Mat3 hand_Kp, hand_Kd;              //!< [N/m], [N s/m] with the task-axis selection
  std::vector<Mat3> brace_Kp, brace_Kd;
  std::vector<Vec3> brace_target;     //!< (p,) b_k (initial b_k when online) [m]
  Vec fn_desired;                     //!< (p,) f_nd [N]
  bool weighted_inverse = false, braced = false, free_gravity_compensation = false;
  bool saturate = false;
  Vec effort_limit, voltage_limit;    //!< (n,) [N m], [V]
  Vec current_gain;                   //!< (n,) K_i of a current-controlled drive [V/A]; 0: Eq. 25
  bool current_loop = false;          //!< derived: any K_i > 0
  bool lift_off_continue = false;
  double lift_off_gap = 0.001;        //!< [m]
  bool estimator = false;
  double observer_gain = 20.0, estimate_tau = 0.2, estimate_initial = 0.0, estimate_max = 10.0;
  std::vector<char> online;                       //!< (p,)
  Vec placement_payload;                          //!< (m,) [kg]
  std::vector<std::vector<Vec3>> placement_target;  //!< (p, m) [m]
  double placement_tau = 1.0, placement_speed = 0.05;
  double rtol = 1e-6, atol = 1e-8, max_step = 0.02;
  Vec t_out;                          //!< (N,) [s]
  Vec theta0;                         //!< (n,) [rad]

  // derived by finish()
  std::vector<Vec3> unit_normals;     //!< u_k = n_k P_k
  Vec P;                              //!< (p,) 1/|n_k|
  std::vector<int> online_slot;       //!< (p,) index among the online braces, -1 when fixed
  int n_online = 0;

  //! Checks what the shapes cannot (ranges, monotone times) and fills the derived fields.
  //! Throws std::invalid_argument with a one-line message naming the field.
  void finish();

  //! The schedule interval that holds t: k with sched_t[k-1] <= t < sched_t[k] (0: before the
  //! first time, size: after the last).
  int schedule_interval(double t) const;
  //! m(t) [kg] by the formula of interval k (an engine segment keeps its interval up to its end,
  //! so a step in m(t) acts at the start of the next segment).
  double payload_in(int interval, double t) const;
  //! m(t) [kg] of problem.py's payload_at.
  double payload_at(double t) const { return payload_in(schedule_interval(t), t); }
  //! Times in (0, T) where m(t) has a kink or a step.
  std::vector<double> breakpoints() const;
};

}  // namespace bracing
