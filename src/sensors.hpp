// Seeded sensor noise, a deterministic function of time (bracing/problem.py, "Sensor noise"; the
// Python twin is bracing/sensors.py, whose docstring holds the formulas): channel c is a uniform
// cubic B-spline through N(0, 1) values at the knots m dt, scaled to a mean square of 1,
//   n_c(t) = S sum_{j=-1..2} xi_c(m + j) w_j(f),  s = t / dt, m = floor(s), f = s - m,
// the knot values from splitmix64 (integer arithmetic modulo 2^64) and Box-Muller.
#pragma once

#include <cstdint>
#include <vector>

#include "problem.hpp"

namespace bracing {

//! xi_c(m) ~ N(0, 1) of channel ``channel`` at knot ``m`` (bracing.sensors.knot_value).
double knot_value(std::uint64_t seed, std::uint64_t channel, std::int64_t m);

//! n_c(t) for the channels 0..count-1 of one seed; keeps the knot values of the last interval.
class SensorNoise {
 public:
  SensorNoise(int seed, int count, double dt_s);
  //! (n_0(t), ..., n_{count-1}(t)) [-] into ``out``.
  void at(double t, Vec& out);

 private:
  std::uint64_t seed_;
  int count_;
  double dt_;
  long long m0_ = 0;            //!< the knot of rows_[1]
  bool valid_ = false;
  std::vector<Vec> rows_;       //!< xi at m0 - 1, m0, m0 + 1, m0 + 2
};

}  // namespace bracing
