#include "events.hpp"

#include <algorithm>
#include <cstdio>
#include <limits>
#include <sstream>

#include "simulate.hpp"

namespace bracing {

ContactEvents::ContactEvents(ClosedLoopOde& ode, const IntegratorSettings& settings, Counters& cnt,
                             Recorder& rec, const Vec& t_out, const Vec& y0)
    : ode_(ode), loop_(ode.loop), set_(settings), cnt_(cnt), rec_(rec), t_out_(t_out),
      window_t_(0.0), window_y_(y0) {
  armed.assign(loop_.p, 0);
}

bool ContactEvents::in_contact(int k) const {
  return std::find(loop_.contact.begin(), loop_.contact.end(), k) != loop_.contact.end();
}

bool ContactEvents::in_control(int k) const {
  return std::find(loop_.control.begin(), loop_.control.end(), k) != loop_.control.end();
}

const Aux& ContactEvents::aux_at(double t, const Vec& y, bool checks) {
  loop_.eval(t, y, f_, &aux_, checks);
  return aux_;
}

double ContactEvents::touch_value(int k, const Aux& aux) const {
  return armed[k] ? aux.gap[k] : aux.gap[k] + kTouchGapM;
}

double ContactEvents::release_value(int k, const Aux& aux) const {
  return loop_.pb.lift_off_gap_m - aux.gap[k];
}

double ContactEvents::event_value(double t, const Vec& y) {
  const Aux& aux = aux_at(t, y);
  double g = std::numeric_limits<double>::infinity();
  for (const int k : loop_.contact) g = std::min(g, aux.fn[k]);
  for (int k = 0; k < loop_.p; ++k)
    if (!in_contact(k)) g = std::min(g, touch_value(k, aux));
  for (const int k : loop_.control)
    if (!in_contact(k)) g = std::min(g, release_value(k, aux));
  return g;
}

ContactEvents::Found ContactEvents::events_at(double t, const Vec& y, const Aux* known,
                                              double tol_n, double tol_m) {
  const Aux& aux = known != nullptr ? *known : aux_at(t, y);
  Found out;
  for (const int k : loop_.contact)
    if (aux.fn[k] < tol_n) out.up.push_back(k);
  for (int k = 0; k < loop_.p; ++k)
    if (!in_contact(k) && touch_value(k, aux) < tol_m) out.down.push_back(k);
  for (const int k : loop_.control)
    if (!in_contact(k) &&
        std::find(out.down.begin(), out.down.end(), k) == out.down.end() &&
        release_value(k, aux) < tol_m)
      out.rel.push_back(k);
  return out;
}

void ContactEvents::locate(double ta, const Vec& ya, double tb, double gb, double& te, Vec& ye) {
  const double ga = event_value(ta, ya);
  if (!(ga > 0.0)) {
    te = ta;
    ye = ya;
    return;
  }
  double lo = ta, hi = tb, glo = ga, ghi = gb;
  bool have_hi = false;
  Vec y_hi;
  int side = 0;
  for (int it = 0; it < 60; ++it) {
    double tm = ghi != glo ? hi - ghi * (hi - lo) / (ghi - glo) : 0.5 * (lo + hi);
    if (!(lo < tm && tm < hi)) tm = 0.5 * (lo + hi);
    Vec ym = advance(ode_, set_, cnt_, rec_, t_out_, ta, ya, tm, false);
    const double gm = event_value(tm, ym);
    if (gm > 0.0) {
      lo = tm;
      glo = gm;
      if (side == -1) ghi *= 0.5;
      side = -1;
    } else {
      hi = tm;
      ghi = gm;
      y_hi = ym;
      have_hi = true;
      if (side == 1) glo *= 0.5;
      side = 1;
    }
    if (hi - lo < kEventTolS) break;
  }
  if (!have_hi) y_hi = advance(ode_, set_, cnt_, rec_, t_out_, ta, ya, hi, false);
  te = hi;
  ye = y_hi;
}

bool ContactEvents::on_step(double t, Vec& y, const Aux& end) {
  const int p = loop_.p;
  if (static_cast<int>(loop_.contact.size()) == p) {
    double fmin = std::numeric_limits<double>::infinity();
    for (const int k : loop_.contact) fmin = std::min(fmin, end.fn[k]);
    if (fmin >= 0.0) {
      window_t_ = t;
      window_y_ = y;
      return false;  // the usual case: every point stays down
    }
  }
  double ta = window_t_;
  Vec ya = window_y_;
  bool replaced = false;
  for (int it = 0; it < 16; ++it) {
    if (!events_at(t, y, it == 0 ? &end : nullptr, 0.0, 0.0).any()) break;
    const std::vector<int> contact0 = loop_.contact, control0 = loop_.control;
    const double gb = event_value(t, y);
    double te;
    Vec ye;
    locate(ta, ya, t, gb, te, ye);
    Found ev = events_at(te, ye, nullptr, 1e-9, 1e-12);
    if (!ev.any()) ev = events_at(t, y, it == 0 ? &end : nullptr, 0.0, 0.0);
    for (const int k : ev.up) events.push_back({te, "lift_off", k});
    if (!ev.up.empty() && !loop_.pb.lift_off_continue) {
      std::ostringstream m;
      m << "lift-off: brace [";
      for (std::size_t j = 0; j < ev.up.size(); ++j) m << (j ? ", " : "") << ev.up[j];
      char buf[64];
      std::snprintf(buf, sizeof buf, "%.6f", te);
      m << "] force went below 0 N at t = " << buf << " s";
      throw Stop("lift_off", m.str(), te);
    }
    std::vector<int> now;
    for (const int k : contact0)
      if (std::find(ev.up.begin(), ev.up.end(), k) == ev.up.end()) now.push_back(k);
    for (const int k : ev.up) armed[k] = 0;
    if (!ev.down.empty()) {
      for (const int k : ev.down) armed[k] = 0;
      now.insert(now.end(), ev.down.begin(), ev.down.end());
      std::sort(now.begin(), now.end());
      ye = loop_.impact(te, ye, now);
      for (const int k : ev.down) events.push_back({te, "touch_down", k});
    }
    for (const int k : ev.rel) events.push_back({te, "released", k});
    std::vector<int> ctrl;
    for (const int k : control0)
      if (std::find(ev.rel.begin(), ev.rel.end(), k) == ev.rel.end()) ctrl.push_back(k);
    for (const int k : now)
      if (std::find(ctrl.begin(), ctrl.end(), k) == ctrl.end()) ctrl.push_back(k);
    std::sort(ctrl.begin(), ctrl.end());
    loop_.set_sets(now, ctrl);
    y = advance(ode_, set_, cnt_, rec_, t_out_, te, ye, t, true);
    replaced = true;
    ta = te;
    ya = ye;
  }
  // arm the touch-down of points that have risen clear of their surface
  bool any_lifted = false;
  for (int k = 0; k < p; ++k) any_lifted = any_lifted || (!in_contact(k) && !armed[k]);
  if (any_lifted) {
    const Aux& aux = aux_at(t, y, false);  // positions only
    for (int k = 0; k < p; ++k)
      if (!in_contact(k) && !armed[k] && aux.gap[k] > kTouchGapM) armed[k] = 1;
  }
  window_t_ = t;
  window_y_ = y;
  return replaced;
}

}  // namespace bracing
