// The Python module bracing._native (nanobind): run(problem, progress) for a whole run with the
// GIL released, and the debug entry points the tests use (one right-hand side, its Jacobian, the
// plastic impact, the integrator alone on a linear test problem).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <cmath>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "closed_loop.hpp"
#include "closed_loop_ode.hpp"
#include "integrate.hpp"
#include "problem.hpp"
#include "rigid_body.hpp"
#include "simulate.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace bracing {
namespace {

[[noreturn]] void fail(const std::string& message) { throw std::invalid_argument(message); }

std::string shape_text(const std::vector<long>& shape) {
  std::ostringstream s;
  s << "(";
  for (std::size_t k = 0; k < shape.size(); ++k) s << (k ? ", " : "") << shape[k];
  s << (shape.size() == 1 ? ",)" : ")");
  return s.str();
}

nb::handle item(const nb::dict& d, const char* key) {
  if (!d.contains(key)) fail(std::string("problem.") + key + ": missing");
  return d[key];
}

//! A C-contiguous array of the given shape (-1: any size); a one-line error otherwise.
template <class T>
nb::ndarray<const T, nb::c_contig, nb::device::cpu> array(const nb::dict& d, const char* key,
                                                           const std::vector<long>& shape) {
  using Arr = nb::ndarray<const T, nb::c_contig, nb::device::cpu>;
  Arr out;
  if (!nb::try_cast<Arr>(item(d, key), out, true))
    fail(std::string("problem.") + key + ": need a numeric array");
  bool ok = out.ndim() == shape.size();
  std::vector<long> got;
  for (std::size_t k = 0; k < out.ndim(); ++k) got.push_back(static_cast<long>(out.shape(k)));
  for (std::size_t k = 0; ok && k < shape.size(); ++k)
    ok = shape[k] < 0 || static_cast<long>(out.shape(k)) == shape[k];
  if (!ok)
    fail(std::string("problem.") + key + ": shape " + shape_text(got) + ", expected " +
         shape_text(shape));
  return out;
}

Vec vec(const nb::dict& d, const char* key, long size) {
  auto a = array<double>(d, key, {size});
  return Eigen::Map<const Vec>(a.data(), static_cast<Eigen::Index>(a.shape(0)));
}

//! A float vector of any length (the length that others are checked against).
Vec vec(const nb::dict& d, const char* key) { return vec(d, key, -1); }

Vec3 vec3(const nb::dict& d, const char* key) { return vec(d, key, 3); }

Mat3 mat3(const nb::dict& d, const char* key) {
  auto a = array<double>(d, key, {3, 3});
  return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(a.data());
}

double number(const nb::dict& d, const char* key) {
  double out;
  if (!nb::try_cast<double>(item(d, key), out, true) || std::isnan(out))
    fail(std::string("problem.") + key + ": need a number");
  return out;
}

long integer(const nb::dict& d, const char* key) {
  long out;
  if (!nb::try_cast<long>(item(d, key), out, true))
    fail(std::string("problem.") + key + ": need an integer");
  return out;
}

bool flag(const nb::dict& d, const char* key) {
  const int truth = PyObject_IsTrue(item(d, key).ptr());
  if (truth < 0) {
    PyErr_Clear();
    fail(std::string("problem.") + key + ": need a boolean");
  }
  return truth != 0;
}

std::vector<char> flags(const nb::dict& d, const char* key, long size) {
  auto a = array<bool>(d, key, {size});
  return std::vector<char>(a.data(), a.data() + a.shape(0));
}

std::vector<int> ints(const nb::dict& d, const char* key, long size) {
  auto a = array<int64_t>(d, key, {size});
  return std::vector<int>(a.data(), a.data() + a.shape(0));
}

std::unique_ptr<Problem> parse(const nb::dict& d) {
  auto pb = std::make_unique<Problem>();
  nb::str text;
  if (!nb::try_cast<nb::str>(item(d, "model"), text))
    fail("problem.model: need Pinocchio's text archive (a str)");
  pb->model = text.c_str();
  pb->n = static_cast<int>(integer(d, "n"));
  const long n = pb->n;
  if (n < 1) fail("problem.n: need at least one joint");
  auto fids = array<int64_t>(d, "brace_fids", {-1});
  const long p = static_cast<long>(fids.shape(0));
  pb->p = static_cast<int>(p);
  pb->brace_fids.assign(fids.data(), fids.data() + p);
  pb->joint_q_index = ints(d, "joint_q_index", n);
  pb->joint_unbounded = flags(d, "joint_unbounded", n);
  pb->hand_fid = static_cast<int>(integer(d, "hand_fid"));
  pb->payload_fid = static_cast<int>(integer(d, "payload_fid"));
  pb->payload_schedule_t_s = vec(d, "payload_schedule_t_s");
  pb->payload_schedule_kg = vec(d, "payload_schedule_kg", static_cast<long>(pb->payload_schedule_t_s.size()));
  pb->D = vec(d, "D", n);
  pb->Km = vec(d, "Km", n);
  pb->R = vec(d, "R", n);
  pb->L = vec(d, "L", n);
  pb->Kv = vec(d, "Kv", n);
  auto normals = array<double>(d, "normals", {p, 3});
  pb->normals.resize(p);
  for (long k = 0; k < p; ++k)
    pb->normals[k] = Eigen::Map<const Vec3>(normals.data() + 3 * k);
  pb->offsets = vec(d, "offsets", p);
  pb->friction_K = vec(d, "friction_K", p);
  pb->slip_width_mps = number(d, "slip_width_mps");
  pb->baumgarte_alpha = number(d, "baumgarte_alpha");
  pb->baumgarte_beta = number(d, "baumgarte_beta");
  pb->painleve_ratio = number(d, "painleve_ratio");
  pb->circle_center_m = vec3(d, "circle_center_m");
  pb->circle_u_m = vec3(d, "circle_u_m");
  pb->circle_v_m = vec3(d, "circle_v_m");
  pb->circle_omega = number(d, "circle_omega");
  pb->hand_Kp = mat3(d, "hand_Kp");
  pb->hand_Kd = mat3(d, "hand_Kd");
  auto bkp = array<double>(d, "brace_Kp", {p, 3, 3});
  auto bkd = array<double>(d, "brace_Kd", {p, 3, 3});
  auto btg = array<double>(d, "brace_target_m", {p, 3});
  using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
  for (long k = 0; k < p; ++k) {
    pb->brace_Kp.push_back(Eigen::Map<const RowMat3>(bkp.data() + 9 * k));
    pb->brace_Kd.push_back(Eigen::Map<const RowMat3>(bkd.data() + 9 * k));
    pb->brace_target_m.push_back(Eigen::Map<const Vec3>(btg.data() + 3 * k));
  }
  pb->fn_desired_N = vec(d, "fn_desired_N", p);
  pb->weighted_inverse = flag(d, "weighted_inverse");
  pb->braced = flag(d, "braced");
  pb->free_gravity_compensation = flag(d, "free_gravity_compensation");
  pb->saturate = flag(d, "saturate");
  pb->effort_limit_Nm = vec(d, "effort_limit_Nm", n);
  pb->voltage_limit_V = vec(d, "voltage_limit_V", n);
  pb->current_loop_gain_V_per_A = vec(d, "current_loop_gain_V_per_A", n);
  pb->lift_off_continue = flag(d, "lift_off_continue");
  pb->lift_off_gap_m = number(d, "lift_off_gap_m");
  pb->estimator = flag(d, "estimator");
  pb->observer_gain_per_s = number(d, "observer_gain_per_s");
  pb->estimate_time_constant_s = number(d, "estimate_time_constant_s");
  pb->estimate_initial_kg = number(d, "estimate_initial_kg");
  pb->estimate_max_kg = number(d, "estimate_max_kg");
  pb->online = flags(d, "online", p);
  pb->placement_payload_kg = vec(d, "placement_payload_kg");
  const long m = static_cast<long>(pb->placement_payload_kg.size());
  auto ptg = array<double>(d, "placement_target_m", {p, m, 3});
  pb->placement_target_m.assign(p, std::vector<Vec3>(m));
  for (long k = 0; k < p; ++k)
    for (long j = 0; j < m; ++j)
      pb->placement_target_m[k][j] = Eigen::Map<const Vec3>(ptg.data() + 3 * (k * m + j));
  pb->placement_time_constant_s = number(d, "placement_time_constant_s");
  pb->placement_speed_mps = number(d, "placement_speed_mps");
  pb->rtol = number(d, "rtol");
  pb->atol = number(d, "atol");
  pb->max_step_s = number(d, "max_step_s");
  pb->t_out = vec(d, "t_out");
  pb->theta0 = vec(d, "theta0", n);
  pb->finish();
  return pb;
}

template <class T>
nb::object numpy(std::vector<T>&& data, std::vector<size_t> shape) {
  auto* heap = new std::vector<T>(std::move(data));
  if (heap->empty()) heap->reserve(1);
  nb::capsule owner(heap, [](void* ptr) noexcept { delete static_cast<std::vector<T>*>(ptr); });
  return nb::cast(nb::ndarray<nb::numpy, T>(heap->data(), shape.size(), shape.data(), owner));
}

nb::object numpy(const Vec& v) {
  return numpy(std::vector<double>(v.data(), v.data() + v.size()), {static_cast<size_t>(v.size())});
}

nb::object numpy(const Mat& M) {
  std::vector<double> data(static_cast<std::size_t>(M.size()));
  Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      data.data(), M.rows(), M.cols()) = M;
  return numpy(std::move(data), {static_cast<size_t>(M.rows()), static_cast<size_t>(M.cols())});
}

