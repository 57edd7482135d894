// The Python module bracing._native (nanobind; the Python side is bracing/engines/native.py):
// run(problem, progress, options) solves a whole Problem with the GIL released. The Problem
// comes in as Problem.to_native()'s dict and is read by one table, kFields: a row per field of
// bracing.problem.Problem (its name, its shape rule, the member of the C++ Problem it fills, which
// keeps the Python name), so that adding a field is one row here and one member in problem.hpp;
// problem_fields() gives the table to the test that holds it equal to the dataclass
// (tests/test_native.py). The debug entry points are the submodule probes (probes.cpp).
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <cmath>
#include <exception>
#include <functional>
#include <memory>
#include <sstream>
#include <string>
#include <variant>
#include <vector>

#include "binding.hpp"
#include "integrate.hpp"
#include "problem.hpp"
#include "simulate.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace bracing {
namespace {

// ------------------------------------------------------------------- the field table
//! A size of a shape rule: 3, 2 or 4, or one of the sizes of the module docstring of
//! bracing/problem.py (n joints, p brace points, k payload schedule times, m placement payloads,
//! w path waypoints, N output times).
enum class Dim { k3, k2, k4, n, p, k, m, w, N, none };

//! The fixed size of a rule (3, 2, 4), or -1.
long fixed_size(Dim d) { return d == Dim::k3 ? 3 : d == Dim::k2 ? 2 : d == Dim::k4 ? 4 : -1; }

const char* dim_name(Dim d) {
  switch (d) {
    case Dim::k3: return "3";
    case Dim::k2: return "2";
    case Dim::k4: return "4";
    case Dim::n: return "n";
    case Dim::p: return "p";
    case Dim::k: return "k";
    case Dim::m: return "m";
    case Dim::w: return "w";
    case Dim::N: return "N";
    case Dim::none: break;
  }
  return "";
}

//! The member a field fills; its type is the kind of value it reads.
using Member = std::variant<std::string Problem::*, int Problem::*, double Problem::*,
                            bool Problem::*, Vec Problem::*, Vec3 Problem::*, Mat3 Problem::*,
                            std::vector<int> Problem::*, std::vector<char> Problem::*,
                            std::vector<Vec3> Problem::*, std::vector<Mat3> Problem::*,
                            std::vector<std::vector<Vec3>> Problem::*>;

struct Field {
  const char* name;         //!< the key of Problem.to_native() = the Python and C++ name
  std::vector<Dim> shape;   //!< the shape of an array field ({} for a scalar)
  Member member;            //!< where it goes
  Dim defines = Dim::none;  //!< an integer field that is this size (n)
};

//! Every field of bracing.problem.Problem, in its order. A size takes its value from the first
//! array that has it (p from brace_fids, k from payload_schedule_t_s, w from target_t_s, m from
//! placement_payload_kg, N from t_out) or from the integer that defines it (n); every later
//! array must agree.
const std::vector<Field>& fields() {
  using D = Dim;
  static const std::vector<Field> table = {
      {"model", {}, &Problem::model},
      {"n", {}, &Problem::n, D::n},
      {"joint_q_index", {D::n}, &Problem::joint_q_index},
      {"joint_unbounded", {D::n}, &Problem::joint_unbounded},
      {"hand_fid", {}, &Problem::hand_fid},
      {"brace_fids", {D::p}, &Problem::brace_fids},
      {"payload_fid", {}, &Problem::payload_fid},
      {"payload_schedule_t_s", {D::k}, &Problem::payload_schedule_t_s},
      {"payload_schedule_kg", {D::k}, &Problem::payload_schedule_kg},
      {"D", {D::n}, &Problem::D},
      {"Km", {D::n}, &Problem::Km},
      {"R", {D::n}, &Problem::R},
      {"L", {D::n}, &Problem::L},
      {"Kv", {D::n}, &Problem::Kv},
      {"normals", {D::p, D::k3}, &Problem::normals},
      {"offsets", {D::p}, &Problem::offsets},
      {"friction_K", {D::p}, &Problem::friction_K},
      {"control_friction_K", {D::p}, &Problem::control_friction_K},
      {"slip_width_mps", {}, &Problem::slip_width_mps},
      {"baumgarte_alpha", {}, &Problem::baumgarte_alpha},
      {"baumgarte_beta", {}, &Problem::baumgarte_beta},
      {"painleve_ratio", {}, &Problem::painleve_ratio},
      {"circle_center_m", {D::k3}, &Problem::circle_center_m},
      {"circle_u_m", {D::k3}, &Problem::circle_u_m},
      {"circle_v_m", {D::k3}, &Problem::circle_v_m},
      {"circle_omega", {}, &Problem::circle_omega},
      {"target_t_s", {D::w}, &Problem::target_t_s},
      {"target_coeffs", {D::w, D::k4, D::k3}, &Problem::target_coeffs},
      {"hand_Kp", {D::k3, D::k3}, &Problem::hand_Kp},
      {"hand_Kd", {D::k3, D::k3}, &Problem::hand_Kd},
      {"brace_Kp", {D::p, D::k3, D::k3}, &Problem::brace_Kp},
      {"brace_Kd", {D::p, D::k3, D::k3}, &Problem::brace_Kd},
      {"brace_target_m", {D::p, D::k3}, &Problem::brace_target_m},
      {"fn_desired_N", {D::p}, &Problem::fn_desired_N},
      {"weighted_inverse", {}, &Problem::weighted_inverse},
      {"braced", {}, &Problem::braced},
      {"free_gravity_compensation", {}, &Problem::free_gravity_compensation},
      {"saturate", {}, &Problem::saturate},
      {"current_loop_gain_V_per_A", {D::n}, &Problem::current_loop_gain_V_per_A},
      {"effort_limit_Nm", {D::n}, &Problem::effort_limit_Nm},
      {"voltage_limit_V", {D::n}, &Problem::voltage_limit_V},
      {"limit_avoidance", {}, &Problem::limit_avoidance},
      {"limit_gain", {D::n}, &Problem::limit_gain},
      {"limit_lower", {D::n}, &Problem::limit_lower},
      {"limit_upper", {D::n}, &Problem::limit_upper},
      {"limit_margin", {D::n}, &Problem::limit_margin},
      {"lift_off_continue", {}, &Problem::lift_off_continue},
      {"lift_off_gap_m", {}, &Problem::lift_off_gap_m},
      {"estimator", {}, &Problem::estimator},
      {"observer_gain_per_s", {}, &Problem::observer_gain_per_s},
      {"estimate_time_constant_s", {}, &Problem::estimate_time_constant_s},
      {"estimate_initial_kg", {}, &Problem::estimate_initial_kg},
      {"estimate_max_kg", {}, &Problem::estimate_max_kg},
      {"current_noise_A", {}, &Problem::current_noise_A},
      {"noise_seed", {}, &Problem::noise_seed},
      {"noise_dt_s", {}, &Problem::noise_dt_s},
      {"online", {D::p}, &Problem::online},
      {"placement_payload_kg", {D::m}, &Problem::placement_payload_kg},
      {"placement_target_m", {D::p, D::m, D::k3}, &Problem::placement_target_m},
      {"placement_time_constant_s", {}, &Problem::placement_time_constant_s},
      {"placement_speed_mps", {}, &Problem::placement_speed_mps},
      {"seek", {D::p}, &Problem::seek},
      {"seek_directions", {D::p, D::k2, D::k3}, &Problem::seek_directions},
      {"seek_replan_s", {}, &Problem::seek_replan_s},
      {"seek_settle_s", {}, &Problem::seek_settle_s},
      {"seek_window_s", {}, &Problem::seek_window_s},
      {"seek_radius_max_m", {}, &Problem::seek_radius_max_m},
      {"seek_radius_min_m", {}, &Problem::seek_radius_min_m},
      {"seek_candidates", {}, &Problem::seek_candidates},
      {"seek_replan_payload_kg", {}, &Problem::seek_replan_payload_kg},
      {"seek_refresh_s", {}, &Problem::seek_refresh_s},
      {"seek_range_m", {}, &Problem::seek_range_m},
      {"rtol", {}, &Problem::rtol},
      {"atol", {}, &Problem::atol},
      {"max_step_s", {}, &Problem::max_step_s},
      {"t_out", {D::N}, &Problem::t_out},
      {"theta0", {D::n}, &Problem::theta0},
      {"current_from_command", {D::n}, &Problem::current_from_command},
  };
  return table;
}

// ------------------------------------------------------------------- reading one field
//! The sizes known so far (-1: not yet).
struct Sizes {
  long n = -1, p = -1, k = -1, m = -1, w = -1, N = -1;
  long& of(Dim d) {
    switch (d) {
      case Dim::n: return n;
      case Dim::p: return p;
      case Dim::k: return k;
      case Dim::m: return m;
      case Dim::w: return w;
      default: return N;
    }
  }
};

std::string shape_text(const std::vector<std::string>& dims) {
  std::ostringstream s;
  s << "(";
  for (std::size_t k = 0; k < dims.size(); ++k) s << (k ? ", " : "") << dims[k];
  s << (dims.size() == 1 ? ",)" : ")");
  return s.str();
}

template <class T>
using Array = nb::ndarray<const T, nb::c_contig, nb::device::cpu>;


//! The C-contiguous array of ``field`` with the field's shape: a known size must match, a new
//! one is learnt; a one-line error otherwise.
template <class T>
Array<T> array(nb::handle value, const Field& field, Sizes& sizes) {
  Array<T> out;
  if (!nb::try_cast<Array<T>>(value, out, true))
    fail(std::string("problem.") + field.name + ": need a numeric array");
  const std::vector<Dim>& rule = field.shape;
  bool ok = out.ndim() == rule.size();
  for (std::size_t k = 0; ok && k < rule.size(); ++k) {
    const long want = fixed_size(rule[k]) > 0 ? fixed_size(rule[k]) : sizes.of(rule[k]);
    ok = want < 0 || static_cast<long>(out.shape(k)) == want;
  }
  if (!ok) {
    std::vector<std::string> got, expected;
    for (std::size_t k = 0; k < out.ndim(); ++k) got.push_back(std::to_string(out.shape(k)));
    for (const Dim d : rule) {
      const long want = fixed_size(d) > 0 ? fixed_size(d) : sizes.of(d);
      expected.push_back(want < 0 ? dim_name(d) : std::to_string(want));
    }
    fail(std::string("problem.") + field.name + ": shape " + shape_text(got) + ", expected " +
         shape_text(expected));
  }
  for (std::size_t k = 0; k < rule.size(); ++k)
    if (fixed_size(rule[k]) < 0 && sizes.of(rule[k]) < 0)
      sizes.of(rule[k]) = static_cast<long>(out.shape(k));
  return out;
}

using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

//! Reads ``value`` into the member ``dest`` of ``pb``, by the member's type.
struct Reader {
  Problem& pb;
  const Field& field;
  nb::handle value;
  Sizes& sizes;

