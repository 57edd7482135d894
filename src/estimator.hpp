// The payload estimator, a generalized-momentum observer on the payload-0 model
// (bracing/problem.py; the Python twin is bracing/estimator.py: PayloadObserver.rates):
//   dp_hat/dt = tau_m + tau_c - D theta_dot + C_0^T theta_dot - g_0 + r,  r = K_O (M_0 theta_dot - p_hat)
//   m_raw = -(phi . r) / (phi . phi + 1e-12),  phi = -J_P^T g_w
//   dm_hat/dt = (sclip(m_raw, 0, m_max) - m_hat) / tau_m   (a smooth clip, problem.py)
// (the online brace placement that follows the estimate is placement.hpp)
#pragma once

#include "problem.hpp"
#include "rigid_body.hpp"

namespace bracing {

//! (dp_hat/dt (n,), dm_hat/dt) of the observer; tau_c = (J_c^T - J_t^T K) f_n of the plant [N m].
void observer_rates(const Problem& pb, const BodyTerms& body, const Vec3& g_w,
                    const Vec& dtheta, const Vec& tau_m, const Vec& tau_c, const Vec& p_hat,
                    double m_hat, Vec& dp_hat, double& dm_hat);

}  // namespace bracing
