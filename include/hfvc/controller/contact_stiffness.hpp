// hfvc — controller stage: online contact-stiffness estimate and the force-gain schedule that
// keeps the force loop stable against a stiff hand (an extension; docs/method.md#stiffness).
//
// Why. Against a hand of stiffness K and damping D, with |F_hat| lagging the contact force by
// the residual's first-order filter (rate K_I), the force loop (19) is
//   s^3/K_I + (1 + k_df/K_I) s^2 + (k_df + k_f D) s + k_f K = 0,
// stable (Routh) iff  k_f K < (K_I + k_df)(k_df + k_f D).  With the paper's k_f = 5.3, k_df = 18.5
// and K_I = 50 this holds to K ~ 920 N/m at D = 10 N s/m: the 500 N/m design point has a margin
// of 1.8, a 5000 N/m hand does not (a 9 Hz limit cycle was measured).
//
// What. y_f is the contact point's displacement into the person (along -w). Each cycle:
//   v_lag  <- a v_lag + (1 - a) y_f'                a = exp(-K_I dt): y_f' lagged as F_hat is (lag_decay)
//   y_1    <- b y_1 + v_lag dt                      b = exp(-omega_hp dt): high-passed y_f (highpass_decay)
//   y_hp   <- b y_hp + (y_1,k - y_1,k-1)            and high-passed again (second order)
//   f_1, f_hp: the same two high-passes on |F_hat|
// The second order matters: while the velocity loop slides the point along u, a frame tilted
// by a degree from the hand's normal makes the force loop ramp y_f at constant force; a single
// high-pass turns that ramp into a constant y_hp with no force change, and K_hat came out at
// 0.3-0.4 K on a 5000 N/m hand. Twice high-passed, a ramp gives nothing (offline on the same
// logs the median fit was 0.83-1.12 K over 100-5000 N/m). In closed loop the hand's own motion
// still biases the fit low (0.6 K held at 5000 N/m); the schedule's margin covers it.
//   S_yf   <- l S_yf + y_hp f_hp,  S_yy <- l S_yy + y_hp^2     l = exp(-dt / window) (forget)
//             (the sums are frozen while |e_f| > max_force_error: engagement, pushes and
//             releases are large-signal events the person drives, not the hand's stiffness)
//   K_fit   = S_yf / S_yy, clamped to [0, 100 K_d], updated only while the excitation
//             sqrt((1 - l) S_yy) (the windowed RMS of y_hp) is at least min_excitation;
//             otherwise it holds.
//   K_hat   = K_fit through an asymmetric first-order filter: attack_time (0.2 s) when the
//             fit is higher, release_time (10 s) when it is lower (but not below the fit).
//             reset() sets K_fit = K_hat = K_d.
// The force gain is k_f * s with s = min(1, (K_d / K_hat)^2): unchanged up to the design
// stiffness, then the loop gain k_f s K_hat = k_f K_d (K_d / K_hat) falls as the hand stiffens.
// With x = K / K_d >= 1 the Routh bound becomes G0 x^2 - k_f K_d x + (K_I + k_df) k_f D > 0,
// G0 = (K_I + k_df) k_df: it holds for every K >= K_d when D >= k_f K_d^2 / (4 (K_I + k_df)^2 k_df)
// (3.82 N s/m here; the design point itself needs 3.81), and for every K > k_f K_d / G0 K_d
// (2.1 K_d here) even with D = 0 (tests/test_contact_stiffness.cpp, StiffnessSchedule.*).
// Release: a person pushing while the robot backs away correlates force up with y_f down and
// drives the fit to 0; without the slow release the gain came back to k_f after exp 1's extra
// push on a 5000 N/m hand and the loop oscillated (3.6 N RMS) until the fit recovered.
// Attack: a pure peak hold kept the fit's brief spikes (K_hat ~ 2000 on a 500 N/m hand).
// Not modelled: the hand's mass M biases the fit by -M omega^2 (0.68 K for 0.5 kg at 9 Hz and
// 5000 N/m); the simulated hand is massless.
// Everything uses only the robot's own signals.
#pragma once

#include "hfvc/common/params.hpp"

namespace hfvc {

struct ContactStiffnessParams {
  bool enabled = true;
  double design_stiffness = 500.0;   ///< K_d [N/m]
  double highpass = 6.0;             ///< omega_hp [rad/s]
  double window = 0.5;               ///< [s]
  double min_excitation = 2e-4;      ///< [m]
  double release_time = 10.0;        ///< [s]
  double attack_time = 0.2;          ///< [s]
  double max_force_error = 5.0;      ///< [N]

