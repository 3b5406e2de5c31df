#include "hfvc/observer/residual_observer.hpp"

#include "hfvc/common/validation.hpp"

#include <algorithm>
#include <cmath>

namespace hfvc {

ResidualObserver::ResidualObserver(int n, ResidualObserverParams params, double dt)
    : n_(n), dt_(dt), params_(std::move(params)) {
  if (n < 1) throw ConfigError("observer: n must be >= 1 (got " + std::to_string(n) + ")");
  requireRange("dt", dt, 1e-5, 0.1, false, "s");
  params_.friction.fillEmpty(n);
  params_.validate(n);
  decay_ = (-params_.gain * dt_).array().exp().matrix();
  input_ = ((1.0 - decay_.array()) / dt_).matrix();
  const auto& f = params_.friction;
  has_friction_ = (f.coulomb.array() != 0.0).any() || (f.viscous.array() != 0.0).any();
  // (at most 60 s, as tare_time: a gain near 0 would otherwise wait for ever)
  const double settle = std::min(5.0 / params_.gain.minCoeff(), 60.0);
  tare_settle_ = params_.tare_time > 0.0 ? static_cast<int>(std::lround(settle / dt_)) : 0;
}

int ResidualObserver::tareSamples() const {
  if (params_.tare_time <= 0.0) return 0;
  return tare_settle_ + std::max(1, static_cast<int>(std::lround(params_.tare_time / dt_)));
}

// v += sign * tau_f(dq), the one place the friction model is evaluated
void ResidualObserver::accumulateFriction(const Eigen::Ref<const Eigen::VectorXd>& dq, Eigen::Ref<Eigen::VectorXd> v,
                                          double sign) const {
  if (!has_friction_) return;
  const auto& f = params_.friction;
  for (int i = 0; i < n_; ++i) v[i] += sign * (f.coulomb[i] * std::tanh(dq[i] / f.smoothing) + f.viscous[i] * dq[i]);
}

void ResidualObserver::addFriction(const Eigen::Ref<const Eigen::VectorXd>& dq, Eigen::Ref<Eigen::VectorXd> tau) const {
  accumulateFriction(dq, tau, 1.0);
}

void ResidualObserver::subtractFriction(const Eigen::Ref<const Eigen::VectorXd>& dq,
                                        Eigen::Ref<Eigen::VectorXd> beta) const {
  accumulateFriction(dq, beta, -1.0);
}

ResidualObserverState ResidualObserver::makeState() const {
  ResidualObserverState s;
  s.r = s.r_raw = s.bias = s.p_prev = s.beta_prev = s.beta_prev2 = s.delta = s.tare_sum = Eigen::VectorXd::Zero(n_);
  DelayedSample& d = s.delayed;
  d.q1 = d.q2 = d.tau1 = d.g1 = d.dq_c = d.p = d.beta = Eigen::VectorXd::Zero(n_);
  d.M1 = d.M2 = Eigen::MatrixXd::Zero(n_, n_);
  return s;
}

void ResidualObserver::reset(ResidualObserverState& s) const {
  s.r.setZero();
  s.r_raw.setZero();
  s.samples = 0;
}

void ResidualObserver::clear(ResidualObserverState& s) const {
  reset(s);
  s.bias.setZero();
  s.tare_sum.setZero();
  s.tare_remaining = 0;
  s.tare_count = 0;
  s.tare_settle = 0;
  s.tared = false;
  s.delayed.count = 0;
}

bool ResidualObserver::update(ResidualObserverState& s, const Eigen::Ref<const Eigen::VectorXd>& p,
                              const Eigen::Ref<const Eigen::VectorXd>& tau,
                              const Eigen::Ref<const Eigen::VectorXd>& beta) const {
  if (p.size() != n_ || tau.size() != n_ || beta.size() != n_ || !p.allFinite() || !tau.allFinite() ||
      !beta.allFinite()) {
    clear(s);
    return false;
  }
  // the start-up tare; again after clear() (reset, or a refused sample: the bias is forgotten)
  if (params_.tare_time > 0.0 && !s.tared && s.tare_remaining == 0) {
    startTare(s, std::max(1, static_cast<int>(std::lround(params_.tare_time / dt_))));
    s.tare_settle = tare_settle_;  // r starts at 0: average only once it has reached the bias
  }
  const double dt = dt_;
  if (s.samples == 0) {
    s.r_raw.setZero();
  } else {
    // Momentum innovation over (t_{k-1}, t_k]: what tau and beta do not explain.
    s.delta = p - s.p_prev - dt * tau;
    if (s.samples == 1 || params_.quadrature == BetaQuadrature::kTrapezoid)
      s.delta -= (0.5 * dt) * (beta + s.beta_prev);
    else
      s.delta -= (dt / 12.0) * (5.0 * beta + 8.0 * s.beta_prev - s.beta_prev2);
    s.r_raw = decay_.cwiseProduct(s.r_raw) + input_.cwiseProduct(s.delta);
    if (!s.r_raw.allFinite()) {
      clear(s);
      return false;
    }
  }
  s.beta_prev2 = s.beta_prev;
  s.beta_prev = beta;
  s.p_prev = p;
  ++s.samples;

  if (s.tare_settle > 0) {
    --s.tare_settle;
  } else if (s.tare_remaining > 0) {
    s.tare_sum += s.r_raw;
    ++s.tare_count;
    if (--s.tare_remaining == 0) {
      s.bias = s.tare_sum / static_cast<double>(s.tare_count);
      s.tared = true;
    }
  }
  s.r = s.r_raw - s.bias;
  if (!s.r.allFinite()) {  // a tare over huge (finite) samples
    clear(s);
    return false;
  }
  return true;
}

bool ResidualObserver::delayedPoint(ResidualObserverState& s, const Eigen::Ref<const Eigen::VectorXd>& q) const {
  DelayedSample& d = s.delayed;
  if (d.count < 2 || q.size() != n_) return false;
  d.dq_c = (q - d.q2) / (2.0 * dt_);
  return true;
}

bool ResidualObserver::updateCentral(ResidualObserverState& s, const Eigen::Ref<const Eigen::VectorXd>& q,
                                     const Eigen::MatrixXd& M, const Eigen::Ref<const Eigen::VectorXd>& tau,
                                     const Eigen::Ref<const Eigen::VectorXd>& g,
                                     const Eigen::Ref<const Eigen::VectorXd>& Cdq_delayed) const {
  DelayedSample& d = s.delayed;
  if (q.size() != n_ || M.rows() != n_ || M.cols() != n_ || tau.size() != n_ || g.size() != n_) {
    clear(s);
    return false;
  }
  bool ok = true;
  // Sample k-1, with the lag-free central difference (q_k - q_{k-2}) / 2dt, paired with the
  // torque that acted over (t_{k-2}, t_{k-1}] and the gravity at q_{k-1}. M(q_{k-1}) is the
  // previous call's; only the Coriolis terms need the new velocity (the caller's Cdq_delayed).
  // C^T dq_c = M' dq_c - C dq_c (M' = C + C^T), M' by the central difference of M over the
  // samples of dq_c: (M(q_k) - M(q_{k-2})) / 2dt.
  if (d.count >= 2 && (Cdq_delayed.size() != n_ || !Cdq_delayed.allFinite())) {
    clear(s);
    return false;
  }
  if (d.count >= 2) {
    d.p.noalias() = d.M1 * d.dq_c;
    d.M2 = M - d.M2;  // (the old M(q_{k-2}) is not needed after this)
    d.beta.noalias() = d.M2 * d.dq_c;
    d.beta *= 1.0 / (2.0 * dt_);
    d.beta -= Cdq_delayed;
    d.beta -= d.g1;
    subtractFriction(d.dq_c, d.beta);
    ok = update(s, d.p, d.tau1, d.beta);
  }
  d.q2 = d.q1;
  d.q1 = q;
  d.M2 = d.M1;
  d.M1 = M;
  d.tau1 = tau;
  d.g1 = g;
  if (d.count < 2) ++d.count;
  return ok;
}

void ResidualObserver::startTare(ResidualObserverState& s, int samples) const {
  s.tare_sum.setZero();
  s.tare_count = 0;
  s.tare_settle = 0;
  s.tare_remaining = samples < 1 ? 1 : samples;
}

}  // namespace hfvc