std::vector<double> head_rows(std::vector<double>& v, std::size_t rows, std::size_t cols) {
  v.resize(rows * cols);
  return std::move(v);
}

IntegratorSettings settings_from(const Problem& pb, const nb::dict& options) {
  IntegratorSettings s = settings_for(pb);
  if (options.contains("method")) s.method = nb::cast<std::string>(options["method"]);
  if (options.contains("jacobian_age")) s.jacobian_age = nb::cast<int>(options["jacobian_age"]);
  if (options.contains("rtol")) s.rtol = nb::cast<double>(options["rtol"]);
  if (options.contains("atol")) s.atol = nb::cast<double>(options["atol"]);
  if (options.contains("control_quadratures"))
    s.control_quadratures = nb::cast<bool>(options["control_quadratures"]);
  if (options.contains("interpolate_outputs"))
    s.interpolate_outputs = nb::cast<bool>(options["interpolate_outputs"]);
  if (s.jacobian_age < 1) fail("options.jacobian_age: must be >= 1");
  RosenbrockTableau::by_name(s.method);  // checks the name
  return s;
}

nb::dict run(const nb::dict& problem, nb::object progress, const nb::dict& options) {
  std::unique_ptr<Problem> pb = parse(problem);
  const IntegratorSettings settings = settings_from(*pb, options);
  std::function<void(double)> cb;
  if (!progress.is_none())
    cb = [&progress](double t) {
      nb::gil_scoped_acquire acquire;
      progress(t);
    };
  std::unique_ptr<RunResult> res;
  double wall = 0.0;
  {
    nb::gil_scoped_release release;
    const auto t0 = std::chrono::steady_clock::now();
    res = std::make_unique<RunResult>(simulate(*pb, settings, cb));
    wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  Recorder& r = res->rec;
  const std::size_t N = static_cast<std::size_t>(r.reached) + 1;
  const std::size_t n = static_cast<std::size_t>(pb->n), p = static_cast<std::size_t>(pb->p);
  nb::dict out;
  out["t"] = numpy(std::vector<double>(pb->t_out.data(), pb->t_out.data() + N), {N});
  out["theta"] = numpy(head_rows(r.theta, N, n), {N, n});
  out["dtheta"] = numpy(head_rows(r.dtheta, N, n), {N, n});
  out["i"] = numpy(head_rows(r.cur, N, n), {N, n});
  out["v"] = numpy(head_rows(r.v, N, n), {N, n});
  out["fn"] = numpy(head_rows(r.fn, N, r.nfn), {N, static_cast<size_t>(r.nfn)});
  out["hand"] = numpy(head_rows(r.hand, N, 3), {N, 3});
  out["hand_d"] = numpy(head_rows(r.hand_d, N, 3), {N, 3});
  out["brace"] = numpy(head_rows(r.brace, N, 3 * p), {N, p, 3});
  out["constraint"] = numpy(head_rows(r.constraint, N, p), {N, p});
  out["energy_in"] = numpy(head_rows(r.energy_in, N, n), {N, n});
  out["losses"] = numpy(head_rows(r.losses, N, 4), {N, 4});
  out["payload_kg"] = numpy(head_rows(r.payload, N, 1), {N});
  out["payload_est_kg"] = numpy(head_rows(r.payload_est, N, 1), {N});
  out["brace_target"] = numpy(head_rows(r.brace_target, N, 3 * p), {N, p, 3});
  nb::list events;
  for (const ContactEvent& e : res->events) {
    nb::dict ev;
    ev["t_s"] = e.t;
    ev["type"] = e.type;
    ev["brace"] = e.brace;
    events.append(ev);
  }
  out["events"] = events;
  out["stop_reason"] = res->stop_reason.empty() ? nb::none() : nb::cast(res->stop_reason);
  out["stop_message"] = res->stop_message;
  out["steps"] = res->counters.steps;
  out["rejected"] = res->counters.rejected;
  out["evaluations"] = res->evaluations;
  out["jacobians"] = res->counters.jacobians;
  out["wall_time_s"] = wall;
  return out;
}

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
  std::unique_ptr<ClosedLoop> sys;
  Vec y;
  double t;
};

