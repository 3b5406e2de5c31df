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
// Bias taring: while the robot is at rest before contact, tare_time of samples (or the next N
// after startTare(N)) are averaged into a bias; from then on r = r_raw - bias. The start-up tare
// begins once r, which starts at 0, has settled: after 5 / min(K_I) (r then lacks 0.7 % of the bias, and the average 0.07 %; an
// average from the first sample kept about 1 - 1/(K_I tare_time) of it, 90 % at 50/s and 0.2 s).
// See docs/method.md for which bias this removes.
//
// Central-difference momentum (ObserverVelocity::kCentralDifference, docs/method.md#residual):
// the state keeps sample k-1 (q, M, torque, gravity) and q_{k-2}, M(q_{k-2}); the caller
// computes C dq at (q_{k-1}, dq_c = (q_k - q_{k-2}) / 2dt) between delayedPoint() and
// updateCentral(), and the residual runs one sample late with a lag-free velocity. C^T dq_c
// comes from the Christoffel identity M' = C + C^T: M' dq_c - C dq_c, with
// M' = (M(q_k) - M(q_{k-2})) / 2dt, the central difference over the same samples as dq_c
// (second order: 2.5e-5 N m of 3.3 N m at 1 kHz in tests/test_observer.cpp).
#pragma once

#include "hfvc/common/params.hpp"
#include "hfvc/observer/gravity_fit.hpp"

#include <Eigen/Core>

#include <array>

namespace hfvc {

/// Quadrature for the integral of beta over one sample (docs/method.md#residual).
enum class BetaQuadrature {
  kTrapezoid,     ///< dt/2 (beta_k + beta_{k-1}): uses only the current sample interval
  kAdamsMoulton3, ///< dt/12 (5 beta_k + 8 beta_{k-1} - beta_{k-2}): 3rd order for smooth beta
};
inline constexpr std::array<Choice<BetaQuadrature>, 2> kBetaQuadratureChoices{
    {{"trapezoid", BetaQuadrature::kTrapezoid}, {"adams_moulton3", BetaQuadrature::kAdamsMoulton3}}};

/// Which torque feeds the residual (docs/method.md#residual-inputs). Chosen by the Pipeline.
enum class ObserverTorque {
  kMeasured,   ///< the link-side joint torque sensors (LWR4: msrJntTrq): excludes motor friction
  kCommanded,  ///< last commanded torque + the gravity compensation the robot adds
};
inline constexpr std::array<Choice<ObserverTorque>, 2> kObserverTorqueChoices{
    {{"measured", ObserverTorque::kMeasured}, {"commanded", ObserverTorque::kCommanded}}};

/// Which velocity feeds the residual's momentum p = M q' (docs/method.md#residual).
enum class ObserverVelocity {
  kMeasured,           ///< Measurements::dq as given (exact in simulation; lags if filtered)
  kCentralDifference,  ///< (q_k - q_{k-2}) / 2dt at q_{k-1}: no lag; the residual runs one sample late
};
inline constexpr std::array<Choice<ObserverVelocity>, 2> kObserverVelocityChoices{
    {{"measured", ObserverVelocity::kMeasured}, {"central_difference", ObserverVelocity::kCentralDifference}}};

/// Joint friction subtracted from the residual's torque (docs/method.md#friction), for a torque
/// signal taken before the joints' friction acts (observer.torque = commanded on any robot, or
/// a robot without link-side torque sensors):
///   tau_f,i(dq) = coulomb_i tanh(dq_i / smoothing) + viscous_i dq_i
/// smoothed near zero velocity, where the sign of Coulomb friction is unknown. All zero (the
/// default) or empty (a struct built by hand): off, and the residual is bitwise that without the
/// model (the observer and the Pipeline fill empty vectors with zeros). Identify it with
/// scripts/identify_friction.py.
struct FrictionModelParams {
  Eigen::VectorXd coulomb;   ///< n [N m]
  Eigen::VectorXd viscous;   ///< n [N m s/rad]
  double smoothing = 0.02;   ///< [rad/s]

