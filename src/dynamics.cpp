#include "dynamics.hpp"

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/LU>

namespace bracing {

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
  valid = Minv.factor(M);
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
  plant.Minv.apply(g, ddtheta);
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
