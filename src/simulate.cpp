#include "simulate.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>

namespace bracing {

// ---------------------------------------------------------------------------- recorder
Recorder::Recorder(const Problem& pb, bool braced)
    : N(static_cast<int>(pb.t_out.size())), n(pb.n), p(pb.p), nfn(braced ? pb.p : 0) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const std::size_t Ns = static_cast<std::size_t>(N);
  auto alloc = [&](std::vector<double>& v, int cols) { v.assign(Ns * cols, nan); };
  alloc(theta, n);
  alloc(dtheta, n);
  alloc(cur, n);
  alloc(v, n);
  alloc(fn, nfn);
  alloc(hand, 3);
  alloc(hand_d, 3);
  alloc(brace, 3 * p);
  alloc(constraint, p);
  alloc(energy_in, n);
  alloc(losses, 4);
  alloc(payload, 1);
  alloc(payload_est, 1);
  alloc(brace_target, 3 * p);
}

void Recorder::record(int k, const Vec& y, const Aux& aux, const ClosedLoop& loop) {
  const std::size_t K = static_cast<std::size_t>(k);
  for (int j = 0; j < n; ++j) {
    theta[K * n + j] = y[j];
    dtheta[K * n + j] = y[n + j];
    cur[K * n + j] = y[2 * n + j];
    v[K * n + j] = aux.v[j];
    energy_in[K * n + j] = y[loop.nd + j];
  }
  for (int j = 0; j < 4; ++j) losses[K * 4 + j] = y[loop.nd + n + j];
  for (int j = 0; j < nfn; ++j) fn[K * nfn + j] = aux.fn[j];
  for (int a = 0; a < 3; ++a) {
    hand[K * 3 + a] = aux.hand[a];
    hand_d[K * 3 + a] = aux.hand_d[a];
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int j = 0; j < p; ++j) {
    for (int a = 0; a < 3; ++a) {
      brace[(K * p + j) * 3 + a] = aux.brace_r[j][a];
      brace_target[(K * p + j) * 3 + a] = aux.b[j][a];
    }
    const bool touching =
        std::find(loop.contact.begin(), loop.contact.end(), j) != loop.contact.end();
    constraint[K * p + j] = touching ? aux.gap[j] : nan;
  }
  payload[K] = aux.m_plant;
  payload_est[K] = loop.pb.estimator ? aux.m_hat : nan;
  reached = k;
}

void Recorder::stop_at(const Vec& t_out, double t) {
  const double* begin = t_out.data();
  const int keep = static_cast<int>(std::upper_bound(begin, begin + N, t + 1e-12) - begin) - 1;
  reached = std::max(0, std::min(reached, keep));
}

// ---------------------------------------------------------------------------- advance
namespace {

double first_step(double span, double max_step) {
  return std::min(max_step, 1e-3 * std::max(span, 1e-3));
}

//! Scratch of record_step.
struct SampleScratch {
  Vec y, z, f;
  Aux aux;
};

//! z at t [s] of the cubic Hermite through the output points a and b (a.t < t <= b.t), the
//! interpolant of Rosenbrock::interpolate.
void hermite(const OutputPoint& a, const OutputPoint& b, double t, Vec& z) {
  const double h = b.t - a.t, th = (t - a.t) / h, th1 = th - 1.0;
  z = (1.0 - th) * a.z + th * b.z +
      (th * th1) * ((1.0 - 2.0 * th) * (b.z - a.z) + (th1 * h) * a.dz + (th * h) * b.dz);
}

//! Records the samples in (t_prev, t] of the integrator's last step (and > after): the states
//! from the integrator's interpolant; the outputs v, f_n from their own cubic Hermite between the
//! step's output points (the Jacobians at both ends, ClosedLoopOde) and the positions from the
//! kinematics, or, without output points, from an evaluation at the sample.
void record_step(const Rosenbrock& integ, ClosedLoopOde& ode, Recorder& rec, const Vec& t_out,
                 double after, int& next, double eps, SampleScratch& sc) {
  const OutputPoint *a = nullptr, *b = nullptr;
  bool dense = false;
  while (next < rec.N && t_out[next] <= integ.t() + eps) {
    const double t = t_out[next];
    if (t > after) {
      if (a == nullptr)
        dense = integ.jacobians_at_both_ends() &&
                ode.output_points(integ.t_prev(), integ.t(), a, b);
      integ.interpolate(t, sc.y);
      if (dense) {
        hermite(*a, *b, t, sc.z);
        ode.loop.sample_aux(t, sc.y, sc.z, sc.aux);
      } else {
        ode.loop.eval(t, sc.y, sc.f, &sc.aux, true);
      }
      rec.record(next, sc.y, sc.aux, ode.loop);
    }
    ++next;
  }
}

}  // namespace

