// The unilateral brace contact during a run (bracing/problem.py, "Contact events"; the Python
// twin is bracing/events.py): lift-off, release and touch-down with a plastic impact. After
// every accepted step the event functions are evaluated; an event is located inside the step to
// 1e-9 s (Illinois regula falsi, each trial state integrated from the step's start), the sets
// switch, and the rest of the step is integrated again with its output samples recorded again.
#pragma once

#include <string>
#include <vector>

#include "closed_loop_ode.hpp"

namespace bracing {

struct Recorder;  // simulate.hpp

struct ContactEvent {
  double t;           //!< [s]
  std::string type;   //!< lift_off, touch_down, released
  int brace;
};

class ContactEvents {
 public:
  ContactEvents(ClosedLoopOde& ode, const IntegratorSettings& settings, Counters& cnt,
                Recorder& rec, const Vec& t_out, const Vec& y0);

  //! After an accepted step ending at (t, y) with the step end's by-products ``end``: handles
  //! the events inside it in turn. Returns true when y was replaced (integrated again after the
  //! events). Throws Stop("lift_off") at a lift-off without lift_off_continue.
  bool on_step(double t, Vec& y, const Aux& end);

  std::vector<ContactEvent> events;
  std::vector<char> armed;

 private:
  struct Found {
    std::vector<int> up, down, rel;
    bool any() const { return !up.empty() || !down.empty() || !rel.empty(); }
  };
  const Aux& aux_at(double t, const Vec& y, bool checks = true);
  double touch_value(int k, const Aux& aux) const;
  double release_value(int k, const Aux& aux) const;
  double event_value(double t, const Vec& y);
  Found events_at(double t, const Vec& y, const Aux* known, double tol_n, double tol_m);
  void locate(double ta, const Vec& ya, double tb, double gb, double& te, Vec& ye);
  bool in_contact(int k) const;
  bool in_control(int k) const;

  ClosedLoopOde& ode_;
  ClosedLoop& loop_;
  const IntegratorSettings& set_;
  Counters& cnt_;
  Recorder& rec_;
  const Vec& t_out_;
  double window_t_;
  Vec window_y_;
  Aux aux_;
  Vec f_;
};

}  // namespace bracing
