#include "estimator.hpp"

#include <cmath>

namespace bracing {

void observer_rates(const Problem& pb, const BodyTerms& body, const Vec3& g_w,
                    const Vec& dtheta, const Vec& tau_m, const Vec& tau_c, const Vec& p_hat,
                    double m_hat, Vec& dp_hat, double& dm_hat) {
  const Vec p0 = body.M0 * dtheta;
  const Vec r = pb.observer_gain_per_s * (p0 - p_hat);
  dp_hat = tau_m + tau_c - pb.D.cwiseProduct(dtheta) + body.coriolis_T_v - body.g0 + r;
  const Vec phi = -(body.payload.J.transpose() * g_w);
  const double m_raw = -phi.dot(r) / (phi.dot(phi) + 1e-12);
  // a smooth clip into [0, m_max] (bracing/problem.py): a hard one would put a kink in the
  // right-hand side at a payload of 0 kg, where the estimator usually sits
  const double eps = 0.01;  // [kg], ESTIMATE_SMOOTHING_KG
  const double lo = 0.5 * (m_raw + std::sqrt(m_raw * m_raw + eps * eps));
  const double gap = pb.estimate_max_kg - lo;
  const double clipped = pb.estimate_max_kg - 0.5 * (gap + std::sqrt(gap * gap + eps * eps));
  dm_hat = (clipped - m_hat) / pb.estimate_time_constant_s;
}

}  // namespace bracing
