#include "hfvc/controller/contact_stiffness.hpp"

#include "hfvc/common/validation.hpp"

#include <algorithm>
#include <cmath>

namespace hfvc {

void ContactStiffnessParams::validate() const {
  requireRange("control.stiffness.design_stiffness", design_stiffness, 0.0, 1e6, true, "N/m");
  if (enabled) {
    if (observer_rate == 0.0)
      throw ConfigError("control.stiffness.observer_rate: must be set to the residual observer's gain K_I, "
                        "a finite number in (0, 10000] 1/s (got 0, unset; the Pipeline sets it)");
    requireRange("control.stiffness.observer_rate", observer_rate, 0.0, 1e4, true, "1/s");
  }
  requireRange("control.stiffness.highpass", highpass, 0.0, 1e3, true, "rad/s");
  requireRange("control.stiffness.window", window, 0.0, 100.0, true, "s");
  requireRange("control.stiffness.min_excitation", min_excitation, 0.0, 0.1, true, "m");
  requireRange("control.stiffness.release_time", release_time, 0.0, 1e4, true, "s");
  requireRange("control.stiffness.attack_time", attack_time, 0.0, 100.0, true, "s");
  requireRange("control.stiffness.max_force_error", max_force_error, 0.0, 1e3, true, "N");
}

void resetContactStiffness(const ContactStiffnessParams& p, double dt, ContactStiffnessState& s) {
  s = ContactStiffnessState{};
  s.K_fit = s.K_hat = p.design_stiffness;
  s.dt = dt;
  s.a = std::exp(-p.observer_rate * dt);
  s.b = std::exp(-p.highpass * dt);
  s.l = std::exp(-dt / p.window);
  s.r = std::exp(-dt / p.release_time);
  s.r_attack = std::exp(-dt / p.attack_time);
}

double forceGainScale(const ContactStiffnessParams& p, double K_hat) {
  if (!p.enabled || !(K_hat > p.design_stiffness)) return 1.0;
  const double r = p.design_stiffness / K_hat;
  return r * r;
}

double updateContactStiffness(const ContactStiffnessParams& p, ContactStiffnessState& s, double yf_dot, double f,
                              double e_f) {
  if (!p.enabled) return 1.0;
  if (!std::isfinite(yf_dot) || !std::isfinite(f) || !std::isfinite(e_f)) return forceGainScale(p, s.K_hat);
  if (!s.started) {  // the observer's lag has been running before engagement: start it in step
    s.f_prev = f;
    s.v_lag = yf_dot;
    s.started = true;
  }
  s.v_lag = s.a * s.v_lag + (1.0 - s.a) * yf_dot;
  const double y_1 = s.b * s.y_1 + s.v_lag * s.dt;
  const double f_1 = s.b * s.f_1 + (f - s.f_prev);
  s.y_hp = s.b * s.y_hp + (y_1 - s.y_1);
  s.f_hp = s.b * s.f_hp + (f_1 - s.f_1);
  s.y_1 = y_1;
  s.f_1 = f_1;
  s.f_prev = f;
  // large-signal events (engagement, a push, a release) are not the loop's small-signal
  // stiffness: the sums are frozen while the force error is large
  if (std::abs(e_f) > p.max_force_error) return forceGainScale(p, s.K_hat);
  s.S_yf = s.l * s.S_yf + s.y_hp * s.f_hp;
  s.S_yy = s.l * s.S_yy + s.y_hp * s.y_hp;
  if (!std::isfinite(s.S_yf) || !std::isfinite(s.S_yy)) {  // overflow on absurd input: restart the fit
    const double K_fit = s.K_fit, K_hat = s.K_hat;
    resetContactStiffness(p, s.dt, s);
    s.K_fit = K_fit;
    s.K_hat = K_hat;
    return forceGainScale(p, s.K_hat);
  }
  if (std::sqrt((1.0 - s.l) * s.S_yy) >= p.min_excitation)
    s.K_fit = std::clamp(s.S_yf / s.S_yy, 0.0, 100.0 * p.design_stiffness);
  // attack_time up (a stiff hand lowers the gain within ~0.2 s, brief spikes of the fit do
  // not), release_time down (a fit that drops, as after a push, raises the gain only slowly)
  s.K_hat = s.K_fit > s.K_hat ? s.K_hat + (1.0 - s.r_attack) * (s.K_fit - s.K_hat) : std::max(s.K_fit, s.r * s.K_hat);
  return forceGainScale(p, s.K_hat);
}

}  // namespace hfvc