Probe probe(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
            const std::vector<int>& contact, const std::vector<int>& control) {
  Probe pr;
  pr.pb = parse(problem);
  pr.sys = std::make_unique<ClosedLoop>(*pr.pb);
  if (y.ndim() != 1 || static_cast<int>(y.shape(0)) != pr.sys->ny)
    fail("y: need a vector of the state size " + std::to_string(pr.sys->ny));
  pr.y = Eigen::Map<const Vec>(y.data(), pr.sys->ny);
  const std::vector<int> c = sorted_set(contact, pr.pb->p, "contact");
  const std::vector<int> k = sorted_set(control, pr.pb->p, "control");
  for (const int j : c)
    if (std::find(k.begin(), k.end(), j) == k.end()) fail("contact: must lie within control");
  pr.sys->set_sets(c, k);
  pr.sys->interval = pr.pb->schedule_interval(t);
  pr.t = t;
  return pr;
}

nb::dict rhs(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
             const std::vector<int>& contact, const std::vector<int>& control) {
  Probe pr = probe(problem, t, y, contact, control);
  Vec f;
  Aux aux;
  pr.sys->eval(t, pr.y, f, &aux, false);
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
  out["nd"] = pr.sys->nd;
  return out;
}

nb::dict jacobian(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
                  const std::vector<int>& contact, const std::vector<int>& control) {
  Probe pr = probe(problem, t, y, contact, control);
  ClosedLoopOde ode(*pr.sys);
  Vec f;
  pr.sys->eval(t, pr.y, f, nullptr, false);
  Mat J, current;
  ode.jacobian(t, pr.y, f, J);  // no step end cached: every column by finite differences
  pr.sys->eval(t, pr.y, f, nullptr, false);
  pr.sys->current_columns(pr.y, current);
  nb::dict out;
  out["fd"] = numpy(J);
  out["current"] = numpy(current);
  return out;
}

