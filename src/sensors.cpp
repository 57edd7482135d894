#include "sensors.hpp"

#include <cmath>

namespace bracing {

namespace {

constexpr std::uint64_t kGolden = 0x9E3779B97F4A7C15ULL;
constexpr std::uint64_t kChannel = 0xD1B54A32D192ED03ULL;  // K1 of bracing/sensors.py
constexpr std::uint64_t kKnot = 0x9E3779B97F4A7C15ULL;     // K2

std::uint64_t mix(std::uint64_t x) {  // splitmix64's output function of x + the golden gamma
  x += kGolden;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

}  // namespace

double knot_value(std::uint64_t seed, std::uint64_t channel, std::int64_t m) {
  const std::uint64_t h1 = mix(mix(seed) ^ (channel * kChannel) ^ (static_cast<std::uint64_t>(m) * kKnot));
  const std::uint64_t h2 = mix(h1);
  const double u1 = static_cast<double>((h1 >> 11) + 1) * 0x1.0p-53;
  const double u2 = static_cast<double>(h2 >> 11) * 0x1.0p-53;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

SensorNoise::SensorNoise(int seed, int count, double dt_s)
    : seed_(static_cast<std::uint64_t>(static_cast<std::int64_t>(seed))), count_(count), dt_(dt_s),
      rows_(4, Vec::Zero(count)) {}

void SensorNoise::at(double t, Vec& out) {
  const double s = t / dt_;
  const double fm = std::floor(s);
  const long long m = static_cast<long long>(fm);
  const double f = s - fm;
  if (!valid_ || m != m0_) {
    for (int j = 0; j < 4; ++j)
      for (int c = 0; c < count_; ++c)
        rows_[j][c] = knot_value(seed_, static_cast<std::uint64_t>(c), m + j - 1);
    m0_ = m;
    valid_ = true;
  }
  const double f2 = f * f, f3 = f2 * f, g = 1.0 - f;
  const double w0 = g * g * g / 6.0, w1 = (3.0 * f3 - 6.0 * f2 + 4.0) / 6.0,
               w2 = (-3.0 * f3 + 3.0 * f2 + 3.0 * f + 1.0) / 6.0, w3 = f3 / 6.0;
  const double scale = std::sqrt(315.0 / 151.0);
  out.resize(count_);
  for (int c = 0; c < count_; ++c)
    out[c] = scale * (w0 * rows_[0][c] + w1 * rows_[1][c] + w2 * rows_[2][c] + w3 * rows_[3][c]);
}

}  // namespace bracing