Vec advance(ClosedLoopOde& ode, const IntegratorSettings& settings, Counters& cnt, Recorder& rec,
            const Vec& t_out, double ta, const Vec& ya, double tb, bool record) {
  if (tb <= ta) return ya;
  IntegratorSettings set = settings;
  set.eager_jacobian = record && settings.interpolate_outputs;  // the samples' output points
  Rosenbrock integ(ode, set, cnt);
  SampleScratch scratch;
  integ.start(ta, ya, first_step(tb - ta, settings.max_step));
  const double eps = 1e-12 * std::max(1.0, std::abs(tb));
  const double* begin = t_out.data();
  int next = static_cast<int>(std::upper_bound(begin, begin + rec.N, ta) - begin);
  while (integ.t() < tb - eps) {
    integ.step(tb);
    if (record) record_step(integ, ode, rec, t_out, ta, next, eps, scratch);
  }
  return integ.y();
}

// ---------------------------------------------------------------------------- seek
namespace {

//! The seek of one run (problem.py, "Seek placement"; the Python twin is
//! bracing.engines.python.Seek): at each re-plan instant the planner's search, its candidates
//! predicted by this engine from the run's state, the new goal handed to the closed loop.
class Seek {
 public:
  Seek(const Problem& pb, const IntegratorSettings& settings)
      : pb_(pb), settings_(settings), planner_(pb), times_(pb.replan_times()) {}
  std::vector<SeekPlan> plans;

  //! The re-plan instant t [s] (a segment's end) with the run's state y there.
  void at(double t, const Vec& y, ClosedLoop& loop) {
    if (!std::binary_search(times_.begin(), times_.end(), t)) return;
    const double m = pb_.estimator ? y[loop.i_mhat] : pb_.payload_in(loop.interval, t);
    const bool full = static_cast<int>(loop.contact.size()) == pb_.p;
    if (!planner_.due(t, m, full)) return;
    int k = 0;
    std::vector<double> offsets, costs;
    std::vector<Vec3> candidates;
    planner_.candidates(k, offsets, candidates);
    for (const Vec3& c : candidates) {
      std::vector<Vec3> goals = planner_.goals;
      goals[k] = c;
      costs.push_back(predict(t, y, m, goals, loop));
    }
    plans.push_back(planner_.accept(t, m, offsets, costs));
    loop.goals[k] = planner_.goals[k];
  }

 private:
  //! The energy [J] of the scored window of one prediction (+inf when it stops).
  double predict(double t, const Vec& y, double m, const std::vector<Vec3>& goals,
                 ClosedLoop& loop) const {
    const double inf = std::numeric_limits<double>::infinity();
    const Problem pp = prediction_problem(pb_, t, m, goals);
    const int n = pb_.n;
    // the prediction's state: theta, theta_dot, the currents the controller reads, the targets
    const int nd = 3 * n + 3 * pp.n_online;
    Vec y0 = Vec::Zero(nd + n + 4);
    y0.head(2 * n) = y.head(2 * n);
    Vec cur;
    loop.measured_current(t, y.segment(2 * n, n), cur);
    y0.segment(2 * n, n) = cur;
    for (int k = 0; k < pb_.p; ++k)
      if (pp.online_slot[k] >= 0)
        y0.segment<3>(3 * n + 3 * pp.online_slot[k]) = y.segment<3>(loop.i_b + 3 * pb_.online_slot[k]);
    IntegratorSettings s = settings_;
    s.max_steps = settings_for(pp).max_steps;
    const RunResult res = simulate(pp, s, {}, &y0);
    if (!res.stop_reason.empty() || res.rec.reached < 2) return inf;
    double cost = 0.0;
    for (int j = 0; j < n; ++j) cost += res.rec.energy_in[2 * n + j];
    for (int j = 0; j < n; ++j) cost -= res.rec.energy_in[n + j];
    return std::isfinite(cost) ? cost : inf;
  }

