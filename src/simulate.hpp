// One whole run (bracing/problem.py; the Python twin is bracing/engines/python.py, run and
// Recorder): the segments of the payload schedule, the integrator, the output samples at t_out
// (every field of bracing.problem.Samples), the contact events and the stops.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "closed_loop_ode.hpp"
#include "events.hpp"
#include "placement.hpp"

namespace bracing {

//! The output samples, row-major, NaN until recorded.
struct Recorder {
  Recorder(const Problem& pb, bool braced);
  int N, n, p, nfn;
  std::vector<double> theta, dtheta, cur, v, fn, hand, hand_d, brace, constraint, energy_in,
      losses, payload, payload_est, brace_target;
  int reached = 0;  //!< index of the last sample recorded
  //! Sample k: the state y with the by-products of its evaluation (the loop's current sets).
  void record(int k, const Vec& y, const Aux& aux, const ClosedLoop& loop);
  //! The run ends at t [s]: drop the samples after it.
  void stop_at(const Vec& t_out, double t);
};

//! Integrates with the current contact sets from (ta, ya) to tb and returns the state there;
//! with ``record``, records the output samples in (ta, tb] (bracing/events.py's
//! ContactEvents._advance).
Vec advance(ClosedLoopOde& ode, const IntegratorSettings& settings, Counters& cnt, Recorder& rec,
            const Vec& t_out, double ta, const Vec& ya, double tb, bool record);

struct RunResult {
  explicit RunResult(const Problem& pb) : rec(pb, pb.braced) {}
  Recorder rec;
  std::vector<ContactEvent> events;
  std::vector<SeekPlan> plans;  //!< the seek's plans (problem.py, "Seek placement")
  std::string stop_reason;   //!< empty: the run reached T
  std::string stop_message;
  Counters counters;
  long evaluations = 0;
};

//! The integrator settings of a problem (its rtol, atol, max_step_s and the work bound).
IntegratorSettings settings_for(const Problem& pb);

//! Runs the problem; ``progress(t)`` (may be empty) is called a few times per simulated second;
//! ``start``: the state at t_out[0] (a seek prediction), else the problem's initial state.
RunResult simulate(const Problem& pb, const IntegratorSettings& settings,
                   const std::function<void(double)>& progress, const Vec* start = nullptr);

}  // namespace bracing
