// hfvc — observer stage: the momentum-based residual, paper eq. (7).
//
//   r(t) = K_I ( p(t) - p(0) - int_0^t ( tau + C^T(q,dq) dq - g(q) + r ) ds ),   p = M(q) dq
//
// so that, in continuous time, dr/dt = K_I (tau_c - r): r is tau_c = J_c^T F_c low-passed.
//
// Discrete form (docs/method.md#residual). At sample k, with period dt:
//   beta_k    = C^T(q_k, dq_k) dq_k - g(q_k)                          (state-dependent part)
//   delta_k   = p_k - p_{k-1} - dt * tau_k - I_k                      (momentum not explained)
//   I_k       = dt/2 (beta_k + beta_{k-1})                            (trapezoid, default), or
//             = dt/12 (5 beta_k + 8 beta_{k-1} - beta_{k-2})          (Adams-Moulton 3, option)
//   r_k       = a .* r_{k-1} + (1 - a) .* delta_k / dt,   a = exp(-K_I dt)
// This is exact for a joint torque held constant over each sample (zero-order hold: tau_k is
// the torque that acted over (t_{k-1}, t_k]) and a contact torque constant over each sample.
// The one approximation is the quadrature of beta: about dt^2/12 |beta''| in r (measured:
// 5e-5 N m at 1 kHz during fast motion, 5e-7 N m at 10 kHz; tests/test_observer.cpp).
// Adams-Moulton spans two samples, across which beta' jumps with each torque step, so it
// stays second order in practice. r starts at 0 with p(0), the first sample's momentum, as
// the integral's initial condition.
//
// Bias taring: while the robot is at rest before contact, startTare(N) averages the next N
// raw residuals; from then on r = r_raw - bias. See docs/method.md for which bias this removes.
#pragma once

#include <Eigen/Core>

namespace hfvc {

/// Quadrature for the integral of beta over one sample (docs/method.md#residual).
enum class BetaQuadrature {
  kTrapezoid,     ///< dt/2 (beta_k + beta_{k-1}): uses only the current sample interval
  kAdamsMoulton3, ///< dt/12 (5 beta_k + 8 beta_{k-1} - beta_{k-2}): 3rd order for smooth beta
};

struct ResidualObserverParams {
  Eigen::VectorXd K_I;  ///< n diagonal gains [1/s], each in (0, 1e4]
  double dt = 1e-3;     ///< sample period [s], in (0, 0.1]
  BetaQuadrature quadrature = BetaQuadrature::kTrapezoid;
  void validate(int n) const;  ///< throws ConfigError naming the key
};

/// Everything the observer integrates. Create with ResidualObserver::makeState().
struct ResidualObserverState {
  Eigen::VectorXd r;          ///< residual, bias removed [N m]           (output)
  Eigen::VectorXd r_raw;      ///< residual before bias removal [N m]
  Eigen::VectorXd bias;       ///< tared bias [N m] (zero until a tare completes)
  Eigen::VectorXd p_prev;     ///< momentum at the previous sample [N m s]
  Eigen::VectorXd beta_prev;  ///< beta at k-1 [N m]
  Eigen::VectorXd beta_prev2; ///< beta at k-2 [N m]
  Eigen::VectorXd delta;      ///< workspace: last momentum innovation [N m s]
  Eigen::VectorXd tare_sum;   ///< running sum of r_raw during a tare [N m]
  long samples = 0;           ///< updates since reset
  int tare_remaining = 0;     ///< samples left in the current tare (0: not taring)
  int tare_count = 0;         ///< samples accumulated in the current tare
  bool tared = false;         ///< a tare has completed since reset
};

class ResidualObserver {
 public:
  ResidualObserver(int n, ResidualObserverParams params);  ///< validates; throws ConfigError

  int n() const { return n_; }
  const ResidualObserverParams& params() const { return params_; }

  /// A zeroed state of the right sizes (allocates: call at configuration).
  ResidualObserverState makeState() const;
  /// Restarts the integral: the next update() takes its momentum as p(0). Keeps the bias.
  void reset(ResidualObserverState& s) const;
  /// reset() and forgets the bias and any tare in progress (s.tared = false). No allocation.
  void clear(ResidualObserverState& s) const;

  /// One sample. p = M dq [N m s]; tau = torque that acted on the joints over the last
  /// sample [N m]; beta = C^T dq - g [N m]. All of size n. Writes s.r. No allocation.
  /// Refuses a sample of the wrong size or with a non-finite entry, and a sample that would make
  /// the residual non-finite (overflow): it then clear()s the state (r = 0, the bias and the tare
  /// forgotten, the next sample restarts the integral) and returns false.
  bool update(ResidualObserverState& s, const Eigen::Ref<const Eigen::VectorXd>& p,
              const Eigen::Ref<const Eigen::VectorXd>& tau, const Eigen::Ref<const Eigen::VectorXd>& beta) const;

  /// Averages the next `samples` (>= 1) raw residuals into the bias. No allocation.
  void startTare(ResidualObserverState& s, int samples) const;

 private:
  int n_;
  ResidualObserverParams params_;
  Eigen::VectorXd a_;  ///< exp(-K_I dt)
  Eigen::VectorXd b_;  ///< (1 - a) / dt
};

}  // namespace hfvc
