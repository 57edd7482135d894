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

//! The fields keep the names of bracing.problem.Problem (units in the names where Python has
//! them), in its order; src/module.cpp's table fills them from Problem.to_native().
struct Problem {
  std::string model;                   //!< Pinocchio's text archive (Model.saveToString)
  int n = 0;                           //!< joints (velocity dimension)
  std::vector<int> joint_q_index;      //!< (n,) first q coordinate of each degree of freedom
  std::vector<char> joint_unbounded;   //!< (n,) continuous joint: q = (cos theta, sin theta)
  int hand_fid = 0;                    //!< frame id of the hand (r_4 of Eq. 24)
  std::vector<int> brace_fids;         //!< (p,) frame ids of the brace points (r_i of Eq. 3)
  int payload_fid = 0;                 //!< frame id of the payload point mass
  Vec payload_schedule_t_s;            //!< (k,) times of the plant payload m(t) [s]
  Vec payload_schedule_kg;             //!< (k,) m(t) at those times [kg]
  Vec D, Km, R, L, Kv;                 //!< (n,) [N m s/rad], [N m/A], [ohm], [H], [V/(N m)]
  std::vector<Vec3> normals;           //!< (p,) n_k [-], any length
  Vec offsets;                         //!< (p,) d_k [m]
  Vec friction_K;                      //!< (p,) K_k [-] (Eq. 13)
  Vec control_friction_K;              //!< (p,) the K_k the controller believes (its Eq. 19) [-]
  double slip_width_mps = 0.005;       //!< w [m/s] of Eq. 6
  double baumgarte_alpha = 0.0;        //!< [1/s]
  double baumgarte_beta = 0.0;         //!< [1/s]
  double painleve_ratio = 1e-3;        //!< [-]
  Vec3 circle_center_m, circle_u_m, circle_v_m;  //!< c, rho u, rho v of Eq. 26-27 [m]
  double circle_omega = 0.0;           //!< w [rad/s]
  Vec target_t_s;                      //!< (w,) a path target's waypoint times [s]; empty: circle
  std::vector<std::vector<Vec3>> target_coeffs;  //!< (w, 4) c0..c3 per piece [m, m/s, m/s^2, m/s^3]
  Mat3 hand_Kp, hand_Kd;               //!< [N/m], [N s/m] with the task-axis selection
  std::vector<Mat3> brace_Kp, brace_Kd;  //!< (p,) [N/m], [N s/m] with the projections
  std::vector<Vec3> brace_target_m;    //!< (p,) b_k (initial b_k when online) [m]
  Vec fn_desired_N;                    //!< (p,) f_nd [N] (Eq. 28)
  bool weighted_inverse = false;       //!< C_q^T M_c^-1 instead of B^+ in Eq. 23
  bool braced = false;                 //!< every brace point starts in contact
  bool free_gravity_compensation = false;  //!< Eq. 31 + g(m)
  bool saturate = false;               //!< clip tau and v at the limits
  Vec current_loop_gain_V_per_A;       //!< (n,) K_i of a current-controlled drive [V/A]; 0: Eq. 25
  Vec effort_limit_Nm;                 //!< (n,) [N m] (inf: none)
  Vec voltage_limit_V;                 //!< (n,) [V] (inf: none)
  bool limit_avoidance = false;        //!< the null-space posture torque of the joint limits
  Vec limit_gain;                      //!< (n,) K_j [N m or N] (0: none)
  Vec limit_lower, limit_upper;        //!< (n,) [rad or m] (inf: none)
  Vec limit_margin;                    //!< (n,) delta_j [rad or m]
  bool lift_off_continue = false;      //!< a lift-off does not stop the run
  double lift_off_gap_m = 0.001;       //!< release height of a lifted point [m]
  bool estimator = false;              //!< the controller estimates the payload
  double observer_gain_per_s = 20.0;   //!< K_O [1/s]
  double estimate_time_constant_s = 0.2;  //!< tau_m [s]
  double estimate_initial_kg = 0.0;    //!< m_hat(0) [kg]
  double estimate_max_kg = 10.0;       //!< m_max [kg]
  double current_noise_A = 0.0;        //!< sigma of the current sensors [A] (0: none)
  int noise_seed = 0;                  //!< seed of the sensor noise (src/sensors.hpp)
  double noise_dt_s = 0.01;            //!< knot spacing of the sensor noise [s]
  std::vector<char> online;            //!< (p,) brace targets that follow the map
  Vec placement_payload_kg;            //!< (m,) increasing payload grid of the map [kg]
  std::vector<std::vector<Vec3>> placement_target_m;  //!< (p, m) brace target per payload [m]
  double placement_time_constant_s = 1.0;  //!< tau_b [s]
  double placement_speed_mps = 0.05;   //!< v_max [m/s]
  std::vector<char> seek;              //!< (p,) brace targets the seek planner moves
  std::vector<std::vector<Vec3>> seek_directions;  //!< (p, 2) unit search directions [-] (0: unused)
  double seek_replan_s = 0.5;          //!< re-plan period [s]
  double seek_settle_s = 10.0;         //!< a prediction's settle before its scored window [s]
  double seek_window_s = 10.0;         //!< the scored window [s]
  double seek_radius_max_m = 0.2;      //!< R_max [m]
  double seek_radius_min_m = 0.01;     //!< R_min [m]
  int seek_candidates = 5;             //!< predictions per plan (odd, >= 3)
  double seek_replan_payload_kg = 0.05;  //!< the estimate change that restarts a search [kg]
  double seek_refresh_s = 30.0;        //!< a converged seek plans again after this long (0: never) [s]
  double seek_range_m = 0.5;           //!< largest |d . (g_k - brace_target_m[k])| [m]
  double rtol = 1e-6, atol = 1e-8;     //!< integration tolerances
  double max_step_s = 0.02;            //!< largest step [s]
  Vec t_out;                           //!< (N,) output times [s] (t_out[0] = 0 for a run, the
                                       //!< re-plan time for a seek prediction)
  Vec theta0;                          //!< (n,) initial joint angles [rad]
  std::vector<char> current_from_command;  //!< (n,) i_j(0) = tau_j(0) / K_m,j, else 0

