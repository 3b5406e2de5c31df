#include "hfvc/observer/residual_observer.hpp"

#include "hfvc/common/validation.hpp"

#include <cmath>

namespace hfvc {

void ResidualObserverParams::validate(int n) const {
  requirePositiveVector("observer.K_I", K_I, n, "1/s", 1e4);
  requireRange("observer.dt", dt, 0.0, 0.1, true, "s");
}

ResidualObserver::ResidualObserver(int n, ResidualObserverParams params) : n_(n), params_(std::move(params)) {
  if (n < 1) throw ConfigError("observer: n must be >= 1 (got " + std::to_string(n) + ")");
  params_.validate(n);
  a_ = (-params_.K_I * params_.dt).array().exp().matrix();
  b_ = ((1.0 - a_.array()) / params_.dt).matrix();
}

ResidualObserverState ResidualObserver::makeState() const {
  ResidualObserverState s;
  s.r = s.r_raw = s.bias = s.p_prev = s.beta_prev = s.beta_prev2 = s.delta = s.tare_sum = Eigen::VectorXd::Zero(n_);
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
  s.tared = false;
}

bool ResidualObserver::update(ResidualObserverState& s, const Eigen::Ref<const Eigen::VectorXd>& p,
                              const Eigen::Ref<const Eigen::VectorXd>& tau,
                              const Eigen::Ref<const Eigen::VectorXd>& beta) const {
  if (p.size() != n_ || tau.size() != n_ || beta.size() != n_ || !p.allFinite() || !tau.allFinite() ||
      !beta.allFinite()) {
    clear(s);
    return false;
  }
  const double dt = params_.dt;
  if (s.samples == 0) {
    s.r_raw.setZero();
  } else {
    // Momentum innovation over (t_{k-1}, t_k]: what tau and beta do not explain.
    s.delta = p - s.p_prev - dt * tau;
    if (s.samples == 1 || params_.quadrature == BetaQuadrature::kTrapezoid)
      s.delta -= (0.5 * dt) * (beta + s.beta_prev);
    else
      s.delta -= (dt / 12.0) * (5.0 * beta + 8.0 * s.beta_prev - s.beta_prev2);
    s.r_raw = a_.cwiseProduct(s.r_raw) + b_.cwiseProduct(s.delta);
    if (!s.r_raw.allFinite()) {
      clear(s);
      return false;
    }
  }
  s.beta_prev2 = s.beta_prev;
  s.beta_prev = beta;
  s.p_prev = p;
  ++s.samples;

  if (s.tare_remaining > 0) {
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

void ResidualObserver::startTare(ResidualObserverState& s, int samples) const {
  s.tare_sum.setZero();
  s.tare_count = 0;
  s.tare_remaining = samples < 1 ? 1 : samples;
}

}  // namespace hfvc