  template <class V>
  static void describe(V& v) {
    using P = FrictionModelParams;
    v(&P::coulomb, {"coulomb", "N m", within(0, 1e3), "Coulomb friction per joint, subtracted from the residual's torque (0: none; use with torque = commanded, link-side sensors exclude it)", 0.0});
    v(&P::viscous, {"viscous", "N m s/rad", within(0, 1e3), "viscous friction per joint, subtracted likewise", 0.0});
    v(&P::smoothing, {"smoothing", "rad/s", above(0, 10), "velocity scale of the tanh that smooths the Coulomb term's sign near rest"});
  }
  /// An empty vector means no friction on any joint: zeros(n). Allocates (configuration).
  void fillEmpty(int n) {
    if (coulomb.size() == 0) coulomb = Eigen::VectorXd::Zero(n);
    if (viscous.size() == 0) viscous = Eigen::VectorXd::Zero(n);
  }
};

struct ResidualObserverParams {
  Eigen::VectorXd gain;  ///< K_I of eq. (7): n diagonal gains [1/s]
  BetaQuadrature quadrature = BetaQuadrature::kTrapezoid;
  ObserverTorque torque = ObserverTorque::kMeasured;
  ObserverVelocity velocity = ObserverVelocity::kMeasured;
  bool use_robot_gravity = true;
  double tare_time = 0.2;  ///< [s]
  FrictionModelParams friction;
  GravityFitParams gravity_fit;  ///< used by the Pipeline (docs/method.md#gravity-fit)

  template <class V>
  static void describe(V& v) {
    using P = ResidualObserverParams;
    v(&P::gain, {"gain", "1/s", above(0, 1e4), "residual gain K_I of eq. (7), per joint: r is J_c^T F low-passed at this rate", 50.0});
    v(&P::quadrature, {"quadrature", "", {}, "quadrature of beta = C^T dq - g over one sample"},
      std::span<const Choice<BetaQuadrature>>(kBetaQuadratureChoices));
    v(&P::torque, {"torque", "", {}, "residual torque input: the link-side sensors, or the command + the robot's gravity compensation (Pipeline)"},
      std::span<const Choice<ObserverTorque>>(kObserverTorqueChoices));
    v(&P::velocity, {"velocity", "", {}, "residual momentum from the measured dq, or from a lag-free central difference of q, one sample late"},
      std::span<const Choice<ObserverVelocity>>(kObserverVelocityChoices));
    v(&P::use_robot_gravity, {"use_robot_gravity", "", {}, "use the robot's reported gravity vector in the residual (false: the model's g(q)) (Pipeline)"});
    v(&P::tare_time, {"tare_time", "s", within(0, 60), "bias taring at start-up, at rest and untouched: tare_time of samples, averaged once r has settled (5 / min(gain) after start; 0: off)"});
    v.group(&P::friction, "friction");
    v.group(&P::gravity_fit, "gravity_fit");
  }
  void validate(int n) const { validateParams(*this, "observer.", n); }  ///< throws ConfigError naming the key
};

/// Sample k-1 of the central-difference residual, and q_{k-2} (ObserverVelocity::kCentralDifference).
struct DelayedSample {
  Eigen::VectorXd q1, q2;   ///< q_{k-1}, q_{k-2} [rad]
  Eigen::MatrixXd M1, M2;   ///< M(q_{k-1}), M(q_{k-2})
  Eigen::VectorXd tau1, g1; ///< torque over (t_{k-2}, t_{k-1}], gravity at q_{k-1} [N m]
  Eigen::VectorXd dq_c;     ///< (q_k - q_{k-2}) / 2dt [rad/s], written by delayedPoint()
  Eigen::VectorXd p, beta;  ///< workspace: M1 dq_c, C^T dq_c - g1
  int count = 0;            ///< samples held (0..2)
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
  DelayedSample delayed;      ///< the central-difference history (sized by makeState)
  long samples = 0;           ///< updates since reset
  int tare_remaining = 0;     ///< samples left in the current tare (0: not taring)
  int tare_count = 0;         ///< samples accumulated in the current tare
  int tare_settle = 0;        ///< samples still to wait before the start-up tare averages
  bool tared = false;         ///< a tare has completed since reset
};

class ResidualObserver {
 public:
  /// Validates; throws ConfigError. dt: the sample period [s], [1e-5, 0.1].
  ResidualObserver(int n, ResidualObserverParams params, double dt);

