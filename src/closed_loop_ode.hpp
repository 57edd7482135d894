// The glue between the closed loop and the integrator: the System as an OdeSystem, and the
// recorder of the output samples (every field of bracing.problem.Samples).
#pragma once

#include <string>
#include <vector>

#include "integrate.hpp"
#include "system.hpp"

namespace bracing {

//! The outputs of the closed loop that are not states, z = (v (n), f_n of the contact set (s)),
//! and their time derivative dz/dt = dz/dy_d f_d + dz/dt at a point where the Jacobian was
//! evaluated (its probes give dz/dy_d with the columns of J). Between two such points (a step's
//! ends) the samples take z from the cubic Hermite interpolant, like the states.
struct OutputPoint {
  double t = -1.0;
  Vec z, dz;
};

//! The System as an ODE: stages and step ends run the stop checks, the Jacobian probes do not;
//! a step end keeps its by-products (f_n, gaps) in ``end``.
class ClosedLoop : public OdeSystem {
 public:
  explicit ClosedLoop(System& system) : sys(system) {}
  int size() const override { return sys.ny; }
  int stiff_size() const override { return sys.nd; }
  int second_order_size() const override { return sys.n; }  // theta' = theta_dot
  void rhs(double t, const Vec& y, Vec& f) override { sys.eval(t, y, f, nullptr, true); }
  void rhs_end(double t, const Vec& y, Vec& f) override {
    sys.eval(t, y, f, &end, true);
    sys.current_columns(y, current_);  // the next step's Jacobian starts here
    sys.outputs(z_end_);
    sys.output_current_columns(dz_di_);
    cache_t_ = t;
    cache_y_ = y;
  }
  void probe(double t, const Vec& y, Vec& f) override { sys.eval(t, y, f, nullptr, false); }
  //! Finite differences in theta, theta_dot and the estimator/placement states; the current
  //! columns analytic (System::current_columns) when (t, y) is the last step end, and there the
  //! outputs' derivatives dz/dy_d from the same probes.
  int jacobian(double t, const Vec& y, const Vec& f, Mat& J) override {
    const int n = sys.n;
    J.resize(sys.ny, sys.nd);
    yp_ = y;
    fp_.resize(y.size());
    cached_ = t == cache_t_ && cache_y_.size() == y.size() && cache_y_ == y;
    if (cached_) Gz_.resize(z_end_.size(), sys.nd);
    int used = 0;
    for (int j = 0; j < sys.nd; ++j) {
      if (cached_ && j >= 2 * n && j < 3 * n) continue;
      const double dj = fd_column(t, y, f, j, J, yp_, fp_);
      if (cached_) {
        sys.outputs(zp_);
        Gz_.col(j) = (zp_ - z_end_) / dj;
      }
      ++used;
    }
    if (cached_) {
      J.middleCols(2 * n, n) = current_;
      Gz_.middleCols(2 * n, n) = dz_di_;
    }
    return used;
  }
  //! f_t by a forward difference; at a step end also dz/dt, which completes the output point.
  double time_derivative(double t, const Vec& y, const Vec& f, Vec& ft) override {
    const double dt = OdeSystem::time_derivative(t, y, f, ft);
    if (!cached_) return dt;
    sys.outputs(zp_);
    OutputPoint& out = points_[next_point_];
    next_point_ ^= 1;
    out.t = t;
    out.z = z_end_;
    out.dz = (zp_ - z_end_) / dt;
    out.dz.noalias() += Gz_ * f.head(sys.nd);
    return dt;
  }
  //! The output points at t0 and t1 (the last step's ends), or null when there are none.
  bool output_points(double t0, double t1, const OutputPoint*& a, const OutputPoint*& b) const {
    a = b = nullptr;
    for (const OutputPoint& pt : points_) {
      if (pt.t == t0) a = &pt;
      if (pt.t == t1) b = &pt;
    }
    return a != nullptr && b != nullptr && a != b && a->z.size() == b->z.size();
  }
  System& sys;
  Aux end;

 private:
  Mat current_, Gz_, dz_di_;
  double cache_t_ = -1.0;
  bool cached_ = false;
  Vec cache_y_, yp_, fp_, z_end_, zp_;
  OutputPoint points_[2];
  int next_point_ = 0;
};

//! The output samples, row-major, NaN until recorded.
struct Recorder {
  Recorder(const Problem& pb, bool braced);
  int N, n, p, nfn;
  std::vector<double> theta, dtheta, cur, v, fn, hand, hand_d, brace, constraint, energy_in,
      losses, payload, payload_est, brace_target;
  int reached = 0;  //!< index of the last sample recorded
  //! Sample k at t [s]: the state y with the by-products of its evaluation (current sets).
  void record(int k, const Vec& y, const Aux& aux, const System& sys);
  //! The run ends at t [s]: drop the samples after it.
  void stop_at(const Vec& t_out, double t);
};

//! Integrates with the current contact sets from (ta, ya) to tb and returns the state there;
//! with ``record``, records the output samples in (ta, tb].
Vec advance(ClosedLoop& ode, const IntegratorSettings& settings, Counters& cnt, Recorder& rec,
            const Vec& t_out, double ta, const Vec& ya, double tb, bool record);

}  // namespace bracing