  const Problem& pb_;
  IntegratorSettings settings_;
  SeekPlanner planner_;
  std::vector<double> times_;
};

}  // namespace

// ---------------------------------------------------------------------------- run
IntegratorSettings settings_for(const Problem& pb) {
  IntegratorSettings s;
  s.rtol = pb.rtol;
  s.atol = pb.atol;
  s.max_step = pb.max_step_s;
  // the work bound of problem.py: MAX_STEPS_PER_S per simulated second, at least 1000
  s.max_steps = std::max(1000L, static_cast<long>(kMaxStepsPerS * pb.t_out[pb.t_out.size() - 1]));
  return s;
}

RunResult simulate(const Problem& pb, const IntegratorSettings& settings,
                   const std::function<void(double)>& progress, const Vec* start) {
  RunResult res(pb);
  ClosedLoop loop(pb);
  ClosedLoopOde ode(loop, settings.analytic_jacobian);
  Recorder& rec = res.rec;
  const Vec& t_out = pb.t_out;
  const double T = t_out[t_out.size() - 1];
  const double eps = 1e-12 * std::max(1.0, std::abs(T));
  std::vector<double> bounds{t_out[0]};
  for (const double b : pb.breakpoints()) bounds.push_back(b);
  bounds.push_back(T);
  Vec y = start != nullptr ? *start : loop.initial_state();
  std::unique_ptr<Seek> seek;
  if (pb.any_seek) seek = std::make_unique<Seek>(pb, settings);
  double last_progress = t_out[0];
  try {
    loop.interval = pb.schedule_interval(0.5 * (bounds[0] + bounds[1]));
    if (start == nullptr) loop.start_currents(y);   // (a prediction starts from its state)
    {
      Vec f;
      Aux aux;
      loop.eval(t_out[0], y, f, &aux, true);
      rec.record(0, y, aux, loop);
    }
    ContactEvents events(ode, settings, res.counters, rec, t_out, y);
    IntegratorSettings main_settings = settings;
    main_settings.eager_jacobian = settings.interpolate_outputs;  // the samples' output points
    SampleScratch scratch;
    int next = 1;
    double h = first_step(T, settings.max_step);
    try {
      for (std::size_t s = 0; s + 1 < bounds.size(); ++s) {
        const double a = bounds[s], b = bounds[s + 1];
        if (!(b > a)) continue;
        loop.interval = pb.schedule_interval(0.5 * (a + b));
        Rosenbrock integ(ode, main_settings, res.counters);
        integ.start(a, y, h);
        while (integ.t() < b - eps) {
          integ.step(b);
          record_step(integ, ode, rec, t_out, -1.0, next, eps, scratch);
          if (pb.braced) {
            Vec ye = integ.y();
            if (events.on_step(integ.t(), ye, ode.end)) integ.restart(integ.t(), ye);
          }
          if (progress && (integ.t() - last_progress >= 0.5 || integ.t() >= T - eps)) {
            last_progress = integ.t();
            progress(integ.t());
          }
        }
        y = integ.y();
        h = integ.next_step();
        if (seek) seek->at(b, y, loop);
      }
    } catch (...) {
      res.events = events.events;
      if (seek) res.plans = seek->plans;
      throw;
    }
    res.events = events.events;
    if (seek) res.plans = seek->plans;
  } catch (const Stop& stop) {
    res.stop_reason = stop.reason;
    res.stop_message = stop.what();
    if (stop.reason == "lift_off") rec.stop_at(t_out, stop.t);
  } catch (const StepCollapse& exc) {
    res.stop_reason = "diverged";
    res.stop_message = std::string("diverged: ") + exc.what();
  }
  if (!res.stop_reason.empty()) {
    char buf[64];
    std::snprintf(buf, sizeof buf, " (stopped at t = %.2f s)", t_out[rec.reached]);
    res.stop_message += buf;
  }
  res.evaluations = loop.evaluations;
  return res;
}

}  // namespace bracing
