// A linearly implicit integrator for the mildly stiff closed loop (the Python engine integrates
// with its own Dormand-Prince, bracing/integrate.py, on purpose another method): RODAS4 (the
// default, an exact Jacobian every step), ROS4, and the Rosenbrock-W methods ROS34PW2 / ROS34PW3
// of Rang & Angermann (BIT 45, 2005, 761-787), whose Jacobian may be reused over steps (a W-method
// keeps its order with any approximation of it); each with an embedded error estimate, adaptive
// steps and cubic Hermite dense output from the step-end derivatives (the next step's first
// stage).
//
// Stage equations in the transformed form of Hairer & Wanner (Solving ODEs II, IV.7, (7.25)):
//   (I / (h gamma) - J) u_i = f(t + alpha_i h, y + sum_j a_ij u_j) + sum_j (c_ij / h) u_j,
//   y_1 = y + sum_i m_i u_i,  err = sum_i (m_i - mhat_i) u_i,
// with a = alpha Gamma^-1, c = diag(1 / gamma) - Gamma^-1, m = b Gamma^-1 computed from the
// published (alpha, Gamma, b, bhat). J covers the first ``stiff_size`` components (the dynamic
// states); the others (the energy quadratures) have a zero Jacobian block, so their stages are
// explicit (the block lower triangular W: u_q = h gamma (rhs_q + J_qd u_d)). The W-methods do
// without f_t (as a W-method the scheme keeps its order with that column of the Jacobian set to
// zero); RODAS4 (Hairer & Wanner), a Rosenbrock method that needs the exact Jacobian, adds
// d_i h f_t with f_t by a forward difference.
#pragma once

#include <stdexcept>
#include <string>

#include <Eigen/LU>

#include "problem.hpp"

namespace bracing {

//! A Rosenbrock(-W) method of up to 6 stages in the transformed form (a, c, m, e) above, with
//! alpha_i (stage times) and d_i (the coefficients of h f_t; 0 for the W-methods here).
struct RosenbrockTableau {
  static constexpr int kMaxStages = 6;
  std::string name;
  int stages = 0;
  double gamma = 0.0;
  bool w_method = false;   //!< keeps its order with any Jacobian (so a Jacobian may be reused)
  double error_exponent = 1.0 / 3.0;  //!< 1 / (order of the embedded solution + 1)
  double a[kMaxStages][kMaxStages] = {}, c[kMaxStages][kMaxStages] = {};
  double m[kMaxStages] = {}, e[kMaxStages] = {}, alpha_sum[kMaxStages] = {}, d[kMaxStages] = {};
  bool new_f[kMaxStages] = {true, true, true, true, true, true};  //!< false: reuse stage i-1's f
  //! ROS34PW2 / ROS34PW3 (Rang & Angermann 2005), order 3 as W-methods
  static RosenbrockTableau ros34pw2();
  static RosenbrockTableau ros34pw3();
  //! RODAS4 (Hairer & Wanner, Solving ODEs II, Sec. VI.4; rodas.f METH = 1), order 4(3),
  //! stiffly accurate and L-stable; needs the exact Jacobian and f_t
  static RosenbrockTableau rodas4();
  //! ROS4 (Hairer & Wanner, Sec. VI.4; ros4.f, the L-stable METH = 5), order 4(3), 4 stages and
  //! 3 evaluations (the 4th stage reuses the 3rd's f); needs the exact Jacobian and f_t
  static RosenbrockTableau ros4();
  static RosenbrockTableau by_name(const std::string& name);

 private:
  //! The stage times alpha_i, the f_t coefficients d_i and the transformed a, c of an S-stage
  //! method given in the transformed form (the m and e of the solutions are set by the caller).
  template <int S>
  void set_stages(const double (&alpha_in)[S], const double (&d_in)[S],
                  const double (&a_in)[S][S], const double (&c_in)[S][S]) {
    static_assert(S <= kMaxStages, "too many stages");
    stages = S;
    for (int i = 0; i < S; ++i) {
      alpha_sum[i] = alpha_in[i];
      d[i] = d_in[i];
      for (int j = 0; j < S; ++j) {
        a[i][j] = a_in[i][j];
        c[i][j] = c_in[i][j];
      }
    }
  }
  //! From the published (alpha, Gamma, b, bhat) of a 4-stage method.
  void transform4(const double alpha[4][4], const double Gamma[4][4], const double b[4],
                  const double bhat[4]);
};

//! An ODE dy/dt = f(t, y) whose first ``stiff_size`` components carry the Jacobian.
class OdeSystem {
 public:
  virtual ~OdeSystem() = default;
  virtual int size() const = 0;
  virtual int stiff_size() const = 0;
  //! m: the first m components are positions whose rates are the next m components
  //! (y_k' = y_{m+k}, a second-order system), so the stage systems shrink by m (see step()).
  virtual int second_order_size() const { return 0; }
  //! f(t, y); may throw to end the integration.
  virtual void rhs(double t, const Vec& y, Vec& f) = 0;
  //! A block of the stiff states [start, start + size) whose Jacobian rows restricted to the
  //! block's columns are diagonal (the closed loop's currents: di/dt depends on i only through
  //! -R i / L and the current loop's -K_i i): the stage systems are then solved through the Schur
  //! complement of that block. Returns false when there is none.
  virtual bool diagonal_block(int& start, int& size) const { return false; }
  //! f at an accepted step's end (the system may keep by-products); defaults to rhs.
  virtual void rhs_end(double t, const Vec& y, Vec& f) { rhs(t, y, f); }
  //! f at a finite-difference probe (no stop checks); defaults to rhs.
  virtual void probe(double t, const Vec& y, Vec& f) { rhs(t, y, f); }
  //! J = d f / d y_d (size, stiff_size) at (t, y), f = f(t, y): the stiff block on top, the rows
  //! of the explicit components below (they enter as a product, never the LU). Default: forward
  //! differences with probe(), steps sqrt(eps) max(|y_j|, 0.1). Returns the evaluations used.
  virtual int jacobian(double t, const Vec& y, const Vec& f, Mat& J);
  //! f_t = d f / d t at (t, y), f = f(t, y), after jacobian() at the same point (the Rosenbrock
  //! methods' d_i h f_t). Default: a forward difference with probe(); returns its step [s].
  virtual double time_derivative(double t, const Vec& y, const Vec& f, Vec& ft);

