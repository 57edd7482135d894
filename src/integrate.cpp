#include "integrate.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace bracing {

// ---------------------------------------------------------------------------- tableaus
// Rang & Angermann (2005), as tabulated in PETSc's rosw.c and in the ROS34PW test tables of
// DUNE and OrdinaryDiffEq.jl (the same digits in each).
RosenbrockTableau RosenbrockTableau::ros34pw2() {
  RosenbrockTableau t;
  t.name = "ros34pw2";
  t.gamma = 4.3586652150845900e-01;
  const double A[4][4] = {{0, 0, 0, 0},
                          {8.7173304301691801e-01, 0, 0, 0},
                          {8.4457060015369423e-01, -1.1299064236484185e-01, 0, 0},
                          {0, 0, 1, 0}};
  const double G[4][4] = {
      {t.gamma, 0, 0, 0},
      {-8.7173304301691801e-01, t.gamma, 0, 0},
      {-9.0338057013044082e-01, 5.4180672388095326e-02, t.gamma, 0},
      {2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, t.gamma}};
  const double b[4] = {2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00,
                       4.3586652150845900e-01};
  const double bh[4] = {3.7810903145819369e-01, -9.6042292212423178e-02, 5.0e-01,
                        2.1793326075422950e-01};
  t.transform4(A, G, b, bh);
  return t;
}

RosenbrockTableau RosenbrockTableau::ros34pw3() {
  RosenbrockTableau t;
  t.name = "ros34pw3";
  t.gamma = 1.0685790213016289e+00;
  const double A[4][4] = {
      {0, 0, 0, 0},
      {2.5155456020628817e+00, 0, 0, 0},
      {5.0777280103144085e-01, 7.5e-01, 0, 0},
      {1.3959081404277204e-01, -3.3111001065419338e-01, 8.2040559712714178e-01, 0}};
  const double G[4][4] = {
      {t.gamma, 0, 0, 0},
      {-2.5155456020628817e+00, t.gamma, 0, 0},
      {-8.7991339217106512e-01, -9.6014187766190695e-01, t.gamma, 0},
      {-4.1731389379448741e-01, 4.1091047035857703e-01, -1.3558873204765276e+00, t.gamma}};
  const double b[4] = {2.2047681286931747e-01, 2.7828278331185935e-03, 7.1844787635140066e-03,
                       7.6955588053404989e-01};
  const double bh[4] = {3.1300297285209688e-01, -2.8946895245112692e-01, 9.7646597959903003e-01,
                        0.0};
  t.transform4(A, G, b, bh);
  return t;
}

// Hairer & Wanner's rodas.f (METH = 1), transformed coefficients as printed there; the sign of
// D4 is rodas.f's (-0.0362...), which some ports flip (it only matters with f_t != 0).
RosenbrockTableau RosenbrockTableau::rodas4() {
  RosenbrockTableau t;
  t.name = "rodas4";
  t.gamma = 0.25;
  t.w_method = false;
  t.error_exponent = 0.25;
  const double alpha[6] = {0.0, 0.386, 0.21, 0.63, 1.0, 1.0};
  const double d[6] = {0.25, -0.1043, 0.1035, -0.3620000000000023e-01, 0.0, 0.0};
  const double a[6][6] = {
      {0, 0, 0, 0, 0, 0},
      {0.1544000000000000e+01, 0, 0, 0, 0, 0},
      {0.9466785280815826e+00, 0.2557011698983284e+00, 0, 0, 0, 0},
      {0.3314825187068521e+01, 0.2896124015972201e+01, 0.9986419139977817e+00, 0, 0, 0},
      {0.1221224509226641e+01, 0.6019134481288629e+01, 0.1253708332932087e+02,
       -0.6878860361058950e+00, 0, 0},
      {0.1221224509226641e+01, 0.6019134481288629e+01, 0.1253708332932087e+02,
       -0.6878860361058950e+00, 1.0, 0}};
  const double c[6][6] = {
      {0, 0, 0, 0, 0, 0},
      {-0.5668800000000000e+01, 0, 0, 0, 0, 0},
      {-0.2430093356833875e+01, -0.2063599157091915e+00, 0, 0, 0, 0},
      {-0.1073529058151375e+00, -0.9594562251023355e+01, -0.2047028614809616e+02, 0, 0, 0},
      {0.7496443313967647e+01, -0.1024680431464352e+02, -0.3399990352819905e+02,
       0.1170890893206160e+02, 0, 0},
      {0.8083246795921522e+01, -0.7981132988064893e+01, -0.3152159432874371e+02,
       0.1631930543123136e+02, -0.6058818238834054e+01, 0}};
  t.set_stages(alpha, d, a, c);
  // y1 = y + sum_{j<5} a_6j u_j + u_6 (stiffly accurate: the 6th stage's point plus u_6);
  // the embedded solution is the 6th stage's point, so the error estimate is u_6
  for (int j = 0; j < 5; ++j) t.m[j] = a[5][j];
  t.m[5] = 1.0;
  t.e[5] = 1.0;
  return t;
}

