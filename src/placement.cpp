#include "placement.hpp"

#include <algorithm>
#include <cmath>

namespace bracing {

Vec3 placement_target(const Problem& pb, int k, double m) {
  const Vec& grid = pb.placement_payload_kg;
  const std::vector<Vec3>& T = pb.placement_target_m[k];
  const Eigen::Index size = grid.size();
  if (size == 1 || m <= grid[0]) return T[0];
  if (m >= grid[size - 1]) return T[size - 1];
  const double* begin = grid.data();
  const Eigen::Index j = std::upper_bound(begin, begin + size, m) - begin;  // grid[j-1] <= m < grid[j]
  const double w = (m - grid[j - 1]) / (grid[j] - grid[j - 1]);
  return T[j - 1] + w * (T[j] - T[j - 1]);
}

Vec3 goal_rate(const Problem& pb, const Vec3& b, const Vec3& goal) {
  const Vec3 u = (goal - b) / pb.placement_time_constant_s;
  const double speed = u.norm();
  if (speed == 0.0) return Vec3::Zero();
  return u * std::min(1.0, pb.placement_speed_mps / speed);
}

Vec3 placement_rate(const Problem& pb, int k, const Vec3& b, double m_hat) {
  return goal_rate(pb, b, placement_target(pb, k, m_hat));
}

double parabola_step(const std::vector<double>& x, const std::vector<double>& f) {
  std::size_t j = 0;
  for (std::size_t i = 1; i < f.size(); ++i)  // the first of equal minima
    if (f[i] < f[j]) j = i;
  if (!std::isfinite(f[j])) return 0.0;
  if (j == 0 || j + 1 == f.size() || !std::isfinite(f[j - 1]) || !std::isfinite(f[j + 1]))
    return x[j];
  const double x0 = x[j - 1], x1 = x[j], x2 = x[j + 1], f0 = f[j - 1], f1 = f[j], f2 = f[j + 1];
  const double a = (x1 - x0) * (f1 - f2), b = (x1 - x2) * (f1 - f0);
  const double den = a - b;
  if (!(den < 0.0)) return x1;  // collinear or repeated points: no vertex
  const double vertex = x1 - 0.5 * ((x1 - x0) * a - (x1 - x2) * b) / den;
  return std::min(std::max(vertex, x0), x2);
}

SeekPlanner::SeekPlanner(const Problem& pb) : goals(pb.brace_target_m), pb_(pb) {
  for (int k = 0; k < pb.p; ++k) {
    if (!pb.seek[k]) continue;
    for (int a = 0; a < 2; ++a)
      if (pb.seek_directions[k][a].cwiseAbs().sum() > 0.0) coords.emplace_back(k, a);
  }
  radius.assign(coords.size(), pb.seek_radius_max_m);
}

bool SeekPlanner::converged() const {
  for (const double r : radius)
    if (!(r <= pb_.seek_radius_min_m)) return false;
  return true;
}

bool SeekPlanner::due(double t, double m, bool all_in_contact) {
  if (coords.empty() || !all_in_contact) return false;
  if (!planned) return true;
  if (std::fabs(m - m_plan) > pb_.seek_replan_payload_kg) {
    radius.assign(coords.size(), pb_.seek_radius_max_m);
    return true;
  }
  if (!converged()) return true;
  return pb_.seek_refresh_s > 0.0 && t - t_plan >= pb_.seek_refresh_s - 1e-9;
}

void SeekPlanner::candidates(int& brace, std::vector<double>& offsets,
                             std::vector<Vec3>& goals_out) const {
  const auto [k, a] = coords[next];
  const Vec3& d = pb_.seek_directions[k][a];
  const double s = d.dot(goals[k] - pb_.brace_target_m[k]);
  const double lim = pb_.seek_range_m, R = radius[next];
  const int c = pb_.seek_candidates;
  brace = k;
  offsets.resize(c);
  goals_out.resize(c);
  for (int i = 0; i < c; ++i) {
    // numpy's linspace(-1, 1, c): -1 + i (2 / (c - 1)), the last exactly 1
    const double u = i == c - 1 ? 1.0 : -1.0 + static_cast<double>(i) * (2.0 / (c - 1));
    offsets[i] = std::min(std::max(s + R * u, -lim), lim) - s;
    goals_out[i] = goals[k] + offsets[i] * d;
  }
}

SeekPlan SeekPlanner::accept(double t, double m, const std::vector<double>& offsets,
                             const std::vector<double>& costs) {
  const auto [k, a] = coords[next];
  const double step = parabola_step(offsets, costs);
  goals[k] = goals[k] + step * pb_.seek_directions[k][a];
  double r = radius[next];
  r = std::min(std::max(std::max(2.0 * std::fabs(step), 0.25 * r), pb_.seek_radius_min_m),
               pb_.seek_radius_max_m);
  radius[next] = r;
  next = (next + 1) % coords.size();
  planned = true;
  m_plan = m;
  t_plan = t;
  SeekPlan plan;
  plan.t_s = t;
  plan.brace = k;
  plan.direction = a;
  plan.payload_kg = m;
  plan.offsets_m = offsets;
  plan.costs_J = costs;
  plan.step_m = step;
  plan.goal_m = goals[k];
  plan.radius_m = r;
  return plan;
}

Problem prediction_problem(const Problem& pb, double t, double m, const std::vector<Vec3>& goals) {
  Problem out = pb;
  out.payload_schedule_t_s = Vec::Constant(1, t);
  out.payload_schedule_kg = Vec::Constant(1, m);
  out.friction_K = pb.control_friction_K;
  out.estimator = false;
  out.current_noise_A = 0.0;
  for (int k = 0; k < pb.p; ++k) {
    if (!pb.seek[k]) continue;
    out.online[k] = 1;
    out.seek[k] = 0;
    for (Vec3& row : out.placement_target_m[k]) row = goals[k];
  }
  out.lift_off_continue = false;
  out.t_out = Vec(3);
  out.t_out << t, t + pb.seek_settle_s, t + pb.seek_settle_s + pb.seek_window_s;
  out.finish();
  return out;
}

}  // namespace bracing