  template <class V>
  static void describe(V& v) {
    using P = ContactStiffnessParams;
    v(&P::enabled, {"enabled", "", {}, "scale k_f down when the estimated contact stiffness exceeds design_stiffness (extension; false: the paper's law)"});
    v(&P::design_stiffness, {"design_stiffness", "N/m", above(0, 1e6), "K_d, the contact stiffness k_f was tuned for; above it k_f is scaled by (K_d / K_hat)^2"});
    v(&P::highpass, {"highpass", "rad/s", above(0, 1e3), "omega_hp: high-pass (applied twice) on y_f and |F_hat| before the fit"});
    v(&P::window, {"window", "s", above(0, 100), "forgetting time constant of the stiffness fit"});
    v(&P::min_excitation, {"min_excitation", "m", above(0, 0.1), "windowed RMS of the high-passed y_f needed to update the fit"});
    v(&P::release_time, {"release_time", "s", above(0, 1e4), "time constant at which the estimate K_hat may fall back"});
    v(&P::attack_time, {"attack_time", "s", above(0, 100), "time constant at which K_hat follows a higher fit"});
    v(&P::max_force_error, {"max_force_error", "N", above(0, 1e3), "the fit is frozen while |F_d - |F_hat|| exceeds this (pushes, releases)"});
  }
  void validate() const { validateParams(*this, "control.stiffness.", -1); }  ///< throws ConfigError
};

/// The filters' coefficients for one control period: constants, made once at configuration.
struct ContactStiffnessFilter {
  double dt = 0.0;              ///< control period [s]
  double lag_decay = 0.0;       ///< exp(-observer_rate dt): y_f' lagged as |F_hat| lags the force
  double highpass_decay = 0.0;  ///< exp(-highpass dt)
  double forget = 0.0;          ///< exp(-dt / window): the fit's forgetting factor
  double release_decay = 0.0;   ///< exp(-dt / release_time)
  double attack_decay = 0.0;    ///< exp(-dt / attack_time)

  /// dt [s], (0, 0.1]; observer_rate [1/s], (0, 1e4]: the rate of the lag of |F_hat| behind the
  /// contact force, i.e. the residual observer's gain K_I (its smallest, if they differ). A
  /// wrong value biases K_hat at the tremor frequency (in a review's offline port of the fit,
  /// K_I 25 against 50 gave 0.58 K). Throws ConfigError.
  static ContactStiffnessFilter make(const ContactStiffnessParams& p, double dt, double observer_rate);
};

/// Filter memories of the estimate (one per engagement; reset by resetContactStiffness, which
/// must be called once before the first update).
struct ContactStiffnessState {
  double v_lag = 0.0;    ///< y_f' lagged like F_hat [m/s]
  double y_1 = 0.0;      ///< y_f high-passed once [m]
  double y_hp = 0.0;     ///< y_f high-passed twice [m]
  double f_1 = 0.0;      ///< |F_hat| high-passed once [N]
  double f_hp = 0.0;     ///< |F_hat| high-passed twice [N]
  double f_prev = 0.0;   ///< last |F_hat| [N]
  double S_yf = 0.0;     ///< windowed sum of y_hp f_hp [m N]
  double S_yy = 0.0;     ///< windowed sum of y_hp^2 [m^2]
  double K_fit = 0.0;    ///< least-squares fit, held without excitation [N/m]
  double K_hat = 0.0;    ///< the estimate the gain uses: K_fit through the attack/release filter [N/m]
  bool started = false;  ///< f_prev holds a sample
};

/// Sets K_fit = K_hat = K_d and clears the filters.
void resetContactStiffness(const ContactStiffnessParams& p, ContactStiffnessState& s);

/// One cycle: y_f' = displacement rate into the person [m/s], f = |F_hat| [N], e_f = F_d - f [N].
/// Updates s in place; returns the gain scale min(1, (K_d / K_hat)^2) in (0, 1] (1 when disabled).
/// No allocation, no throw; non-finite inputs leave s unchanged, and if the sums overflow (finite
/// but absurd input) the filters restart with K_hat kept.
double updateContactStiffness(const ContactStiffnessParams& p, const ContactStiffnessFilter& c,
                              ContactStiffnessState& s, double yf_dot, double f, double e_f);

/// The gain scale for a given estimate: min(1, (K_d / K_hat)^2).
double forceGainScale(const ContactStiffnessParams& p, double K_hat);

}  // namespace hfvc