  // derived by finish()
  int p = 0;                           //!< brace points (len(brace_fids))
  bool current_loop = false;           //!< any K_i > 0
  std::vector<Vec3> unit_normals;      //!< (p,) u_k = n_k P_k
  Vec P;                               //!< (p,) 1/|n_k|
  std::vector<int> online_slot;        //!< (p,) index among the braces whose target is a state
                                       //!< (online or seek), -1 when fixed
  int n_online = 0;                    //!< braces whose target is a state
  bool any_seek = false;               //!< some brace seeks
  bool path = false;                   //!< the hand target is a path (target_t_s not empty)

  //! Checks what the shapes cannot (ranges, monotone times) and fills the derived fields.
  //! Throws std::invalid_argument with a one-line message naming the field.
  void finish();

  //! The schedule interval that holds t: k with payload_schedule_t_s[k-1] <= t <
  //! payload_schedule_t_s[k] (0: before the first time, size: after the last).
  int schedule_interval(double t) const;
  //! m(t) [kg] by the formula of interval k (an engine segment keeps its interval up to its end,
  //! so a step in m(t) acts at the start of the next segment).
  double payload_in(int interval, double t) const;
  //! m(t) [kg] of problem.py's payload_at.
  double payload_at(double t) const { return payload_in(schedule_interval(t), t); }
  //! The seek's re-plan instants r seek_replan_s in (t_out[0], T) (none without a seek brace).
  std::vector<double> replan_times() const;
  //! Times in (t_out[0], T) where m(t) has a kink or a step, and the re-plan instants, sorted.
  std::vector<double> breakpoints() const;
};

}  // namespace bracing
