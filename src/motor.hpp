// DC motors and reducers at the joints (bracing/problem.py; the Python twin is bracing/motor.py:
// DriveParameters.torque, DriveParameters.current_rate, VoltageLaw.voltage):
//   tau_m = K_m i                                                                      (Eq. 20)
//   di/dt = (v - R i - K_m theta_dot) / L                                              (Eq. 21)
//   v = K_v tau                                                                        (Eq. 25)
//   current-controlled drive (K_i > 0): v = K_v tau + K_m theta_dot + K_i (tau / K_m - i)
//   then, with ``saturate``, v clipped to +-voltage_limit_V (the torque clip is control.hpp's)
#pragma once

#include "problem.hpp"

namespace bracing {

//! tau_m = K_m i [N m] of Eq. 20 for the currents i [A].
void motor_torque(const Problem& pb, const Vec& i, Vec& tau_m);

//! di/dt [A/s] of Eq. 21 for the voltages v [V], currents i [A] and joint rates [rad/s].
void current_rate(const Problem& pb, const Vec& v, const Vec& i, const Vec& dtheta,
                  Eigen::Ref<Vec> di_dt);

//! v [V] of the (clipped) torque command tau [N m] (Eq. 25, or the current loop), clipped at
//! the voltage limits with ``saturate``; and d v_j / d i_j (the current loop's -K_i, 0 when
//! clipped) for the Jacobian's current columns.
void voltage_law(const Problem& pb, const Vec& tau, const Eigen::Ref<const Vec>& dtheta,
                 const Eigen::Ref<const Vec>& i, Vec& v, Vec& dv_di);

}  // namespace bracing
