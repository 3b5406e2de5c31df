#include "hfvc/controller/hybrid_controller.hpp"

#include "hfvc/common/validation.hpp"

#include <Eigen/Eigenvalues>

#include <cmath>
#include <limits>

namespace hfvc {

HybridController::HybridController(int n, HybridControllerParams params, double dt, double observer_rate,
                                   bool include_gravity, const Eigen::VectorXd& q_lower,
                                   const Eigen::VectorXd& q_upper)
    : n_(n), dt_(dt), include_gravity_(include_gravity), params_(std::move(params)), X_(n, 3), Jpinv_(n, 3), q0_(n),
      a_(n), tau_(n), posture_(n) {
  if (n < 1) throw ConfigError("control: n must be >= 1 (got " + std::to_string(n) + ")");
  requireRange("dt", dt, 1e-5, 0.1, false, "s");
  params_.validate(n);
  if (params_.K_JL > 0.0) {  // the limits matter only to the joint-limit term
    if (q_lower.size() == 0 && q_upper.size() == 0)
      throw ConfigError("control.K_JL: a joint-limit gain > 0 needs the joint limits (got K_JL = " +
                        detail::str(params_.K_JL) + " 1/s^2 and no limits)");
    if (q_lower.size() != n || q_upper.size() != n)
      throw ConfigError("control.K_JL: the joint limits must have " + std::to_string(n) + " entries each (got " +
                        std::to_string(q_lower.size()) + " and " + std::to_string(q_upper.size()) + ")");
    for (int i = 0; i < n; ++i)
      if (!(q_lower[i] < q_upper[i]))  // an infinite limit is allowed: K_JL never acts on it
        throw ConfigError("control.K_JL: joint " + std::to_string(i + 1) + "'s limits must have lower < upper (got [" +
                          detail::str(q_lower[i]) + ", " + detail::str(q_upper[i]) + "] rad)");
    q_lower_ = q_lower;
    q_upper_ = q_upper;
  }
  has_posture_ = params_.K_JL > 0.0 || (params_.K_PN.array() != 0.0).any();
  kinematic_posture_ = has_posture_ && params_.posture_projection == PostureProjection::kKinematic;
  posture_.setZero();
  stiffness_filter_ = ContactStiffnessFilter::make(params_.stiffness, dt, observer_rate);  // checks observer_rate
  retention_time_ = 1.0 / params_.k_df + 1.0 / observer_rate;
}

void HybridController::reset(HybridControllerState& s, const Eigen::Ref<const Eigen::VectorXd>& q) const {
  s.e_nu.setZero();
  s.e_f_int = 0.0;
  resetContactStiffness(params_.stiffness, s.stiffness);
  if (s.q_N.size() != n_) s.q_N.resize(n_);
  s.q_N = q;
}

bool HybridController::inputsUsable(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                                    const Eigen::Ref<const Eigen::VectorXd>& dq, const Eigen::Matrix3d& R,
                                    const Eigen::Vector3d& F_hat, const ControlReference& ref,
                                    const HybridControllerState& s, const Eigen::Ref<Eigen::VectorXd>& tau) const {
  const auto& J = data.J_c;
  const bool sizes = q.size() == n_ && dq.size() == n_ && tau.size() == n_ && J.cols() == n_ && data.M.rows() == n_ &&
                     data.M.cols() == n_ && s.q_N.size() == n_;
  return sizes && q.allFinite() && dq.allFinite() && R.allFinite() && F_hat.allFinite() && std::isfinite(ref.F_d) &&
         ref.nu_d.allFinite() && ref.dnu_d.allFinite() && data.M.allFinite() && J.allFinite() &&
         data.xdot_c.allFinite() && data.dJc_dq.allFinite() && data.Cdq.allFinite() &&
         (!include_gravity_ || data.g.allFinite());
}

// Natural inertia at the contact, M_d = (J M^-1 J^T)^-1, and J^# = M^-1 J^T M_d.
bool HybridController::contactPseudoInverse(const RobotData& data, HybridControllerDiagnostics& diag) {
  const auto& J = data.J_c;
  X_ = J.transpose();
  data.M_llt.solveInPlace(X_);
  const Eigen::Matrix3d lambda_inv = J * X_;
  eig_.computeDirect(lambda_inv, Eigen::EigenvaluesOnly);  // closed form, ascending
  diag.lambda_min = eig_.eigenvalues()[0];
  if (!(diag.lambda_min >= params_.min_inverse_inertia)) return false;
  lambda_llt_.compute(lambda_inv);
  const Eigen::Matrix3d M_d = lambda_llt_.solve(Eigen::Matrix3d::Identity());
  Jpinv_.noalias() = X_ * M_d;
  if (kinematic_posture_) {
    // J J^T for P_k = I - J^T (J J^T)^-1 J. Its smallest eigenvalue is at least lambda_min(M)
    // times lambda_min above, so it is positive definite here; a failure is refused all the
    // same, before any state changes, as a singular contact is.
    jjt_llt_.compute(J * J.transpose());
    if (jjt_llt_.info() != Eigen::Success) return false;
  }
  return true;
}

// Velocity PI (20) with a clamped integral, frozen while the torque saturates (anti-windup).
Eigen::Vector2d HybridController::velocityLoop(const ControlReference& ref, bool hold_integral,
                                               HybridControllerState& s, HybridControllerDiagnostics& diag) const {
  const Eigen::Vector2d e_nu_dot = ref.nu_d - diag.nu;
  if (!hold_integral) s.e_nu += dt_ * e_nu_dot;
  diag.windup = false;
  for (int i = 0; i < 2; ++i) {
    if (std::abs(s.e_nu[i]) > params_.integral_limit) {
      s.e_nu[i] = std::copysign(params_.integral_limit, s.e_nu[i]);
      diag.windup = true;
    }
  }
  return ref.dnu_d + params_.K_nu.cwiseProduct(e_nu_dot) + params_.K_nu_i.cwiseProduct(s.e_nu);
}

// Force loop (19) along -w (into the human): stable sign, see header. Returns y_f''.
double HybridController::forceLoop(double f, bool hold_integral, HybridControllerState& s,
                                   HybridControllerDiagnostics& diag) const {
  const double yf_dot = -diag.tx_dot.z();
  diag.k_f_scale = updateContactStiffness(params_.stiffness, stiffness_filter_, s.stiffness, yf_dot, f, diag.e_f);
  diag.K_hat = params_.stiffness.enabled ? s.stiffness.K_hat : std::numeric_limits<double>::quiet_NaN();
  const double v_target =
      (diag.k_f_scale * params_.k_f * diag.e_f + diag.k_f_scale * params_.k_if * s.e_f_int) / params_.k_df;
  const double v_f = std::min(std::max(v_target, -params_.max_force_speed), params_.max_force_speed);
  double yf_acc = params_.k_df * (v_f - yf_dot);
  diag.force_speed_limited = v_f != v_target;
  // Contact retention: a back-off at speed v stops after about v (1/k_df + 1/K_I) (the loop's
  // time constant plus the estimate's lag), which must stay within the hand's indentation
  // |F_hat| / K_r. The brake is the max of two affine functions of y_f', so y_f'' stays
  // continuous. With k_r >= k_df it never wins while y_f' >= -v_r and v_f >= -v_r; from rest it
  // leaves (19) alone while k_r v_r >= k_df |v_f| (docs/method.md#retention).
  if (params_.retention_stiffness > 0.0) {
    const double v_r = f / (params_.retention_stiffness * retention_time_);
    const double brake = params_.retention_gain * (-v_r - yf_dot);
    if (brake > yf_acc) {
      yf_acc = brake;
      diag.force_speed_limited = true;
    }
  }
  // Force integral: conditional integration (not in large-signal events, not while saturated),
  // bounded so that its own speed target c k_if e_f_int / k_df stays within max_force_speed.
  if (params_.k_if > 0.0 && !diag.force_speed_limited && !hold_integral &&
      std::abs(diag.e_f) <= params_.stiffness.max_force_error) {
    const double bound = params_.k_df * params_.max_force_speed / (diag.k_f_scale * params_.k_if);
    s.e_f_int = std::min(std::max(s.e_f_int + dt_ * diag.e_f, -bound), bound);
  }
  return yf_acc;
}

bool HybridController::compute(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                               const Eigen::Ref<const Eigen::VectorXd>& dq,
                               const Eigen::Matrix3d& R, const Eigen::Vector3d& F_hat, const ControlReference& ref,
                               bool hold_integral, HybridControllerState& s, Eigen::Ref<Eigen::VectorXd> tau,
                               HybridControllerDiagnostics& diag) {
  if (!inputsUsable(data, q, dq, R, F_hat, ref, s, tau)) return false;
  if (!s.e_nu.allFinite()) s.e_nu.setZero();
  if (!contactPseudoInverse(data, diag)) return false;

  // Task-frame quantities.
  diag.tx_dot = R.transpose() * data.xdot_c;
  diag.nu = diag.tx_dot.head<2>();
  const double f = F_hat.norm();
  diag.e_f = ref.F_d - f;
  const Eigen::Vector2d nu_acc = velocityLoop(ref, hold_integral, s, diag);
  const double yf_acc = forceLoop(f, hold_integral, s, diag);
  diag.a_c << nu_acc, -yf_acc;

  // Cartesian acceleration of the contact point, world frame.
  // (R_t' tx_c' is neglected, as in the paper: docs/method.md#frame-rate)
  const auto& J = data.J_c;
  const Eigen::Vector3d x_acc = R * diag.a_c - data.dJc_dq;

  // a = J^# (x_acc - J q0) + q0,  q0 = -K_N dq + K_PN (q_N - q) + K_JL phi   (= J^# x_acc + P_c q0).
  // With the kinematic projection the posture terms go through P_k instead: a += P_k posture.
  Eigen::VectorXd& posture = kinematic_posture_ ? posture_ : q0_;  // where the K_PN and K_JL terms go
  if (kinematic_posture_) {
    q0_.noalias() = -params_.K_N.cwiseProduct(dq);
    posture_ = params_.K_PN.cwiseProduct(s.q_N - q);
  } else {
    q0_ = params_.K_PN.cwiseProduct(s.q_N - q) - params_.K_N.cwiseProduct(dq);
  }
  if (params_.K_JL > 0.0) {  // a spring off each limit a joint is within joint_limit_zone of
    const double z = params_.joint_limit_zone;
    for (int i = 0; i < n_; ++i) {
      const double push = std::max(0.0, z - (q[i] - q_lower_[i])) - std::max(0.0, z - (q_upper_[i] - q[i]));
      posture[i] += params_.K_JL * push;
    }
  }
  a_.noalias() = Jpinv_ * (x_acc - J * q0_);
  a_ += q0_;
  if (kinematic_posture_) {
    // P_k posture = posture - J^T (J J^T)^-1 J posture (J J^T factorized in contactPseudoInverse)
    const Eigen::Vector3d y = jjt_llt_.solve(J * posture_);
    a_ += posture_;
    a_.noalias() -= J.transpose() * y;
  }

  tau_.noalias() = data.M * a_;
  tau_ += data.Cdq;
  if (include_gravity_) tau_ += data.g;
  tau_.noalias() -= J.transpose() * F_hat;
  if (!tau_.allFinite()) {  // overflow somewhere: refuse, and carry nothing to the next cycle
    reset(s, s.q_N);
    return false;
  }
  tau = tau_;
  return true;
}

}  // namespace hfvc
