#include "hfvc/controller/contact_stiffness.hpp"

#include "hfvc/common/validation.hpp"

#include <algorithm>
#include <cmath>

namespace hfvc {

ContactStiffnessFilter ContactStiffnessFilter::make(const ContactStiffnessParams& p, double dt, double observer_rate) {
  p.validate();
  requireRange("dt", dt, 0.0, 0.1, true, "s");
  requireRange("observer_rate", observer_rate, 0.0, 1e4, true, "1/s");
  ContactStiffnessFilter c;
  c.dt = dt;
  c.lag_decay = std::exp(-observer_rate * dt);
  c.highpass_decay = std::exp(-p.highpass * dt);
  c.forget = std::exp(-dt / p.window);
  c.release_decay = std::exp(-dt / p.release_time);
  c.attack_decay = std::exp(-dt / p.attack_time);
  return c;
}

void resetContactStiffness(const ContactStiffnessParams& p, ContactStiffnessState& s) {
  s = ContactStiffnessState{};
  s.K_fit = s.K_hat = p.design_stiffness;
}

double forceGainScale(const ContactStiffnessParams& p, double K_hat) {
  if (!p.enabled || !(K_hat > p.design_stiffness)) return 1.0;
  const double r = p.design_stiffness / K_hat;
  return r * r;
}

double updateContactStiffness(const ContactStiffnessParams& p, const ContactStiffnessFilter& c,
                              ContactStiffnessState& s, double yf_dot, double f, double e_f) {
  if (!p.enabled) return 1.0;
  if (!std::isfinite(yf_dot) || !std::isfinite(f) || !std::isfinite(e_f)) return forceGainScale(p, s.K_hat);
  if (!s.started) {  // the observer's lag has been running before engagement: start it in step
    s.f_prev = f;
    s.v_lag = yf_dot;
    s.started = true;
  }
  s.v_lag = c.lag_decay * s.v_lag + (1.0 - c.lag_decay) * yf_dot;
  const double y_1 = c.highpass_decay * s.y_1 + s.v_lag * c.dt;
  const double f_1 = c.highpass_decay * s.f_1 + (f - s.f_prev);
  s.y_hp = c.highpass_decay * s.y_hp + (y_1 - s.y_1);
  s.f_hp = c.highpass_decay * s.f_hp + (f_1 - s.f_1);
  s.y_1 = y_1;
  s.f_1 = f_1;
  s.f_prev = f;
  // large-signal events (engagement, a push, a release) are not the loop's small-signal
  // stiffness: the sums are frozen while the force error is large
  if (std::abs(e_f) > p.max_force_error) return forceGainScale(p, s.K_hat);
  s.S_yf = c.forget * s.S_yf + s.y_hp * s.f_hp;
  s.S_yy = c.forget * s.S_yy + s.y_hp * s.y_hp;
  if (!std::isfinite(s.S_yf) || !std::isfinite(s.S_yy)) {  // overflow on absurd input: restart the fit
    const double K_fit = s.K_fit, K_hat = s.K_hat;
    resetContactStiffness(p, s);
    s.K_fit = K_fit;
    s.K_hat = K_hat;
    return forceGainScale(p, s.K_hat);
  }
  if (std::sqrt((1.0 - c.forget) * s.S_yy) >= p.min_excitation)
    s.K_fit = std::clamp(s.S_yf / s.S_yy, 0.0, 100.0 * p.design_stiffness);
  // attack_time up (a stiff hand lowers the gain within ~0.2 s, brief spikes of the fit do
  // not), release_time down (a fit that drops, as after a push, raises the gain only slowly)
  s.K_hat = s.K_fit > s.K_hat ? s.K_hat + (1.0 - c.attack_decay) * (s.K_fit - s.K_hat)
                            : std::max(s.K_fit, c.release_decay * s.K_hat);
  return forceGainScale(p, s.K_hat);
}

}  // namespace hfvc
