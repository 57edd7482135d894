#include "problem.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace bracing {

namespace {

[[noreturn]] void fail(const std::string& message) { throw std::invalid_argument(message); }

void require_finite(const Vec& v, const char* name) {
  for (Eigen::Index k = 0; k < v.size(); ++k)
    if (!std::isfinite(v[k])) fail(std::string("problem.") + name + ": must be finite");
}

void require_positive(const Vec& v, const char* name) {
  for (Eigen::Index k = 0; k < v.size(); ++k)
    if (!(v[k] > 0.0) || !std::isfinite(v[k]))
      fail(std::string("problem.") + name + ": must be finite and > 0");
}

}  // namespace

void Problem::finish() {
  if (n < 1) fail("problem.n: need at least one joint");
  p = static_cast<int>(brace_fids.size());
  require_finite(D, "D");
  require_finite(Km, "Km");
  require_positive(R, "R");
  require_positive(L, "L");
  require_finite(Kv, "Kv");
  const Vec& Ki = current_loop_gain_V_per_A;
  for (Eigen::Index k = 0; k < Ki.size(); ++k)
    if (!(Ki[k] >= 0.0) || !std::isfinite(Ki[k]))
      fail("problem.current_loop_gain_V_per_A: must be finite and >= 0 V/A");
  current_loop = (Ki.array() > 0.0).any();
  require_finite(offsets, "offsets");
  require_finite(friction_K, "friction_K");
  require_finite(control_friction_K, "control_friction_K");
  require_finite(fn_desired_N, "fn_desired_N");
  require_finite(theta0, "theta0");
  const Vec &ts = payload_schedule_t_s, &ms = payload_schedule_kg;
  require_finite(ts, "payload_schedule_t_s");
  require_finite(ms, "payload_schedule_kg");
  if (ts.size() < 1) fail("problem.payload_schedule_t_s: need at least one entry");
  for (Eigen::Index k = 1; k < ts.size(); ++k)
    if (ts[k] < ts[k - 1]) fail("problem.payload_schedule_t_s: times must not decrease");
  for (Eigen::Index k = 0; k < ms.size(); ++k)
    if (ms[k] < 0.0) fail("problem.payload_schedule_kg: masses must be >= 0 kg");
  if (!(rtol > 0.0) || !(atol > 0.0) || !std::isfinite(rtol) || !std::isfinite(atol))
    fail("problem.rtol, problem.atol: must be finite and > 0");
  if (!(max_step_s > 0.0)) fail("problem.max_step_s: must be > 0 s");
  if (!(slip_width_mps > 0.0) || !std::isfinite(slip_width_mps))
    fail("problem.slip_width_mps: must be finite and > 0 m/s");
  if (!(baumgarte_alpha >= 0.0) || !(baumgarte_beta >= 0.0) || !std::isfinite(baumgarte_alpha) ||
      !std::isfinite(baumgarte_beta))
    fail("problem.baumgarte_alpha, baumgarte_beta: must be finite and >= 0 1/s");
  if (!(painleve_ratio > 0.0 && painleve_ratio < 1.0))
    fail("problem.painleve_ratio: must be in (0, 1)");
  if (t_out.size() < 1 || !(t_out[0] >= 0.0) || !std::isfinite(t_out[0]))
    fail("problem.t_out: must start at a finite time >= 0 s (0 for a run)");
  for (Eigen::Index k = 1; k < t_out.size(); ++k)
    if (!(t_out[k] > t_out[k - 1]) || !std::isfinite(t_out[k]))
      fail("problem.t_out: times must increase");
  if (estimator) {
    if (!(observer_gain_per_s > 0.0)) fail("problem.observer_gain_per_s: must be > 0 1/s");
    if (!(estimate_time_constant_s > 0.0))
      fail("problem.estimate_time_constant_s: must be > 0 s");
    if (!(estimate_max_kg >= 0.0)) fail("problem.estimate_max_kg: must be >= 0 kg");
    if (!std::isfinite(estimate_initial_kg)) fail("problem.estimate_initial_kg: must be finite");
  }
  // the path target (bracing/problem.py, "Hand target")
  path = target_t_s.size() > 0;
  require_finite(target_t_s, "target_t_s");
  if (path && target_t_s.size() < 2) fail("problem.target_t_s: need at least 2 waypoints");
  for (Eigen::Index k = 1; k < target_t_s.size(); ++k)
    if (!(target_t_s[k] > target_t_s[k - 1])) fail("problem.target_t_s: times must increase");
  for (const auto& piece : target_coeffs)
    for (const Vec3& c : piece)
      if (!c.allFinite()) fail("problem.target_coeffs: must be finite");
  // the joint-limit avoidance (bracing/problem.py, "Controller")
  if (limit_avoidance) {
    for (int j = 0; j < n; ++j) {
      const double k = limit_gain[j];
      if (!(k >= 0.0) || !std::isfinite(k))
        fail("problem.limit_gain: must be finite and >= 0 (N m or N)");
      const bool finite = std::isfinite(limit_lower[j]) && std::isfinite(limit_upper[j]);
      if (k > 0.0 && finite && !(limit_margin[j] > 0.0 && std::isfinite(limit_margin[j])))
        fail("problem.limit_margin: must be finite and > 0 where a joint has limits and a gain");
    }
  }
  unit_normals.resize(p);
  P.resize(p);
  online_slot.assign(p, -1);
  n_online = 0;
  for (int k = 0; k < p; ++k) {
    const double len = normals[k].norm();
    if (!(len > 1e-12) || !std::isfinite(len)) {
      std::ostringstream s;
      s << "problem.normals[" << k << "]: need a finite, non-zero normal";
      fail(s.str());
    }
    P[k] = 1.0 / len;
    unit_normals[k] = normals[k] * P[k];
    if (online[k] || seek[k]) online_slot[k] = n_online++;
    if (seek[k]) any_seek = true;
  }
  if (!(current_noise_A >= 0.0) || !std::isfinite(current_noise_A))
    fail("problem.current_noise_A: must be finite and >= 0 A");
  if (current_noise_A > 0.0 && (!(noise_dt_s > 0.0) || !std::isfinite(noise_dt_s)))
    fail("problem.noise_dt_s: must be finite and > 0 s");
  if (any_seek) {
    if (!(seek_replan_s > 0.0) || !std::isfinite(seek_replan_s))
      fail("problem.seek_replan_s: must be finite and > 0 s");
    if (!(seek_settle_s >= 0.0) || !(seek_window_s > 0.0) || !std::isfinite(seek_settle_s) ||
        !std::isfinite(seek_window_s))
      fail("problem.seek_settle_s, seek_window_s: must be finite, >= 0 s and > 0 s");
    if (!(seek_radius_min_m > 0.0) || !(seek_radius_max_m >= seek_radius_min_m) ||
        !std::isfinite(seek_radius_max_m))
      fail("problem.seek_radius_min_m, seek_radius_max_m: need 0 < R_min <= R_max (finite)");
    if (seek_candidates < 3 || seek_candidates % 2 == 0)
      fail("problem.seek_candidates: must be odd and >= 3");
    if (!(seek_replan_payload_kg > 0.0) || !(seek_refresh_s >= 0.0) || !(seek_range_m > 0.0))
      fail("problem.seek_replan_payload_kg, seek_refresh_s, seek_range_m: must be > 0, >= 0, > 0");
  }
  if (n_online > 0) {
    if (placement_payload_kg.size() < 1)
      fail("problem.placement_payload_kg: need at least one payload for online braces");
    for (Eigen::Index k = 1; k < placement_payload_kg.size(); ++k)
      if (!(placement_payload_kg[k] > placement_payload_kg[k - 1]))
        fail("problem.placement_payload_kg: payloads must increase");
    if (!(placement_time_constant_s > 0.0))
      fail("problem.placement_time_constant_s: must be > 0 s");
    if (!(placement_speed_mps > 0.0)) fail("problem.placement_speed_mps: must be > 0 m/s");
  }
}