  std::string key() const { return std::string("problem.") + field.name; }

  void operator()(std::string Problem::*dest) const {
    nb::str text;
    if (!nb::try_cast<nb::str>(value, text))
      fail(key() + ": need Pinocchio's text archive (a str)");
    pb.*dest = text.c_str();
  }
  void operator()(int Problem::*dest) const {
    long out;
    if (!nb::try_cast<long>(value, out, true)) fail(key() + ": need an integer");
    pb.*dest = static_cast<int>(out);
    if (field.defines == Dim::n) {
      if (out < 1) fail(key() + ": need at least one joint");
      sizes.n = out;
    }
  }
  void operator()(double Problem::*dest) const {
    double out;
    if (!nb::try_cast<double>(value, out, true) || std::isnan(out)) fail(key() + ": need a number");
    pb.*dest = out;
  }
  void operator()(bool Problem::*dest) const {
    const int truth = PyObject_IsTrue(value.ptr());
    if (truth < 0) {
      PyErr_Clear();
      fail(key() + ": need a boolean");
    }
    pb.*dest = truth != 0;
  }
  void operator()(Vec Problem::*dest) const {
    auto a = array<double>(value, field, sizes);
    pb.*dest = Eigen::Map<const Vec>(a.data(), static_cast<Eigen::Index>(a.shape(0)));
  }
  void operator()(Vec3 Problem::*dest) const {
    pb.*dest = Eigen::Map<const Vec3>(array<double>(value, field, sizes).data());
  }
  void operator()(Mat3 Problem::*dest) const {
    pb.*dest = Eigen::Map<const RowMat3>(array<double>(value, field, sizes).data());
  }
  void operator()(std::vector<int> Problem::*dest) const {
    auto a = array<int64_t>(value, field, sizes);
    pb.*dest = std::vector<int>(a.data(), a.data() + a.shape(0));
  }
  void operator()(std::vector<char> Problem::*dest) const {
    auto a = array<bool>(value, field, sizes);
    pb.*dest = std::vector<char>(a.data(), a.data() + a.shape(0));
  }
  void operator()(std::vector<Vec3> Problem::*dest) const {  // (p, 3)
    auto a = array<double>(value, field, sizes);
    auto& out = pb.*dest;
    out.resize(a.shape(0));
    for (std::size_t k = 0; k < out.size(); ++k) out[k] = Eigen::Map<const Vec3>(a.data() + 3 * k);
  }
  void operator()(std::vector<Mat3> Problem::*dest) const {  // (p, 3, 3)
    auto a = array<double>(value, field, sizes);
    auto& out = pb.*dest;
    out.resize(a.shape(0));
    for (std::size_t k = 0; k < out.size(); ++k)
      out[k] = Eigen::Map<const RowMat3>(a.data() + 9 * k);
  }
  void operator()(std::vector<std::vector<Vec3>> Problem::*dest) const {  // (p, m, 3)
    auto a = array<double>(value, field, sizes);
    const std::size_t rows = a.shape(0), cols = a.shape(1);
    auto& out = pb.*dest;
    out.assign(rows, std::vector<Vec3>(cols));
    for (std::size_t k = 0; k < rows; ++k)
      for (std::size_t j = 0; j < cols; ++j)
        out[k][j] = Eigen::Map<const Vec3>(a.data() + 3 * (k * cols + j));
  }
};

nb::list problem_fields() {
  nb::list out;
  for (const Field& f : fields()) {
    nb::list shape;
    for (const Dim d : f.shape) shape.append(nb::str(dim_name(d)));
    out.append(nb::make_tuple(nb::str(f.name), nb::tuple(shape)));
  }
  return out;
}

}  // namespace