 protected:
  //! Column j of J by a forward difference (J sized (size, stiff_size)); returns the step taken.
  double fd_column(double t, const Vec& y, const Vec& f, int j, Mat& J, Vec& yp, Vec& fp);
};

struct IntegratorSettings {
  double rtol = 1e-6, atol = 1e-8;
  double max_step = 0.02;       //!< [s]
  double min_step = kMinStepS;  //!< [s] below it: StepCollapse
  long max_steps = 0;           //!< accepted + rejected steps of the run before StepCollapse (0: none)
  int jacobian_age = 4;         //!< accepted steps a Jacobian serves at most
  std::string method = "rodas4";
  bool control_quadratures = true;  //!< the explicit components enter the error norm
  //! the Jacobian of an accepted step's end right away, not when the next step starts (the same
  //! Jacobian; the dense outputs of the closed loop take their derivatives from it)
  bool eager_jacobian = false;
  //! the samples take v and f_n from their cubic Hermite between the output points of a step's
  //! ends (7 % faster; v and f_n then differ from the law at the sampled state by the
  //! interpolation error, 1e-8 of their scale) instead of one evaluation per sample at the
  //! interpolated state (the default: the recorded outputs are those of the recorded states)
  bool interpolate_outputs = false;
  //! the closed loop's Jacobian exact from its own derivatives (linearize.cpp), else by finite
  //! differences (the route before, kept for comparison: the same steps to within a few)
  bool analytic_jacobian = true;
};

struct Counters {
  long steps = 0, rejected = 0, jacobians = 0;
};

struct StepCollapse : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Rosenbrock {
 public:
  Rosenbrock(OdeSystem& sys, const IntegratorSettings& settings, Counters& counters);

  //! Starts at (t, y) with the first step h0 [s]; evaluates f(t, y).
  void start(double t, const Vec& y, double h0);
  //! Continues from a changed state at t (an impact, new contact sets): new f, new Jacobian.
  void restart(double t, const Vec& y);
  //! One accepted step that ends at t_stop if t_stop is within reach. Throws StepCollapse.
  void step(double t_stop);
  //! The state at t in [t_prev, t] of the last step (cubic Hermite).
  void interpolate(double t, Vec& out) const;
  //! The Jacobian was evaluated at the last step's start and at its end (eager_jacobian).
  bool jacobians_at_both_ends() const { return jac_at_start_ && jac_valid_ && jac_fresh_; }

  double t() const { return t_; }
  double t_prev() const { return t0_; }
  const Vec& y() const { return y_; }
  const Vec& f() const { return f_; }
  double next_step() const { return h_; }

 private:
  void new_jacobian();  //!< J and f_t at the current point (t_, y_)
  //! Factors the reduced stage matrix W (r, r): an LU of W, or of the Schur complement of the
  //! diagonal block when its part of W is diagonal.
  void factor(double hg);
  //! x = W^-1 b in the reduced system.
  void solve_reduced(const Vec& b, Eigen::Ref<Vec> x);
  OdeSystem& sys_;
  IntegratorSettings set_;
  Counters& cnt_;
  RosenbrockTableau tab_;
  int ny_, nd_, m_;  // sizes: all, dynamic (stiff), second-order positions
  double t_ = 0.0, t0_ = 0.0, h_ = 0.0;
  Vec y_, f_, y0_, f0_;
  Mat J_, W_;
  Eigen::PartialPivLU<Mat> lu_;
  // the Schur complement of the diagonal block (reduced indices [bb_, bb_ + nb_))
  bool has_block_ = false, schur_ = false;
  int bb_ = 0, nb_ = 0;
  Mat S_, Wab_, WbaS_;
  Vec Dinv_, xb_, ra_, xa_;
  bool jac_valid_ = false;
  int jac_age_ = 0;
  bool jac_fresh_ = false;  // computed at the current point
  bool jac_at_start_ = false;  // the last accepted step started with a fresh Jacobian
  Vec u_[RosenbrockTableau::kMaxStages], stage_y_, stage_f_, rhs_, rhs2_, y1_, err_, ft_;
};

}  // namespace bracing
