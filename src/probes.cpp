// The debug entry points of the native core, the submodule bracing._native.probes (the Python
// side is bracing/engines/probes.py): one right-hand side of the closed loop with its
// by-products, its Jacobian (exact and by finite differences), the plastic impact, the rigid-body
// terms and their derivatives, and the integrator alone on a linear test ODE. The tests (tests/test_native*.py) and tools/memcheck_native.py use them;
// a run is module.cpp's run().
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "binding.hpp"
#include "closed_loop.hpp"
#include "closed_loop_ode.hpp"
#include "derivatives.hpp"
#include "integrate.hpp"
#include "placement.hpp"
#include "rigid_body.hpp"
#include "sensors.hpp"

namespace bracing {
namespace {

std::vector<int> sorted_set(const std::vector<int>& s, int p, const char* name) {
  std::vector<int> out = s;
  std::sort(out.begin(), out.end());
  for (std::size_t k = 0; k < out.size(); ++k)
    if (out[k] < 0 || out[k] >= p || (k > 0 && out[k] == out[k - 1]))
      fail(std::string(name) + ": brace indices must be distinct and in [0, p)");
  return out;
}

struct Probe {
  std::unique_ptr<Problem> pb;
  std::unique_ptr<ClosedLoop> loop;
  Vec y;
  double t;
};

Probe probe(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
            const std::vector<int>& contact, const std::vector<int>& control) {
  Probe pr;
  pr.pb = parse_problem(problem);
  pr.loop = std::make_unique<ClosedLoop>(*pr.pb);
  if (y.ndim() != 1 || static_cast<int>(y.shape(0)) != pr.loop->ny)
    fail("y: need a vector of the state size " + std::to_string(pr.loop->ny));
  pr.y = Eigen::Map<const Vec>(y.data(), pr.loop->ny);
  const std::vector<int> c = sorted_set(contact, pr.pb->p, "contact");
  const std::vector<int> k = sorted_set(control, pr.pb->p, "control");
  for (const int j : c)
    if (std::find(k.begin(), k.end(), j) == k.end()) fail("contact: must lie within control");
  pr.loop->set_sets(c, k);
  pr.loop->interval = pr.pb->schedule_interval(t);
  pr.t = t;
  return pr;
}

nb::dict rhs(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
             const std::vector<int>& contact, const std::vector<int>& control) {
  Probe pr = probe(problem, t, y, contact, control);
  Vec f;
  Aux aux;
  pr.loop->eval(t, pr.y, f, &aux, false);
  nb::dict out;
  out["f"] = numpy(f);
  out["fn"] = numpy(aux.fn);
  out["v"] = numpy(aux.v);
  out["gap"] = numpy(aux.gap);
  out["a_min"] = aux.a_min;
  out["r_min"] = aux.r_min;
  out["m_plant"] = aux.m_plant;
  out["m_hat"] = aux.m_hat;
  out["hand"] = numpy(Vec(aux.hand));
  out["hand_d"] = numpy(Vec(aux.hand_d));
  out["nd"] = pr.loop->nd;
  return out;
}

nb::dict jacobian(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
                  const std::vector<int>& contact, const std::vector<int>& control) {
  Probe pr = probe(problem, t, y, contact, control);
  ClosedLoopOde ode(*pr.loop);
  Vec f;
  pr.loop->eval(t, pr.y, f, nullptr, false);
  Mat J, current;
  ode.jacobian(t, pr.y, f, J);  // no step end cached: every column by finite differences
  pr.loop->eval(t, pr.y, f, nullptr, false);
  pr.loop->current_columns(pr.y, current);
  nb::dict out;
  out["fd"] = numpy(J);
  out["current"] = numpy(current);
  return out;
}

//! The exact Jacobian (ClosedLoop::linearize) at (t, y): J (ny, nd), f_t (ny,), the outputs'
//! dz/dy_d and dz/dt, with f and z = (v, f_n of the contact set) of the same evaluation.
nb::dict linearize(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
                   const std::vector<int>& contact, const std::vector<int>& control) {
  Probe pr = probe(problem, t, y, contact, control);
  Vec f, ft, dzdt, z;
  Mat J, Gz;
  pr.loop->eval(t, pr.y, f, nullptr, false);
  pr.loop->linearize(t, pr.y, J, ft, &Gz, &dzdt);
  pr.loop->outputs(z);
  nb::dict out;
  out["J"] = numpy(J);
  out["ft"] = numpy(ft);
  out["Gz"] = numpy(Gz);
  out["dzdt"] = numpy(dzdt);
  out["f"] = numpy(f);
  out["z"] = numpy(z);
  out["linearizable"] = pr.loop->linearizable();
  return out;
}

//! The rigid-body derivatives of derivatives.hpp at Pinocchio's q, qd and the joint accelerations
//! a, with a point mass [kg] at the payload frame: RNEA's d tau/dq, d tau/dqd (gravity on),
//! d(M a)/dq, dg/dq, the payload-0 arm's C_0^T qd and its derivatives, and for the hand, the payload
//! point and each brace point d(J qd)/dq, d(J a)/dq, d a0/dq and d(J^T F)/dq for F = (1, 2, 3).
nb::dict derivative_terms(const nb::dict& problem, nb::ndarray<const double, nb::c_contig> q,
                          nb::ndarray<const double, nb::c_contig> v,
                          nb::ndarray<const double, nb::c_contig> a, double mass) {
  std::unique_ptr<Problem> pb = parse_problem(problem);
  RigidBody body(pb->model, pb->hand_fid, pb->payload_fid, pb->brace_fids);
  const int n = body.nv();
  if (q.ndim() != 1 || static_cast<int>(q.shape(0)) != body.nq() || v.ndim() != 1 ||
      static_cast<int>(v.shape(0)) != n || a.ndim() != 1 || static_cast<int>(a.shape(0)) != n)
    fail("derivative_terms: q (nq,), v (nv,), a (nv,)");
  const Vec qv = Eigen::Map<const Vec>(q.data(), body.nq());
  const Vec vv = Eigen::Map<const Vec>(v.data(), n);
  const Vec av = Eigen::Map<const Vec>(a.data(), n);
  BodyTerms bt;
  body.compute(qv, vv, true, false, bt, true);
  const ChainState& ch = body.chain();
  InertiaTree tree, tree0;
  tree.build(ch, PointMass{mass, bt.payload.joint, bt.payload.r});
  tree0.build(ch, PointMass{});
  PassScratch sc;
  Mat dq = Mat::Zero(n, n), dv = Mat::Zero(n, n), mq = Mat::Zero(n, n), gq = Mat::Zero(n, n);
  rnea_derivatives(ch, tree, &av, 1.0, dq, dv, sc);
  static_derivative(ch, tree, &av, false, 1.0, mq, sc);
  static_derivative(ch, tree, nullptr, true, 1.0, gq, sc);
  Mat cq = Mat::Zero(n, n), cv = Mat::Zero(n, n);
  Vec cT;
  coriolis_t_derivatives(ch, tree0, cT, 1.0, cq, cv, sc);
  nb::dict out;
  out["dtau_dq"] = numpy(dq);
  out["dtau_dv"] = numpy(dv);
  out["dMa_dq"] = numpy(mq);
  out["dg_dq"] = numpy(gq);
  out["CTv"] = numpy(cT);
  out["CTv_dq"] = numpy(cq);
  out["CTv_dv"] = numpy(cv);
  auto point = [&](const PointTerms& pt) {
    PointPath pp;
    point_path(ch, pt.joint, pt.r, pp);
    Mat3X jv, ja, d0;
    jx_dq(ch, pp, vv, jv);
    jx_dq(ch, pp, av, ja);
    drift_dq(ch, pp, vv, d0);
    Mat G = Mat::Zero(n, n);
    jtf_dq(ch, pp, Vec3(1.0, 2.0, 3.0), 1.0, G);
    nb::dict d;
    d["Jv_dq"] = numpy(Mat(jv));
    d["Ja_dq"] = numpy(Mat(ja));
    d["a0_dq"] = numpy(Mat(d0));
    d["JtF_dq"] = numpy(G);
    return d;
  };
  out["hand"] = point(bt.hand);
  out["payload"] = point(bt.payload);
  nb::list braces;
  for (const PointTerms& pt : bt.brace) braces.append(point(pt));
  out["brace"] = braces;
  return out;
}

nb::object impact(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
                  const std::vector<int>& set) {
  Probe pr = probe(problem, t, y, set, set);
  return numpy(pr.loop->impact(t, pr.y, pr.loop->contact));
}

//! The rigid-body terms at (q, v) (RigidBody::compute with gravity and the payload point).
nb::dict body_terms(const nb::dict& problem, nb::ndarray<const double, nb::c_contig> q,
                    nb::ndarray<const double, nb::c_contig> v) {
  std::unique_ptr<Problem> pb = parse_problem(problem);
  RigidBody body(pb->model, pb->hand_fid, pb->payload_fid, pb->brace_fids);
  if (q.ndim() != 1 || static_cast<int>(q.shape(0)) != body.nq() || v.ndim() != 1 ||
      static_cast<int>(v.shape(0)) != body.nv())
    fail("body_terms: q (nq,), v (nv,)");
  BodyTerms bt;
  body.compute(Eigen::Map<const Vec>(q.data(), body.nq()),
               Eigen::Map<const Vec>(v.data(), body.nv()),
               true, false, bt, true);
  auto point = [](const PointTerms& pt) {
    nb::dict d;
    d["r"] = numpy(Vec(pt.r));
    d["J"] = numpy(Mat(pt.J));
    d["a0"] = numpy(Vec(pt.a0));
    return d;
  };
  nb::dict out;
  out["M"] = numpy(bt.M0);
  out["nle"] = numpy(bt.nle0);
  out["g"] = numpy(bt.g0);
  out["hand"] = point(bt.hand);
  out["payload"] = point(bt.payload);
  nb::list braces;
  for (const PointTerms& pt : bt.brace) braces.append(point(pt));
  out["brace"] = braces;
  return out;
}

//! y' = A y + u cos(w t) (stiff part), plus one explicit quadrature q' = |y|^2.
class LinearOde : public OdeSystem {
 public:
  Mat A, Japprox;
  Vec u;
  double w = 0.0;
  std::string jac;
  long evaluations = 0;
  int size() const override { return static_cast<int>(A.rows()) + 1; }
  int stiff_size() const override { return static_cast<int>(A.rows()); }
  void rhs(double t, const Vec& y, Vec& f) override {
    ++evaluations;
    const int m = stiff_size();
    f.resize(m + 1);
    f.head(m) = A * y.head(m) + u * std::cos(w * t);
    f[m] = y.head(m).squaredNorm();
  }
  int jacobian(double t, const Vec& y, const Vec& f, Mat& J) override {
    if (jac == "fd") return OdeSystem::jacobian(t, y, f, J);
    const int m = stiff_size();
    J.resize(m + 1, m);
    J.topRows(m) = Japprox;
    J.row(m) = jac == "zero" ? Vec(Vec::Zero(m)).transpose()
                             : Vec(2.0 * y.head(m)).transpose();  // d|y|^2/dy
    return 0;
  }
};

nb::dict ode_test(nb::ndarray<const double, nb::c_contig> A,
                  nb::ndarray<const double, nb::c_contig> u, double w,
                  nb::ndarray<const double, nb::c_contig> y0,
                  nb::ndarray<const double, nb::c_contig> t_out,
                  const std::string& method, const std::string& jac, double jac_scale, double rtol,
                  double atol, double max_step, int jacobian_age, bool control_quadratures) {
  const long m = static_cast<long>(y0.shape(0));
  if (A.ndim() != 2 || static_cast<long>(A.shape(0)) != m || static_cast<long>(A.shape(1)) != m ||
      static_cast<long>(u.shape(0)) != m)
    fail("ode_test: A (m, m), u (m,), y0 (m,)");
  LinearOde ode;
  ode.A = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      A.data(), m, m);
  ode.u = Eigen::Map<const Vec>(u.data(), m);
  ode.w = w;
  ode.jac = jac;
  if (jac == "exact") ode.Japprox = ode.A;
  else if (jac == "scaled") ode.Japprox = jac_scale * ode.A;
  else if (jac == "zero") ode.Japprox = Mat::Zero(m, m);
  else if (jac != "fd") fail("ode_test: jac is exact, scaled, zero or fd");
  IntegratorSettings s;
  s.rtol = rtol;
  s.atol = atol;
  s.max_step = max_step;
  s.method = method;
  s.jacobian_age = jacobian_age;
  s.control_quadratures = control_quadratures;
  Counters cnt;
  Rosenbrock integ(ode, s, cnt);
  Vec y = Vec::Zero(m + 1);
  y.head(m) = Eigen::Map<const Vec>(y0.data(), m);
  const long N = static_cast<long>(t_out.shape(0));
  Mat samples(N, m + 1);
  samples.row(0) = y.transpose();
  integ.start(t_out.data()[0], y, max_step);
  const double T = t_out.data()[N - 1];
  long next = 1;
  Vec ys;
  std::vector<double> times;  // the accepted steps' end times (the step-size controller's record)
  while (integ.t() < T - 1e-12 * std::max(1.0, T)) {
    integ.step(T);
    times.push_back(integ.t());
    while (next < N && t_out.data()[next] <= integ.t() + 1e-12) {
      integ.interpolate(t_out.data()[next], ys);
      samples.row(next++) = ys.transpose();
    }
  }
  nb::dict out;
  out["y"] = numpy(samples);
  const size_t n_steps = times.size();
  out["step_times"] = numpy(std::move(times), {n_steps});
  out["steps"] = cnt.steps;
  out["rejected"] = cnt.rejected;
  out["jacobians"] = cnt.jacobians;
  out["evaluations"] = ode.evaluations;
  return out;
}

//! The sensor noise n_c(t) (src/sensors.hpp) of channels 0..count-1 at the times ``t`` (T, count).
nb::object sensor_noise(int seed, int count, double dt_s, nb::ndarray<const double, nb::c_contig> t) {
  if (count < 1 || !(dt_s > 0.0)) fail("sensor_noise: need count >= 1 and dt_s > 0");
  SensorNoise noise(seed, count, dt_s);
  const std::size_t T = t.shape(0);
  Mat out(T, count);
  Vec row;
  for (std::size_t k = 0; k < T; ++k) {
    noise.at(t.data()[k], row);
    out.row(static_cast<Eigen::Index>(k)) = row.transpose();
  }
  return numpy(out);
}

//! The seek's search step (src/placement.hpp parabola_step).
double seek_step(const std::vector<double>& offsets, const std::vector<double>& costs) {
  if (offsets.size() != costs.size() || offsets.empty())
    fail("seek_step: need as many costs as offsets (at least one)");
  return parabola_step(offsets, costs);
}

}  // namespace