std::unique_ptr<Problem> parse_problem(const nb::dict& d) {
  for (const auto& [key, value] : d) {
    const std::string name = nb::cast<std::string>(nb::str(key));
    bool known = false;
    for (const Field& f : fields()) known = known || name == f.name;
    if (!known) fail("problem." + name + ": not a field of bracing.problem.Problem");
  }
  auto pb = std::make_unique<Problem>();
  Sizes sizes;
  for (const Field& f : fields()) {
    if (!d.contains(f.name)) fail(std::string("problem.") + f.name + ": missing");
    std::visit(Reader{*pb, f, d[f.name], sizes}, f.member);
  }
  pb->finish();
  return pb;
}

namespace {

// ------------------------------------------------------------------------------ run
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
  if (options.contains("jacobian")) {
    const std::string jac = nb::cast<std::string>(options["jacobian"]);
    if (jac != "analytic" && jac != "fd")
      fail("options.jacobian: 'analytic' (exact, the default) or 'fd' (finite differences)");
    s.analytic_jacobian = jac == "analytic";
  }
  if (options.contains("interpolate_outputs"))
    s.interpolate_outputs = nb::cast<bool>(options["interpolate_outputs"]);
  if (s.jacobian_age < 1) fail("options.jacobian_age: must be >= 1");
  RosenbrockTableau::by_name(s.method);  // checks the name
  return s;
}