// Hairer & Wanner's ros4.f, the L-stable method (METH = 5), transformed coefficients as printed
// there and in KPP's Ros4.
RosenbrockTableau RosenbrockTableau::ros4() {
  RosenbrockTableau t;
  t.name = "ros4";
  t.gamma = 0.57282;
  t.w_method = false;
  t.error_exponent = 0.25;
  const double alpha[4] = {0.0, 1.14564, 0.65521686381559, 0.65521686381559};
  const double d[4] = {0.57282, -1.769193891319233, 0.7592633437920482, -0.1049021087100450};
  const double a[4][4] = {{0, 0, 0, 0},
                          {2.0, 0, 0, 0},
                          {1.867943637803922, 0.2344449711399156, 0, 0},
                          {1.867943637803922, 0.2344449711399156, 0, 0}};
  const double c[4][4] = {{0, 0, 0, 0},
                          {-7.137615036412310, 0, 0, 0},
                          {2.580708087951457, 0.6515950076447975, 0, 0},
                          {-2.137148994382534, -0.3214669691237626, -0.6949742501781779, 0}};
  const double m[4] = {2.255570073418735, 0.2870493262186792, 0.4353179431840180,
                       1.093502252409163};
  const double e[4] = {-0.2815431932141155, -0.07276199124938920, -0.1082196201495311,
                       -1.093502252409163};
  t.set_stages(alpha, d, a, c);
  for (int i = 0; i < 4; ++i) {
    t.m[i] = m[i];
    t.e[i] = e[i];
  }
  t.new_f[3] = false;  // a_4j = a_3j, alpha_4 = alpha_3: the 4th stage's f is the 3rd's
  return t;
}

RosenbrockTableau RosenbrockTableau::by_name(const std::string& name) {
  if (name == "ros4") return ros4();
  if (name == "rodas4") return rodas4();
  if (name == "ros34pw2") return ros34pw2();
  if (name == "ros34pw3") return ros34pw3();
  throw std::invalid_argument("integrator: unknown method '" + name +
                              "' (rodas4, ros4, ros34pw2 or ros34pw3)");
}

void RosenbrockTableau::transform4(const double alpha[4][4], const double Gamma[4][4],
                                   const double b[4], const double bhat[4]) {
  stages = 4;
  w_method = true;
  error_exponent = 1.0 / 3.0;
  Eigen::Matrix4d G, Al;
  Eigen::RowVector4d B, Bh;
  for (int i = 0; i < 4; ++i) {
    for (int j = 0; j < 4; ++j) {
      G(i, j) = Gamma[i][j];
      Al(i, j) = alpha[i][j];
    }
    B[i] = b[i];
    Bh[i] = bhat[i];
  }
  const Eigen::Matrix4d Gi = G.triangularView<Eigen::Lower>().solve(Eigen::Matrix4d::Identity());
  const Eigen::Matrix4d An = Al * Gi;
  const Eigen::Matrix4d Cn = Eigen::Vector4d(1.0 / G(0, 0), 1.0 / G(1, 1), 1.0 / G(2, 2),
                                             1.0 / G(3, 3)).asDiagonal().toDenseMatrix() - Gi;
  const Eigen::RowVector4d Mn = B * Gi, Mh = Bh * Gi;
  for (int i = 0; i < 4; ++i) {
    alpha_sum[i] = Al.row(i).sum();
    d[i] = 0.0;  // the W-methods do without f_t
    for (int j = 0; j < 4; ++j) {
      a[i][j] = j < i ? An(i, j) : 0.0;
      c[i][j] = j < i ? Cn(i, j) : 0.0;
    }
    m[i] = Mn[i];
    e[i] = Mn[i] - Mh[i];
  }
}

