#include "motor.hpp"

#include <cmath>

namespace bracing {

void motor_torque(const Problem& pb, const Vec& i, Vec& tau_m) { tau_m = pb.Km.cwiseProduct(i); }

void current_rate(const Problem& pb, const Vec& v, const Vec& i, const Vec& dtheta,
                  Eigen::Ref<Vec> di_dt) {
  di_dt = (v - pb.R.cwiseProduct(i) - pb.Km.cwiseProduct(dtheta)).cwiseQuotient(pb.L);
}

void voltage_law(const Problem& pb, const Vec& tau, const Eigen::Ref<const Vec>& dtheta,
                 const Eigen::Ref<const Vec>& i, Vec& v, Vec& dv_di) {
  v.resize(pb.n);
  dv_di.setZero(pb.n);
  for (int j = 0; j < pb.n; ++j) {
    double vj = pb.Kv[j] * tau[j];                                       // Eq. 25
    if (pb.current_loop) {  // back-EMF fed forward, the current error fed back
      vj += pb.Km[j] * dtheta[j] + pb.current_loop_gain_V_per_A[j] * (tau[j] / pb.Km[j] - i[j]);
      dv_di[j] = -pb.current_loop_gain_V_per_A[j];
    }
    const double vl = pb.voltage_limit_V[j];
    if (pb.saturate && !std::isinf(vl) && std::fabs(vj) > vl) {
      vj = std::copysign(vl, vj);
      dv_di[j] = 0.0;
    }
    v[j] = vj;
  }
}

}  // namespace bracing