//! The fields of bracing.problem.Samples of a finished run (the GIL held).
nb::dict samples_dict(const Problem& pb, RunResult& res, double wall) {
  Recorder& r = res.rec;
  const std::size_t N = static_cast<std::size_t>(r.reached) + 1;
  const std::size_t n = static_cast<std::size_t>(pb.n), p = static_cast<std::size_t>(pb.p);
  nb::dict out;
  out["t"] = numpy(std::vector<double>(pb.t_out.data(), pb.t_out.data() + N), {N});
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
  for (const ContactEvent& e : res.events) {
    nb::dict ev;
    ev["t_s"] = e.t;
    ev["type"] = e.type;
    ev["brace"] = e.brace;
    events.append(ev);
  }
  out["events"] = events;
  nb::list plans;
  for (const SeekPlan& pl : res.plans) {
    nb::dict d;
    d["t_s"] = pl.t_s;
    d["brace"] = pl.brace;
    d["direction"] = pl.direction;
    d["payload_kg"] = pl.payload_kg;
    d["offsets_m"] = pl.offsets_m;
    d["costs_J"] = pl.costs_J;
    d["step_m"] = pl.step_m;
    d["goal_m"] = std::vector<double>{pl.goal_m[0], pl.goal_m[1], pl.goal_m[2]};
    d["radius_m"] = pl.radius_m;
    plans.append(d);
  }
  out["plans"] = plans;
  out["stop_reason"] = res.stop_reason.empty() ? nb::none() : nb::cast(res.stop_reason);
  out["stop_message"] = res.stop_message;
  out["steps"] = res.counters.steps;
  out["rejected"] = res.counters.rejected;
  out["evaluations"] = res.evaluations;
  out["jacobians"] = res.counters.jacobians;
  out["wall_time_s"] = wall;
  return out;
}

//! The run, with the GIL released; returns the fields of bracing.problem.Samples.
nb::dict run(const nb::dict& problem, nb::object progress, const nb::dict& options) {
  std::unique_ptr<Problem> pb = parse_problem(problem);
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
  return samples_dict(*pb, *res, wall);
}