// ---------------------------------------------------------------------------- Jacobian
double OdeSystem::fd_column(double t, const Vec& y, const Vec& f, int j, Mat& J, Vec& yp,
                            Vec& fp) {
  const double root_eps = std::sqrt(std::numeric_limits<double>::epsilon());
  const double delta = root_eps * std::max(std::abs(y[j]), 0.1);
  yp[j] = y[j] + delta;
  const double dj = yp[j] - y[j];  // the step actually taken
  probe(t, yp, fp);
  J.col(j) = (fp - f) / dj;
  yp[j] = y[j];
  return dj;
}

int OdeSystem::jacobian(double t, const Vec& y, const Vec& f, Mat& J) {
  const int nd = stiff_size();
  J.resize(size(), nd);
  Vec yp = y, fp(y.size());
  for (int j = 0; j < nd; ++j) fd_column(t, y, f, j, J, yp, fp);
  return nd;
}

double OdeSystem::time_derivative(double t, const Vec& y, const Vec& f, Vec& ft) {
  const double dt = std::sqrt(std::numeric_limits<double>::epsilon()) * std::max(std::abs(t), 1.0);
  probe(t + dt, y, ft);
  ft = (ft - f) / dt;
  return dt;
}

// ---------------------------------------------------------------------------- stepping
Rosenbrock::Rosenbrock(OdeSystem& sys, const IntegratorSettings& settings, Counters& counters)
    : sys_(sys), set_(settings), cnt_(counters), tab_(RosenbrockTableau::by_name(settings.method)),
      ny_(sys.size()), nd_(sys.stiff_size()), m_(sys.second_order_size()),
      lu_(sys.stiff_size() - sys.second_order_size()) {
  for (auto& u : u_) u.resize(ny_);
  stage_y_.resize(ny_);
  stage_f_.resize(ny_);
  rhs_.resize(ny_);
  y1_.resize(ny_);
  err_.resize(ny_);
  W_.resize(nd_ - m_, nd_ - m_);
  int start = 0, size = 0;
  has_block_ = sys.diagonal_block(start, size) && size > 0 && start >= m_ && start + size <= nd_;
  if (has_block_) {
    bb_ = start - m_;
    nb_ = size;
  }
}

void Rosenbrock::factor(double hg) {
  const int m = m_, r = nd_ - m_;
  W_ = -J_.block(m, m, r, r);
  W_.diagonal().array() += 1.0 / hg;
  if (m > 0) W_.leftCols(m) -= hg * J_.block(m, 0, r, m);
  schur_ = false;
  if (has_block_) {  // is the block's part of W diagonal (it is for an exact Jacobian)?
    const auto Wbb = W_.block(bb_, bb_, nb_, nb_);
    schur_ = true;
    for (int j = 0; j < nb_ && schur_; ++j)
      for (int i = 0; i < nb_; ++i)
        if (i != j && Wbb(i, j) != 0.0) {
          schur_ = false;
          break;
        }
  }
  if (!schur_) {
    lu_.compute(W_);
    return;
  }
  // W = [W_aa W_ab; W_ba D] with a = [0, bb) and [bb + nb, r): S = W_aa - W_ab D^-1 W_ba
  const int a0 = bb_, a1 = r - bb_ - nb_, na = a0 + a1, b = bb_;
  Dinv_ = W_.diagonal().segment(b, nb_).cwiseInverse();
  Wab_.resize(na, nb_);
  Wab_.topRows(a0) = W_.block(0, b, a0, nb_);
  Wab_.bottomRows(a1) = W_.block(b + nb_, b, a1, nb_);
  WbaS_.resize(nb_, na);
  WbaS_.leftCols(a0).noalias() = Dinv_.asDiagonal() * W_.block(b, 0, nb_, a0);
  WbaS_.rightCols(a1).noalias() = Dinv_.asDiagonal() * W_.block(b, b + nb_, nb_, a1);
  S_.resize(na, na);
  S_.topLeftCorner(a0, a0) = W_.topLeftCorner(a0, a0);
  S_.topRightCorner(a0, a1) = W_.topRightCorner(a0, a1);
  S_.bottomLeftCorner(a1, a0) = W_.bottomLeftCorner(a1, a0);
  S_.bottomRightCorner(a1, a1) = W_.bottomRightCorner(a1, a1);
  S_.noalias() -= Wab_ * WbaS_;
  lu_.compute(S_);
}