nb::object impact(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
                  const std::vector<int>& set) {
  Probe pr = probe(problem, t, y, set, set);
  return numpy(pr.sys->impact(t, pr.y, pr.sys->contact));
}

//! The rigid-body terms at (q, v) (RigidBody::compute with gravity and the payload point).
nb::dict body_terms(const nb::dict& problem, nb::ndarray<const double, nb::c_contig> q,
                    nb::ndarray<const double, nb::c_contig> v) {
  std::unique_ptr<Problem> pb = parse(problem);
  RigidBody body(pb->model, pb->hand_fid, pb->payload_fid, pb->brace_fids);
  if (q.ndim() != 1 || static_cast<int>(q.shape(0)) != body.nq() || v.ndim() != 1 ||
      static_cast<int>(v.shape(0)) != body.nv())
    fail("body_terms: q (nq,), v (nv,)");
  BodyTerms bt;
  body.compute(Eigen::Map<const Vec>(q.data(), body.nq()), Eigen::Map<const Vec>(v.data(), body.nv()),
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

//! Seconds per call of (a) the whole right-hand side at a new configuration, (b) its Pinocchio
//! part alone, (c) the right-hand side at the configuration of the call before (a theta_dot probe
//! of the Jacobian), (d) at the same q and theta_dot (the f_t probe), at one state (the
//! benchmark's split of an evaluation).
nb::dict rhs_timing(const nb::dict& problem, double t, nb::ndarray<const double, nb::c_contig> y,
                    const std::vector<int>& contact, const std::vector<int>& control, int count) {
  Probe pr = probe(problem, t, y, contact, control);
  Vec f;
  Vec y2 = pr.y;
  const int n = pr.pb->n;
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  for (int k = 0; k < count; ++k) {
    y2[0] = pr.y[0] + 1e-9 * (k & 1);  // a new configuration each call
    pr.sys->eval(t, y2, f, nullptr, false);
  }
  const auto t1 = clock::now();
  BodyTerms bt;
  const Vec dth = pr.y.segment(n, n);
  Vec q;
  for (int k = 0; k < count; ++k) {
    y2[0] = pr.y[0] + 1e-9 * (k & 1);
    pr.sys->q_into(y2.head(n), q);
    pr.sys->body.compute(q, dth, false, false, bt);
  }
  const auto t2 = clock::now();
  y2 = pr.y;
  for (int k = 0; k < count; ++k) {
    y2[n] = pr.y[n] + 1e-9 * (k & 1);  // a new theta_dot each call
    pr.sys->eval(t, y2, f, nullptr, false);
  }
  const auto t3 = clock::now();
  y2 = pr.y;
  for (int k = 0; k < count; ++k) pr.sys->eval(t + 1e-9 * (k & 1), y2, f, nullptr, false);
  const auto t4 = clock::now();
  auto per = [count](clock::time_point a, clock::time_point b) {
    return std::chrono::duration<double>(b - a).count() / count;
  };
  nb::dict out;
  out["rhs_s"] = per(t0, t1);
  out["pinocchio_s"] = per(t1, t2);
  out["same_q_s"] = per(t2, t3);
  out["same_qv_s"] = per(t3, t4);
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
                  nb::ndarray<const double, nb::c_contig> y0, nb::ndarray<const double, nb::c_contig> t_out,
                  const std::string& method, const std::string& jac, double jac_scale, double rtol,
                  double atol, double max_step, int jacobian_age) {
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
  while (integ.t() < T - 1e-12 * std::max(1.0, T)) {
    integ.step(T);
    while (next < N && t_out.data()[next] <= integ.t() + 1e-12) {
      integ.interpolate(t_out.data()[next], ys);
      samples.row(next++) = ys.transpose();
    }
  }
  nb::dict out;
  out["y"] = numpy(samples);
  out["steps"] = cnt.steps;
  out["rejected"] = cnt.rejected;
  out["jacobians"] = cnt.jacobians;
  out["evaluations"] = ode.evaluations;
  return out;
}

}  // namespace
}  // namespace bracing