//! Many runs on a pool of ``threads`` threads in one call: every problem is read first (the GIL
//! held; a bad one fails the call before any run), then the GIL is released and the threads take
//! the problems in turn (each run its own ClosedLoop and Pinocchio Data; runs of one model text
//! share its parsed model, model_io.hpp); the calling thread wakes every 50 ms to see Ctrl-C (the
//! threads then take no new problem) and calls ``done(finished)`` when runs have finished.
//! Returns the Samples dicts in the order of ``problems``; an error inside a run is raised after
//! the others have ended, for the first such problem.
nb::list run_many(const nb::list& problems, int threads, const nb::dict& options, nb::object done) {
  const std::size_t count = nb::len(problems);
  if (threads < 1) fail("threads: must be >= 1");
  std::vector<std::unique_ptr<Problem>> pbs;
  std::vector<IntegratorSettings> settings;
  for (std::size_t k = 0; k < count; ++k) {
    nb::dict d;
    if (!nb::try_cast<nb::dict>(problems[k], d))
      fail("problems[" + std::to_string(k) + "]: need a Problem.to_native() dict");
    pbs.push_back(parse_problem(d));
    settings.push_back(settings_from(*pbs.back(), options));
  }
  std::vector<std::unique_ptr<RunResult>> results(count);
  std::vector<double> walls(count, 0.0);
  std::vector<std::string> errors(count);
  std::atomic<std::size_t> next{0}, finished{0};
  std::atomic<bool> cancel{false};
  std::mutex mutex;
  std::condition_variable wake;
  auto worker = [&]() {
    for (;;) {
      const std::size_t k = next.fetch_add(1);
      if (k >= count || cancel.load()) break;
      try {
        const auto t0 = std::chrono::steady_clock::now();
        results[k] = std::make_unique<RunResult>(simulate(*pbs[k], settings[k], {}));
        walls[k] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      } catch (const std::exception& exc) {
        errors[k] = exc.what();
      }
      {
        const std::lock_guard<std::mutex> lock(mutex);
        finished.fetch_add(1);
      }
      wake.notify_one();
    }
  };
  bool interrupted = false;
  std::exception_ptr raised;  // an exception of done(), raised again with the GIL held
  {
    nb::gil_scoped_release release;
    const int nthreads = static_cast<int>(std::min<std::size_t>(threads, std::max<std::size_t>(count, 1)));
    std::vector<std::thread> pool;
    for (int k = 0; k < nthreads; ++k) pool.emplace_back(worker);
    std::size_t reported = 0;
    std::unique_lock<std::mutex> lock(mutex);
    while (finished.load() < count) {
      wake.wait_for(lock, std::chrono::milliseconds(50));
      lock.unlock();
      {
        nb::gil_scoped_acquire acquire;
        if (PyErr_CheckSignals() != 0) {
          cancel.store(true);
          interrupted = true;
        } else if (!done.is_none() && finished.load() != reported) {
          reported = finished.load();
          try {
            done(reported);
          } catch (...) {
            raised = std::current_exception();
            cancel.store(true);
            interrupted = true;
          }
        }
      }
      lock.lock();
      if (interrupted) break;
    }
    lock.unlock();
    for (std::thread& th : pool) th.join();
  }
  if (raised) std::rethrow_exception(raised);
  if (interrupted) throw nb::python_error();  // the KeyboardInterrupt of PyErr_CheckSignals
  for (std::size_t k = 0; k < count; ++k)
    if (!errors[k].empty()) fail("problems[" + std::to_string(k) + "]: " + errors[k]);
  nb::list out;
  for (std::size_t k = 0; k < count; ++k) out.append(samples_dict(*pbs[k], *results[k], walls[k]));
  return out;
}

}  // namespace
}  // namespace bracing

NB_MODULE(_native, m) {
  m.doc() = "The native core of bracing (C++17 on Pinocchio's C++ API); see docs/native.md.";
  m.attr("pinocchio_version") = BRACING_PINOCCHIO_VERSION;
  m.def("run", &bracing::run, "problem"_a, "progress"_a = nb::none(), "options"_a = nb::dict(),
        "Run a Problem.to_native() dict; returns the Samples fields as a dict.");
  m.def("run_many", &bracing::run_many, "problems"_a, "threads"_a, "options"_a = nb::dict(),
        "done"_a = nb::none(),
        "Run many Problem.to_native() dicts on a pool of threads (the GIL released); returns "
        "their Samples dicts in order.");
  m.def("problem_fields", &bracing::problem_fields,
        "The binding's table of the Problem fields: (name, shape rule) in its order.");
  nb::module_ probes = m.def_submodule("probes", "The debug entry points of the tests.");
  bracing::add_probes(probes);
}
