// Online brace placement: the target b_k of an online brace follows the map T_k(m_hat)
// (bracing/problem.py; the Python twin is bracing/placement.py: PlacementMap.target,
// placement_rate):
//   T_k(m): placement_target_m[k] linear over placement_payload_kg, clamped at its ends
//   u = (T_k(m_hat) - b_k) / tau_b,  bdot_k = u min(1, v_max / |u|)   (0 when u = 0)
#pragma once

#include "problem.hpp"

namespace bracing {

//! T_k(m) [m]: the placement map of brace k, linear in the payload grid, clamped at its ends.
Vec3 placement_target(const Problem& pb, int k, double m);

//! bdot_k [m/s] of the online brace at b_k [m] for the payload m_hat [kg].
Vec3 placement_rate(const Problem& pb, int k, const Vec3& b, double m_hat);

}  // namespace bracing
