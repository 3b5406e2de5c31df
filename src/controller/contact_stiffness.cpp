#include "hfvc/controller/contact_stiffness.hpp"

#include "hfvc/common/validation.hpp"

#include <algorithm>
#include <cmath>

namespace hfvc {

void ContactStiffnessParams::validate() const {
  requireRange("control.stiffness.design_stiffness", design_stiffness, 0.0, 1e6, true, "N/m");
  requireRange("control.stiffness.observer_rate", observer_rate, 0.0, 1e4, true, "1/s");
  requireRange("control.stiffness.highpass", highpass, 0.0, 1e3, true, "rad/s");
  requireRange("control.stiffness.window", window, 0.0, 100.0, true, "s");
  requireRange("control.stiffness.min_excitation", min_excitation, 0.0, 0.1, true, "m");
  requireRange("control.stiffness.dt", dt, 0.0, 0.1, true, "s");
}

void resetContactStiffness(const ContactStiffnessParams& p, ContactStiffnessState& s) {
  s = ContactStiffnessState{};
  s.K_hat = p.design_stiffness;
}

double forceGainScale(const ContactStiffnessParams& p, double K_hat) {
  if (!p.enabled || !(K_hat > p.design_stiffness)) return 1.0;
  const double r = p.design_stiffness / K_hat;
  return r * r;
}

double updateContactStiffness(const ContactStiffnessParams& p, ContactStiffnessState& s, double yf_dot, double f) {
  if (!p.enabled) return 1.0;
  if (!std::isfinite(yf_dot) || !std::isfinite(f)) return forceGainScale(p, s.K_hat);
  if (!s.started) {
    s.f_prev = f;
    s.started = true;
  }
  const double a = std::exp(-p.observer_rate * p.dt);
  const double b = std::exp(-p.highpass * p.dt);
  const double l = std::exp(-p.dt / p.window);
  s.v_lag = a * s.v_lag + (1.0 - a) * yf_dot;
  const double y_1 = b * s.y_1 + s.v_lag * p.dt;
  const double f_1 = b * s.f_1 + (f - s.f_prev);
  s.y_hp = b * s.y_hp + (y_1 - s.y_1);
  s.f_hp = b * s.f_hp + (f_1 - s.f_1);
  s.y_1 = y_1;
  s.f_1 = f_1;
  s.f_prev = f;
  s.S_yf = l * s.S_yf + s.y_hp * s.f_hp;
  s.S_yy = l * s.S_yy + s.y_hp * s.y_hp;
  if (!std::isfinite(s.S_yf) || !std::isfinite(s.S_yy)) {  // overflow on absurd input: restart the fit
    const double K = s.K_hat;
    resetContactStiffness(p, s);
    s.K_hat = K;
    return forceGainScale(p, s.K_hat);
  }
  const double rms = std::sqrt((1.0 - l) * s.S_yy);
  if (rms >= p.min_excitation)
    s.K_hat = std::clamp(s.S_yf / s.S_yy, 0.0, 100.0 * p.design_stiffness);
  return forceGainScale(p, s.K_hat);
}

}  // namespace hfvc