NB_MODULE(_native, m) {
  m.doc() = "The native core of bracing (C++17 on Pinocchio's C++ API); see docs/native.md.";
  m.attr("pinocchio_version") = BRACING_PINOCCHIO_VERSION;
  m.def("run", &bracing::run, "problem"_a, "progress"_a = nb::none(), "options"_a = nb::dict(),
        "Run a Problem.to_native() dict; returns the Samples fields as a dict.");
  m.def("rhs", &bracing::rhs, "problem"_a, "t"_a, "y"_a, "contact"_a, "control"_a,
        "One right-hand-side evaluation (no stop checks) with its by-products.");
  m.def("jacobian", &bracing::jacobian, "problem"_a, "t"_a, "y"_a, "contact"_a, "control"_a,
        "The finite-difference Jacobian (ny, nd) and the analytic current columns (ny, n).");
  m.def("impact", &bracing::impact, "problem"_a, "t"_a, "y"_a, "contact"_a,
        "The plastic impact over the contact set: the state with theta_dot replaced.");
  m.def("body_terms", &bracing::body_terms, "problem"_a, "q"_a, "v"_a,
        "The rigid-body terms of the native core at (q, v): M, nle, g and the point terms.");
  m.def("rhs_timing", &bracing::rhs_timing, "problem"_a, "t"_a, "y"_a, "contact"_a,
        "control"_a, "count"_a, "Seconds per right-hand side and per Pinocchio part.");
  m.def("ode_test", &bracing::ode_test, "A"_a, "u"_a, "w"_a, "y0"_a, "t_out"_a, "method"_a,
        "jac"_a, "jac_scale"_a, "rtol"_a, "atol"_a, "max_step"_a, "jacobian_age"_a,
        "The integrator alone on y' = A y + u cos(w t), q' = |y|^2.");
}