void Rosenbrock::solve_reduced(const Vec& rhs, Eigen::Ref<Vec> x) {
  if (!schur_) {
    x = lu_.solve(rhs);
    return;
  }
  const int r = nd_ - m_, a0 = bb_, a1 = r - bb_ - nb_, b = bb_;
  xb_ = Dinv_.cwiseProduct(rhs.segment(b, nb_));
  ra_.resize(a0 + a1);
  ra_.head(a0) = rhs.head(a0);
  ra_.tail(a1) = rhs.tail(a1);
  ra_.noalias() -= Wab_ * xb_;
  xa_ = lu_.solve(ra_);
  x.head(a0) = xa_.head(a0);
  x.tail(a1) = xa_.tail(a1);
  x.segment(b, nb_) = xb_;
  x.segment(b, nb_).noalias() -= WbaS_ * xa_;
}

void Rosenbrock::start(double t, const Vec& y, double h0) {
  h_ = std::min(h0, set_.max_step);
  restart(t, y);
}

void Rosenbrock::restart(double t, const Vec& y) {
  t_ = t0_ = t;
  y_ = y;
  sys_.rhs_end(t, y_, f_);
  y0_ = y_;
  f0_ = f_;
  jac_valid_ = false;
}

void Rosenbrock::step(double t_stop) {
  const double eps = 1e-12 * std::max(1.0, std::abs(t_stop));
  bool rejected_before = false;
  for (;;) {
    if (set_.max_steps > 0 && cnt_.steps + cnt_.rejected > set_.max_steps) {  // the work bound
      char buf[160];
      std::snprintf(buf, sizeof buf, "more than %ld steps by t = %.6g s (the inputs make the run "
                    "too stiff)", set_.max_steps, t_);
      throw StepCollapse(buf);
    }
    h_ = std::min(h_, set_.max_step);
    const bool last = h_ >= t_stop - t_ - eps;
    const double h = last ? t_stop - t_ : h_;
    const int age_limit = tab_.w_method ? set_.jacobian_age : 1;
    if (!jac_valid_ || jac_age_ >= age_limit || (rejected_before && !jac_fresh_)) new_jacobian();
    if (!rejected_before) jac_at_start_ = jac_fresh_;
    // the stage matrix W = I / (h gamma) - J of the dynamic states. With the second-order
    // structure (J's first m rows are [0 I 0]: y_k' = y_{m+k}) the positions' stage values follow
    // from the others, u_1 = h gamma (r_1 + u_2[:m]), and u_2 solves the reduced system
    //   (I / (h gamma) - J_22 - h gamma J_21 E) u_2 = r_2 + h gamma J_21 r_1,  E u_2 = u_2[:m]
    // (Hairer & Wanner's rodas.f, the M1 > 0 option): an LU of size nd - m instead of nd.
    const double hg = h * tab_.gamma;
    const int m = m_, r = nd_ - m_;
    factor(hg);
    const int S = tab_.stages;
    for (int i = 0; i < S; ++i) {
      if (i == 0) {
        stage_f_ = f_;
      } else if (tab_.new_f[i]) {
        // stage_y = y + sum_j a_ij u_j (one pass over the components)
        double* sy = stage_y_.data();
        const double* yy = y_.data();
        for (int k = 0; k < ny_; ++k) sy[k] = yy[k];
        for (int j = 0; j < i; ++j) {
          const double a = tab_.a[i][j];
          if (a == 0.0) continue;
          const double* uj = u_[j].data();
          for (int k = 0; k < ny_; ++k) sy[k] += a * uj[k];
        }
        sys_.rhs(t_ + tab_.alpha_sum[i] * h, stage_y_, stage_f_);
      }
      {  // rhs = f_i + sum_j (c_ij / h) u_j + d_i h f_t
        double* rr = rhs_.data();
        const double* sf = stage_f_.data();
        for (int k = 0; k < ny_; ++k) rr[k] = sf[k];
        for (int j = 0; j < i; ++j) {
          const double cj = tab_.c[i][j] / h;
          if (cj == 0.0) continue;
          const double* uj = u_[j].data();
          for (int k = 0; k < ny_; ++k) rr[k] += cj * uj[k];
        }
        if (tab_.d[i] != 0.0) {
          const double dh = tab_.d[i] * h;
          const double* fp = ft_.data();
          for (int k = 0; k < ny_; ++k) rr[k] += dh * fp[k];
        }
      }
      if (m > 0) {
        rhs2_ = rhs_.segment(m, r);
        rhs2_.noalias() += hg * (J_.block(m, 0, r, m) * rhs_.head(m));
        solve_reduced(rhs2_, u_[i].segment(m, r));
        u_[i].head(m) = hg * (rhs_.head(m) + u_[i].segment(m, m));
      } else {
        rhs2_ = rhs_.head(nd_);
        solve_reduced(rhs2_, u_[i].head(nd_));
      }
      u_[i].tail(ny_ - nd_) =
          hg * (rhs_.tail(ny_ - nd_) + J_.bottomRows(ny_ - nd_) * u_[i].head(nd_));
    }
    y1_ = y_;
    err_.setZero();
    for (int i = 0; i < S; ++i) {
      if (tab_.m[i] != 0.0) y1_ += tab_.m[i] * u_[i];
      if (tab_.e[i] != 0.0) err_ += tab_.e[i] * u_[i];
    }
    double sum = 0.0;
    const int ne = set_.control_quadratures ? ny_ : nd_;
    for (int k = 0; k < ne; ++k) {
      const double sc = set_.atol + set_.rtol * std::max(std::abs(y_[k]), std::abs(y1_[k]));
      const double x = err_[k] / sc;
      sum += x * x;
    }
    double err = std::sqrt(sum / ne);
    if (!std::isfinite(err)) err = 1e10;
    if (err <= 1.0) {
      t0_ = t_;
      y0_.swap(y_);
      f0_.swap(f_);
      t_ = last ? t_stop : t_ + h;
      y_ = y1_;
      sys_.rhs_end(t_, y_, f_);
      ++cnt_.steps;
      ++jac_age_;
      jac_fresh_ = false;
      if (set_.eager_jacobian && !tab_.w_method) new_jacobian();
      double fac = err > 1e-10 ? 0.9 * std::pow(err, -tab_.error_exponent) : 5.0;
      fac = std::min(rejected_before ? 1.0 : 5.0, std::max(0.2, fac));
      h_ = h * fac;
      return;
    }
    ++cnt_.rejected;
    rejected_before = true;
    h_ = h * std::max(0.2, 0.9 * std::pow(err, -tab_.error_exponent));
    if (h_ < set_.min_step) {
      char buf[128];
      std::snprintf(buf, sizeof buf, "step size fell to %.2e s at t = %.6g s", h_, t_);
      throw StepCollapse(buf);
    }
  }
}

void Rosenbrock::new_jacobian() {
  sys_.jacobian(t_, y_, f_, J_);
  ++cnt_.jacobians;
  jac_valid_ = jac_fresh_ = true;
  jac_age_ = 0;
  if (!tab_.w_method) sys_.time_derivative(t_, y_, f_, ft_);  // RODAS4's d_i h f_t
}

void Rosenbrock::interpolate(double t, Vec& out) const {
  const double h = t_ - t0_;
  if (h <= 0.0) {
    out = y_;
    return;
  }
  const double th = (t - t0_) / h, th1 = th - 1.0;
  // y(th) = (1 - th) y0 + th y1 + th (th - 1) [(1 - 2 th)(y1 - y0) + (th - 1) h f0 + th h f1]
  out = (1.0 - th) * y0_ + th * y_ +
        (th * th1) * ((1.0 - 2.0 * th) * (y_ - y0_) + (th1 * h) * f0_ + (th * h) * f_);
}

}  // namespace bracing
