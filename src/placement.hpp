// Brace placement beyond the paper (bracing/problem.py; the Python twin is bracing/placement.py):
// the online brace follows a map, the seeking brace a goal its planner sets without one.
//   T_k(m): placement_target_m[k] linear over placement_payload_kg, clamped at its ends
//   u = (g_k - b_k) / tau_b,  bdot_k = u min(1, v_max / |u|)   (0 when u = 0),
//   g_k = T_k(m_hat) (online) or the planner's goal (seek)
// The seek's planner (problem.py, "Seek placement"): at each re-plan instant one search along one
// direction d of one brace, candidates g_k + o_i d, their predicted costs J_i (the engine runs the
// prediction_problem from its state), the step = the vertex of the parabola through the best
// candidate and its neighbours (parabola_step), R := min(max(2 |step|, R / 4, R_min), R_max).
#pragma once

#include <limits>
#include <utility>
#include <vector>

#include "problem.hpp"

namespace bracing {

//! T_k(m) [m]: the placement map of brace k, linear in the payload grid, clamped at its ends.
Vec3 placement_target(const Problem& pb, int k, double m);

//! bdot_k [m/s] of a target at b_k [m] moving towards ``goal`` [m] (the law above).
Vec3 goal_rate(const Problem& pb, const Vec3& b, const Vec3& goal);

//! bdot_k [m/s] of the online brace at b_k [m] for the payload m_hat [kg].
Vec3 placement_rate(const Problem& pb, int k, const Vec3& b, double m_hat);

//! The step [m] of one search from increasing ``offsets`` [m] and their ``costs`` [J] (inf:
//! infeasible); placement.py parabola_step, the same operations.
double parabola_step(const std::vector<double>& offsets, const std::vector<double>& costs);

//! One plan (Samples.plans): its time [s], brace, direction, payload [kg], candidate offsets
//! [m] and costs [J], the step [m], the new goal [m] and radius [m].
struct SeekPlan {
  double t_s = 0.0;
  int brace = 0, direction = 0;
  double payload_kg = 0.0;
  std::vector<double> offsets_m, costs_J;
  double step_m = 0.0;
  Vec3 goal_m = Vec3::Zero();
  double radius_m = 0.0;
};

//! The seek's planner (placement.py SeekPlanner).
class SeekPlanner {
 public:
  explicit SeekPlanner(const Problem& pb);
  std::vector<Vec3> goals;                   //!< (p,) g_k [m]
  std::vector<std::pair<int, int>> coords;   //!< (brace, direction) in turn
  std::vector<double> radius;                //!< one R per coordinate [m]
  std::size_t next = 0;
  bool planned = false;
  double m_plan = 0.0, t_plan = -std::numeric_limits<double>::infinity();

  bool converged() const;
  //! Whether to plan at t [s] for the controller's payload m [kg]; an estimate change beyond
  //! seek_replan_payload_kg restarts every radius at R_max.
  bool due(double t, double m, bool all_in_contact);
  //! The next search: its brace, offsets [m] and candidate goals [m].
  void candidates(int& brace, std::vector<double>& offsets, std::vector<Vec3>& goals_out) const;
  //! Takes the step of the search whose candidates had ``offsets`` and ``costs``.
  SeekPlan accept(double t, double m, const std::vector<double>& offsets,
                  const std::vector<double>& costs);

 private:
  const Problem& pb_;
};

//! The problem of one seek prediction at t [s] for the payload m [kg] with the seek braces'
//! goals ``goals`` (placement.py prediction_problem); finished.
Problem prediction_problem(const Problem& pb, double t, double m, const std::vector<Vec3>& goals);

}  // namespace bracing