  int n() const { return n_; }
  double dt() const { return dt_; }
  const ResidualObserverParams& params() const { return params_; }

  /// A zeroed state of the right sizes (allocates: call at configuration).
  ResidualObserverState makeState() const;
  /// Restarts the integral: the next update() takes its momentum as p(0). Keeps the bias.
  void reset(ResidualObserverState& s) const;
  /// reset() and forgets the bias, any tare in progress (s.tared = false) and the
  /// central-difference history; the start-up tare runs again. No allocation.
  void clear(ResidualObserverState& s) const;
  /// Samples from start-up to the end of the start-up tare: 5 / min(K_I) to settle, then tare_time.
  int tareSamples() const;
  /// r is usable: the start-up tare is done (or tare_time = 0).
  bool ready(const ResidualObserverState& s) const { return params_.tare_time <= 0.0 || s.tared; }

  /// One sample. p = M dq [N m s]; tau = torque that acted on the joints over the last
  /// sample [N m]; beta = C^T dq - g [N m]. All of size n. Writes s.r. No allocation.
  /// While not tared (tare_time > 0), it starts the tare of tare_time / dt samples first.
  /// Refuses a sample of the wrong size or with a non-finite entry, and a sample that would make
  /// the residual non-finite (overflow): it then clear()s the state (r = 0, the bias and the tare
  /// forgotten, the next sample restarts the integral) and returns false.
  bool update(ResidualObserverState& s, const Eigen::Ref<const Eigen::VectorXd>& p,
              const Eigen::Ref<const Eigen::VectorXd>& tau, const Eigen::Ref<const Eigen::VectorXd>& beta) const;

  /// Central difference, step 1 of 2, with q_k: true once two earlier samples are held; then
  /// s.delayed.q1 and s.delayed.dq_c are the point at which the caller computes C dq
  /// (computeCoriolisProduct).
  bool delayedPoint(ResidualObserverState& s, const Eigen::Ref<const Eigen::VectorXd>& q) const;
  /// Step 2 (before commit fcae8db updateDelayed(), which took C^T dq where this takes C dq): updates
  /// the residual at sample k-1 (if delayedPoint() was true) with Cdq_delayed
  /// = C(q_{k-1}, dq_c) dq_c, and stores sample k (q, M = M(q_k), tau over (t_{k-1}, t_k],
  /// gravity g). C^T dq_c = (M - M(q_{k-2})) dq_c / 2dt - Cdq_delayed (see the file comment).
  /// Returns false if the update refused its sample (as update()). No allocation.
  bool updateCentral(ResidualObserverState& s, const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::MatrixXd& M,
                     const Eigen::Ref<const Eigen::VectorXd>& tau, const Eigen::Ref<const Eigen::VectorXd>& g,
                     const Eigen::Ref<const Eigen::VectorXd>& Cdq_delayed) const;

  /// beta -= tau_f(dq), the friction model (FrictionModelParams); a no-op when it is all zero.
  /// Sizes must be n (the caller's). No allocation.
  void subtractFriction(const Eigen::Ref<const Eigen::VectorXd>& dq, Eigen::Ref<Eigen::VectorXd> beta) const;
  /// tau += tau_f(dq): the same model as a feedforward (PipelineParams::compensate_friction).
  void addFriction(const Eigen::Ref<const Eigen::VectorXd>& dq, Eigen::Ref<Eigen::VectorXd> tau) const;
  bool hasFriction() const { return has_friction_; }

  /// Averages the next `samples` (>= 1) raw residuals into the bias. No allocation.
  void startTare(ResidualObserverState& s, int samples) const;

 private:
  int n_;
  double dt_;
  ResidualObserverParams params_;
  Eigen::VectorXd decay_;  ///< a = exp(-K_I dt)
  Eigen::VectorXd input_;  ///< (1 - a) / dt
  int tare_settle_ = 0;    ///< samples in 5 / min(K_I): the start-up tare waits for them
  bool has_friction_ = false;
  void accumulateFriction(const Eigen::Ref<const Eigen::VectorXd>& dq, Eigen::Ref<Eigen::VectorXd> v, double sign) const;
};

}  // namespace hfvc
