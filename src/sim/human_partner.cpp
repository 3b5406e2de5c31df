#include "hfvc/sim/human_partner.hpp"

#include "hfvc/common/validation.hpp"

#include <Eigen/Geometry>

#include <cmath>

namespace hfvc::sim {

void HumanParams::validate(const std::string& prefix) const {
  if (!direction.allFinite() || direction.norm() < 1e-9)
    throw ConfigError(prefix + "direction: must be a finite, non-zero 3-vector (got [" + std::to_string(direction.x()) + ", " +
                      std::to_string(direction.y()) + ", " + std::to_string(direction.z()) + "])");
  requireRange(prefix + "stiffness", stiffness, 50.0, 1e4, false, "N/m");
  requireRange(prefix + "damping", damping, 0.0, 200.0, false, "N s/m");
  requireRange(prefix + "tangential_stiffness", tangential_stiffness, 0.0, 1e4, false, "N/m");
  requireRange(prefix + "friction", friction, 0.0, 2.0, false);
  requireRange(prefix + "tangential_lag", tangential_lag, 0.0, 10.0, true, "s");
  requireRange(prefix + "t_approach", t_approach, 0.0, 1e4, false, "s");
  requireRange(prefix + "approach_time", approach_time, 0.0, 100.0, true, "s");
  requireRange(prefix + "approach_gap", approach_gap, 0.0, 1.0, true, "m");
  requireRange(prefix + "push_force", push_force, 0.0, 200.0, true, "N");
  requireRange(prefix + "push_time", push_time, 0.0, 100.0, true, "s");
  requireRange(prefix + "t_extra_push", t_extra_push, t_approach + approach_time + push_time, 1e4, false, "s");
  requireRange(prefix + "extra_push_depth", extra_push_depth, 0.0, 0.2, false, "m");
  requireRange(prefix + "extra_push_time", extra_push_time, 0.0, 100.0, true, "s");
  if (extra_pushes < 1 || extra_pushes > 10)
    throw ConfigError(prefix + "extra_pushes: must be an integer in [1, 10] (got " + std::to_string(extra_pushes) + ")");
  requireRange(prefix + "extra_push_interval", extra_push_interval, 0.0, 100.0, true, "s");
  requireRange(prefix + "t_release", t_release, t_extra_push, 1e4, true, "s");
  requireRange(prefix + "release_time", release_time, 0.0, 100.0, true, "s");
  requireRange(prefix + "release_distance", release_distance, 0.0, 1.0, true, "m");
  requireRange(prefix + "direction_wander", direction_wander, 0.0, 30.0, false, "deg");
  requireRange(prefix + "wander_frequency", wander_frequency, 0.0, 100.0, false, "Hz");
  requireRange(prefix + "tremor_amplitude", tremor_amplitude, 0.0, 0.01, false, "m");
  requireRange(prefix + "tremor_frequency", tremor_frequency, 0.0, 100.0, false, "Hz");
}

HumanPartner::HumanPartner(HumanParams params) : p_(std::move(params)) {
  p_.validate();
  d0_ = p_.direction.normalized();
  const Eigen::Vector3d a = std::abs(d0_.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  e1_ = (a - a.dot(d0_) * d0_).normalized();
  e2_ = d0_.cross(e1_);
  std::mt19937 rng(p_.seed);
  phase_ = std::uniform_real_distribution<double>(0.0, 2.0 * M_PI)(rng);
}

void HumanPartner::reset(const Eigen::Vector3d& x0) {
  x0_ = x0;
  tangential_ = x0;
  started_ = false;
  anchored_ = pushing_ = false;
  push_start_force_ = 0.0;
  t_last_ = 0.0;
  hand_n_ = -p_.approach_gap;
}

Eigen::Vector3d HumanPartner::direction(double t) const {
  const double a = std::tan(p_.direction_wander * M_PI / 180.0);
  const double w = 2.0 * M_PI * p_.wander_frequency;
  return (d0_ + a * (std::sin(w * t + phase_) * e1_ + std::sin(0.73 * w * t + 2.0 * phase_) * e2_)).normalized();
}

namespace {
double smoothstep(double s) {
  s = std::min(std::max(s, 0.0), 1.0);
  return s * s * (3.0 - 2.0 * s);
}
}  // namespace

double HumanPartner::offset(double t) const {
  double off = 0.0;
  for (int k = 0; k < p_.extra_pushes; ++k)
    off += p_.extra_push_depth * smoothstep((t - p_.t_extra_push - k * p_.extra_push_interval) / p_.extra_push_time);
  off -= (p_.extra_pushes * p_.extra_push_depth + p_.release_distance) * smoothstep((t - p_.t_release) / p_.release_time);
  return off;
}

Eigen::Vector3d HumanPartner::force(double t, const Eigen::Vector3d& x, const Eigen::Vector3d& xd) {
  const double dt = started_ ? std::max(t - t_last_, 0.0) : 0.0;
  started_ = true;
  t_last_ = t;
  if (p_.arrives_late) {
    if (t < p_.t_approach) return Eigen::Vector3d::Zero();  // not there yet
    if (!anchored_) {  // placed where the point is now, approach_gap away
      x0_ = tangential_ = x;
      anchored_ = true;
    }
  }
  const Eigen::Vector3d d = direction(t);
  // the hand's tangential position follows the contact point with a first-order lag
  tangential_ += (1.0 - std::exp(-dt / p_.tangential_lag)) * (x - tangential_);
  // the hand's position along the push direction
  const double t_push = p_.t_approach + p_.approach_time;
  const double x_n = (x - x0_).dot(d0_);
  if (t < t_push) {  // approach: close the gap
    hand_n_ = -p_.approach_gap * (1.0 - smoothstep((t - p_.t_approach) / p_.approach_time));
  } else if (t < t_push + p_.push_time) {  // push: press until push_force is felt
    if (p_.arrives_late && !pushing_) {  // a moving point may already be in the hand: ramp from there
      push_start_force_ = std::max(0.0, p_.stiffness * (hand_n_ - x_n));
      pushing_ = true;
    }
    const double f0 = p_.arrives_late ? push_start_force_ : 0.0;
    const double f_target = f0 + (p_.push_force - f0) * smoothstep((t - t_push) / p_.push_time);
    hand_n_ = x_n + f_target / p_.stiffness;
  }  // afterwards the hand holds hand_n_
  const double tremor = p_.tremor_amplitude * std::sin(2.0 * M_PI * p_.tremor_frequency * t);
  const Eigen::Vector3d t_off = tangential_ - x0_;
  h_ = x0_ + (t_off - t_off.dot(d) * d) + (hand_n_ + offset(t) + tremor) * d;
  const double delta = (h_ - x).dot(d);
  if (delta <= 0.0) return Eigen::Vector3d::Zero();
  const double fn = std::max(0.0, p_.stiffness * delta - p_.damping * xd.dot(d));
  Eigen::Vector3d ft = p_.tangential_stiffness * ((h_ - x) - delta * d);
  const double cap = p_.friction * fn;
  if (ft.norm() > cap) ft *= cap / ft.norm();
  return fn * d + ft;
}

}  // namespace hfvc::sim
