#include "placement.hpp"

#include <algorithm>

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

Vec3 placement_rate(const Problem& pb, int k, const Vec3& b, double m_hat) {
  const Vec3 u = (placement_target(pb, k, m_hat) - b) / pb.placement_time_constant_s;
  const double speed = u.norm();
  if (speed == 0.0) return Vec3::Zero();
  return u * std::min(1.0, pb.placement_speed_mps / speed);
}

}  // namespace bracing