void add_probes(nb::module_& m) {
  using namespace nb::literals;
  m.def("rhs", &rhs, "problem"_a, "t"_a, "y"_a, "contact"_a, "control"_a,
        "One right-hand-side evaluation (no stop checks) with its by-products.");
  m.def("jacobian", &jacobian, "problem"_a, "t"_a, "y"_a, "contact"_a, "control"_a,
        "The finite-difference Jacobian (ny, nd) and the analytic current columns (ny, n).");
  m.def("linearize", &linearize, "problem"_a, "t"_a, "y"_a, "contact"_a, "control"_a,
        "The exact Jacobian, f_t and the outputs' derivatives at (t, y).");
  m.def("derivative_terms", &derivative_terms, "problem"_a, "q"_a, "v"_a, "a"_a, "mass"_a,
        "The rigid-body derivatives of derivatives.hpp at (q, v, a) with a payload mass [kg].");
  m.def("impact", &impact, "problem"_a, "t"_a, "y"_a, "contact"_a,
        "The plastic impact over the contact set: the state with theta_dot replaced.");
  m.def("body_terms", &body_terms, "problem"_a, "q"_a, "v"_a,
        "The rigid-body terms of the native core at (q, v): M, nle, g and the point terms.");
  m.def("ode_test", &ode_test, "A"_a, "u"_a, "w"_a, "y0"_a, "t_out"_a, "method"_a, "jac"_a,
        "jac_scale"_a, "rtol"_a, "atol"_a, "max_step"_a, "jacobian_age"_a,
        "control_quadratures"_a, "The integrator alone on y' = A y + u cos(w t), q' = |y|^2.");
  m.def("sensor_noise", &sensor_noise, "seed"_a, "count"_a, "dt_s"_a, "t"_a,
        "The seeded sensor noise n_c(t), (len(t), count).");
  m.def("seek_step", &seek_step, "offsets"_a, "costs"_a,
        "The seek's search step from candidate offsets [m] and costs [J].");
}

}  // namespace bracing
