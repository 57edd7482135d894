// The glue between the closed loop and the integrator: the ClosedLoop as an OdeSystem, with its
// exact Jacobian and f_t at a step's end (ClosedLoop::linearize, from that evaluation's own
// terms) and the dense outputs of a step's ends; the finite-difference Jacobian of the route
// before is kept as an option (IntegratorSettings::analytic_jacobian). (The Python engine
// hands ClosedLoop.derivative to its Dormand-Prince directly: no counterpart there.)
#pragma once

#include "closed_loop.hpp"
#include "integrate.hpp"

namespace bracing {

//! The outputs of the closed loop that are not states, z = (v (n), f_n of the contact set (s)),
//! and their time derivative dz/dt = dz/dy_d f_d + dz/dt at a point where the Jacobian was
//! evaluated (its probes give dz/dy_d with the columns of J). Between two such points (a step's
//! ends) the samples take z from the cubic Hermite interpolant, like the states.
struct OutputPoint {
  double t = -1.0;
  Vec z, dz;
};

//! The ClosedLoop as an ODE: stages and step ends run the stop checks, the Jacobian probes do
//! not; a step end keeps its by-products (f_n, gaps) in ``end``.
class ClosedLoopOde : public OdeSystem {
 public:
  explicit ClosedLoopOde(ClosedLoop& closed_loop, bool analytic = true)
      : loop(closed_loop), analytic_(analytic && closed_loop.linearizable()) {}
  int size() const override { return loop.ny; }
  int stiff_size() const override { return loop.nd; }
  int second_order_size() const override { return loop.n; }  // theta' = theta_dot
  bool diagonal_block(int& start, int& size) const override {  // the currents (Eq. 21)
    start = 2 * loop.n;
    size = loop.n;
    return true;
  }
  void rhs(double t, const Vec& y, Vec& f) override { loop.eval(t, y, f, nullptr, true); }
  void rhs_end(double t, const Vec& y, Vec& f) override {
    loop.eval(t, y, f, &end, true);
    if (analytic_) {  // the next step's Jacobian, exact, from this evaluation's own terms
      loop.linearize(t, y, J_end_, ft_end_, &Gz_, &dzdt_end_);
    } else {
      loop.current_columns(y, current_);  // the next step's Jacobian starts here
      loop.output_current_columns(dz_di_);
    }
    loop.outputs(z_end_);
    cache_t_ = t;
    cache_y_ = y;
  }
  void probe(double t, const Vec& y, Vec& f) override { loop.eval(t, y, f, nullptr, false); }
  //! At the last step end (t, y) the exact Jacobian of rhs_end (no evaluation). Else, and always
  //! with the finite-difference option: finite differences in theta, theta_dot and the
  //! estimator/placement states, the current columns analytic (ClosedLoop::current_columns)
  //! when (t, y) is the last step end, and there the outputs' derivatives dz/dy_d from the same
  //! probes.
  int jacobian(double t, const Vec& y, const Vec& f, Mat& J) override {
    const int n = loop.n;
    cached_ = t == cache_t_ && cache_y_.size() == y.size() && cache_y_ == y;
    if (analytic_ && cached_) {
      J = J_end_;
      return 0;
    }
    J.resize(loop.ny, loop.nd);
    yp_ = y;
    fp_.resize(y.size());
    if (cached_) Gz_.resize(z_end_.size(), loop.nd);
    int used = 0;
    for (int j = 0; j < loop.nd; ++j) {
      if (cached_ && j >= 2 * n && j < 3 * n) continue;
      const double dj = fd_column(t, y, f, j, J, yp_, fp_);
      if (cached_) {
        loop.outputs(zp_);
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
  //! f_t exact at a step end (else by a forward difference); there also dz/dt, which completes
  //! the output point.
  double time_derivative(double t, const Vec& y, const Vec& f, Vec& ft) override {
    if (analytic_ && cached_) {
      ft = ft_end_;
      OutputPoint& out = points_[next_point_];
      next_point_ ^= 1;
      out.t = t;
      out.z = z_end_;
      out.dz = dzdt_end_;
      out.dz.noalias() += Gz_ * f.head(loop.nd);
      return 0.0;
    }
    const double dt = OdeSystem::time_derivative(t, y, f, ft);
    if (!cached_) return dt;
    loop.outputs(zp_);
    OutputPoint& out = points_[next_point_];
    next_point_ ^= 1;
    out.t = t;
    out.z = z_end_;
    out.dz = (zp_ - z_end_) / dt;
    out.dz.noalias() += Gz_ * f.head(loop.nd);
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
  ClosedLoop& loop;
  Aux end;

 private:
  bool analytic_ = true;
  Mat current_, Gz_, dz_di_, J_end_;
  Vec ft_end_, dzdt_end_;
  double cache_t_ = -1.0;
  bool cached_ = false;
  Vec cache_y_, yp_, fp_, z_end_, zp_;
  OutputPoint points_[2];
  int next_point_ = 0;
};

}  // namespace bracing