int Problem::schedule_interval(double t) const {
  const Vec& ts = payload_schedule_t_s;
  const Eigen::Index size = ts.size();
  if (t <= ts[0]) return 0;
  if (t >= ts[size - 1]) return static_cast<int>(size);
  // first k with ts[k] > t (numpy searchsorted side="right")
  const double* begin = ts.data();
  return static_cast<int>(std::upper_bound(begin, begin + size, t) - begin);
}

double Problem::payload_in(int k, double t) const {
  const Vec &ts = payload_schedule_t_s, &ms = payload_schedule_kg;
  const int size = static_cast<int>(ts.size());
  if (k <= 0) return ms[0];
  if (k >= size) return ms[size - 1];
  const double t0 = ts[k - 1], t1 = ts[k];
  if (t1 == t0) return ms[k];
  return ms[k - 1] + (ms[k] - ms[k - 1]) * (t - t0) / (t1 - t0);
}

std::vector<double> Problem::replan_times() const {
  std::vector<double> out;
  if (!any_seek) return out;
  const double t0 = t_out[0], T = t_out[t_out.size() - 1], dt = seek_replan_s;
  // r dt for r = floor(t0 / dt) + 1 ... ceil(T / dt) - 1, inside (t0, T) (problem.py)
  const long first = static_cast<long>(std::floor(t0 / dt)) + 1;
  const long last = static_cast<long>(std::ceil(T / dt)) - 1;
  for (long r = first; r <= last; ++r) {
    const double t = static_cast<double>(r) * dt;
    if (t > t0 && t < T) out.push_back(t);
  }
  return out;
}

std::vector<double> Problem::breakpoints() const {
  const double t0 = t_out[0], T = t_out[t_out.size() - 1];
  std::vector<double> all = replan_times();
  for (Eigen::Index k = 0; k < payload_schedule_t_s.size(); ++k) all.push_back(payload_schedule_t_s[k]);
  std::sort(all.begin(), all.end());
  std::vector<double> out;
  for (const double tb : all)
    if (tb > t0 && tb < T && (out.empty() || out.back() != tb)) out.push_back(tb);
  return out;
}

}  // namespace bracing
