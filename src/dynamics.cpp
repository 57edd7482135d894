#include "dynamics.hpp"

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/LU>

namespace bracing {

bool spd_inverse(const Mat& M, Mat& Minv, Mat& L) {
  const int n = static_cast<int>(M.rows());
  L = M;  // L (lower) = chol(M), column by column
  for (int j = 0; j < n; ++j) {
    double d = L(j, j);
    for (int k = 0; k < j; ++k) d -= L(j, k) * L(j, k);
    if (!(d > 0.0) || !std::isfinite(d)) return false;
    d = std::sqrt(d);
    L(j, j) = d;
    for (int i = j + 1; i < n; ++i) {
      double s = L(i, j);
      for (int k = 0; k < j; ++k) s -= L(i, k) * L(j, k);
      L(i, j) = s / d;
    }
  }
  for (int j = 0; j < n; ++j) {  // L <- L^-1 (lower), column by column
    L(j, j) = 1.0 / L(j, j);
    for (int i = j + 1; i < n; ++i) {
      double s = 0.0;
      for (int k = j; k < i; ++k) s -= L(i, k) * L(k, j);
      L(i, j) = s / L(i, i);
    }
  }
  Minv.resize(n, n);  // M^-1 = L^-T L^-1, symmetric
  for (int j = 0; j < n; ++j)
    for (int i = j; i < n; ++i) {
      double s = 0.0;
      for (int k = i; k < n; ++k) s += L(k, i) * L(k, j);
      Minv(i, j) = Minv(j, i) = s;
    }
  return true;
}

bool PayloadArm::build(const BodyTerms& body, const Vec3& g_w, double mass, const Vec& D,
                        const Vec& dtheta, bool same_configuration) {
  const Mat3X& Jp = body.payload.J;
  nle = body.nle0;
  if (mass != 0.0) nle.noalias() += mass * (Jp.transpose() * (body.payload.a0 - g_w));
  bias = nle + D.cwiseProduct(dtheta);
  if (same_configuration && valid && mass == m) return true;
  m = mass;
  ++stamp;
  M = body.M0;
  if (mass != 0.0) M.noalias() += mass * (Jp.transpose() * Jp);
  valid = spd_inverse(M, Minv, L_);
  return valid;
}

Vec gravity_torque(const BodyTerms& body, const Vec3& g_w, double mass) {
  Vec g = body.g0;
  if (mass != 0.0) g.noalias() -= mass * (body.payload.J.transpose() * g_w);
  return g;
}

void plant_acceleration(const PayloadArm& plant, const ForceRelation* rel, const Vec& tau_m,
                        const Vec& fn, Vec& ddtheta, Vec& g) {
  g = tau_m - plant.bias;
  if (rel != nullptr && rel->size() > 0) g.noalias() += rel->WT * fn;
  ddtheta.noalias() = plant.Minv * g;
}

Vec plastic_impact(const Mat& M, const Mat& Cq, const Vec& dtheta) {
  const Eigen::LLT<Mat> llt(M);  // once per impact
  const Mat BT = llt.solve(Cq.transpose());                 // M^-1 Cq^T
  const Mat Mc = Cq * BT;
  const Vec approach = (Cq * dtheta).cwiseMin(0.0);
  const Vec lam = Mc.partialPivLu().solve(approach);
  return dtheta - BT * lam;
}

}  // namespace bracing
