#include "hfvc/pipeline.hpp"

#include "hfvc/common/validation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace hfvc {

void HoldParams::validate(int n) const {
  requirePositiveVector("hold.K_p", K_p, n, "1/s^2", 1e5);
  requirePositiveVector("hold.K_d", K_d, n, "1/s", 1e4);
  requireRange("hold.K_brake", K_brake, 0.0, 1e4, true, "1/s");
}

void InputBounds::validate() const {
  requireRange("input_bounds.position_margin", position_margin, 0.0, 10.0, false, "rad");
  requireRange("input_bounds.velocity_factor", velocity_factor, 0.0, 100.0, true);
  requireRange("input_bounds.torque_factor", torque_factor, 0.0, 100.0, true);
}

PipelineParams PipelineParams::defaults(int n) {
  PipelineParams p;
  p.observer.K_I = Eigen::VectorXd::Constant(n, 50.0);
  p.control.K_N = Eigen::VectorXd::Constant(n, 15.0);
  p.hold.K_p = Eigen::VectorXd::Constant(n, 2500.0);
  p.hold.K_d = Eigen::VectorXd::Constant(n, 100.0);
  return p;
}

HybridControllerParams PipelineParams::controllerParams() const {
  HybridControllerParams c = control;
  c.dt = dt;
  c.include_gravity = !robot_compensates_gravity;
  // |F_hat| lags the contact force by the residual's filter; the stiffness fit lags y_f' alike
  if (observer.K_I.size() > 0) c.stiffness.observer_rate = observer.K_I.minCoeff();
  return c;
}

void PipelineParams::validate(int n) const {
  requireRange("dt", dt, 1e-5, 0.1, false, "s");
  observer.validate(n);  // first: controllerParams() reads K_I
  estimator.validate();
  frame.validate();
  controllerParams().validate(n);
  supervisor.validate();
  hold.validate(n);
  requireRange("tare_time", tare_time, 0.0, 60.0, false, "s");
  requireRange("contact_max_distance", contact_max_distance, 0.0, 1.0, true, "m");
  requireRange("max_desired_force", max_desired_force, 0.0, supervisor.max_force - 1e-9, true, "N");
  requireRange("min_engage_sigma", min_engage_sigma, 0.0, 1.0, true, "m");
  input_bounds.validate();
  if (contact_fixes < 0 || contact_fixes > 1000000)
    throw ConfigError("contact_fixes: must be an integer in [0, 1000000] (got " + std::to_string(contact_fixes) + ")");
  requireRange("contact_gap", contact_gap, 0.0, 60.0, true, "s");
}

const char* toString(EngageBlocker b) {
  switch (b) {
    case EngageBlocker::kNone: return "none";
    case EngageBlocker::kObserverNotReady: return "observer_not_ready";
    case EngageBlocker::kNoContact: return "no_contact";
    case EngageBlocker::kContactStale: return "contact_stale";
    case EngageBlocker::kIllConditioned: return "ill_conditioned";
    case EngageBlocker::kNoFrame: return "no_frame";
    case EngageBlocker::kNearJointLimit: return "near_joint_limit";
  }
  return "unknown";
}

void Measurements::resize(int n) {
  q = dq = tau_msr = g_robot = Eigen::VectorXd::Zero(n);
}

namespace {
PipelineParams synced(PipelineParams p, int n) {
  p.observer.dt = p.supervisor.dt = p.dt;
  p.validate(n);
  p.control = p.controllerParams();
  return p;
}
}  // namespace

Pipeline::Pipeline(const RobotModel& model, PipelineParams params)
    : model_(model),
      params_(synced(std::move(params), model.n())),
      // C and C^T dq only where the residual uses them at this sample; g only where it is not
      // the robot's (reported and compensated by the robot)
      dynamics_{params_.observer_velocity == ObserverVelocity::kMeasured,
                !params_.use_robot_gravity || !params_.robot_compensates_gravity},
      data_(model),
      observer_(model.n(), params_.observer),
      estimator_(model.n(), params_.estimator),
      frame_(params_.frame),
      controller_(model.n(), params_.control),
      supervisor_(params_.supervisor),
      obs_state_(observer_.makeState()) {
  const int n = model.n();
  out_.tau = Eigen::VectorXd::Zero(n);
  tau_in_ = beta_ = g_used_ = q_hold_ = acc_ = tau_applied_prev_ = Eigen::VectorXd::Zero(n);
  q_h1_ = q_h2_ = tau_h1_ = g_h1_ = dq_c_ = p_c_ = Eigen::VectorXd::Zero(n);
  M_h1_ = Eigen::MatrixXd::Zero(n, n);
  fix_mean_ = Eigen::Matrix3Xd::Zero(3, n);
  fix_count_ = Eigen::VectorXd::Zero(n);
  controller_.reset(ctrl_state_, Eigen::VectorXd::Zero(n));  // sizes the state once
}

void Pipeline::reset() noexcept {
  observer_.clear(obs_state_);  // the tare runs again on the next update()
  controller_.reset(ctrl_state_, q_hold_);
  supervisor_.reset(sup_state_);
  frame_state_ = TaskFrameState{};
  has_hold_ = false;
  history_ = 0;
  contact_age_ = 0.0;
  tau_applied_prev_.setZero();
  g_used_.setZero();
  clearContactMean();
  last_fix_age_ = std::numeric_limits<double>::infinity();
  Eigen::VectorXd tau = std::move(out_.tau);
  out_ = PipelineOutput{};
  out_.tau = std::move(tau);
  out_.tau.setZero();
}

void Pipeline::clearContactMean() noexcept {
  fix_count_.setZero();
  mean_link_ = 0;
}

void Pipeline::addContactFix(const ContactPoint& c) noexcept {
  const int k = c.link - 1;
  fix_count_[k] += 1.0;
  if (fix_count_[k] == 1.0) {
    fix_mean_.col(k) = c.p_link;
  } else {
    const double weight = 1.0 / std::min(fix_count_[k], static_cast<double>(params_.contact_fixes));
    fix_mean_.col(k) += weight * (c.p_link - fix_mean_.col(k));
  }
  if (mean_link_ == 0 || fix_count_[k] > fix_count_[mean_link_ - 1]) mean_link_ = c.link;
}

namespace {
/// the bound on |x| from a model limit (0 or infinite: no limit given)
double bound(double factor, double limit) {
  return limit > 0.0 && std::isfinite(limit) ? factor * limit : InputBounds::kUnboundedLimit;
}
}  // namespace

StopReason Pipeline::checkInputs(const Measurements& m, const ControlReference& ref) const {
  const Eigen::Index n = model_.n();
  const bool measured_tau = params_.observer_torque == ObserverTorque::kMeasured;
  if (m.q.size() != n || m.dq.size() != n || (measured_tau && m.tau_msr.size() != n) ||
      (params_.use_robot_gravity && m.g_robot.size() != n))
    return StopReason::kImplausibleInput;
  if (!m.q.allFinite() || !m.dq.allFinite() || (measured_tau && !m.tau_msr.allFinite()) ||
      (params_.use_robot_gravity && !m.g_robot.allFinite()))
    return StopReason::kNonFinite;
  if (!std::isfinite(ref.F_d) || !ref.nu_d.allFinite() || !ref.dnu_d.allFinite()) return StopReason::kNonFinite;
  if (!(ref.F_d > 0.0)) return StopReason::kInvalidReference;
  const InputBounds& b = params_.input_bounds;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double tau_bound = bound(b.torque_factor, model_.torqueLimit()[i]);
    if (m.q[i] < model_.positionLower()[i] - b.position_margin || m.q[i] > model_.positionUpper()[i] + b.position_margin ||
        std::abs(m.dq[i]) > bound(b.velocity_factor, model_.velocityLimit()[i]) ||
        (measured_tau && std::abs(m.tau_msr[i]) > tau_bound) ||
        (params_.use_robot_gravity && std::abs(m.g_robot[i]) > bound(1.0, model_.torqueLimit()[i])))
      return StopReason::kImplausibleInput;
  }
  if (m.contact_valid) {
    if (m.contact.link < 1 || m.contact.link > n || !m.contact.p_link.allFinite() || !(m.contact_age >= 0.0) ||
        !std::isfinite(m.contact_age))
      return StopReason::kInvalidContact;
    // a point off the link's surface (when the model has its geometry)
    const double d = model_.distanceToLinkSurface(m.contact.link, m.contact.p_link);
    if (std::isfinite(d) && std::abs(d) > params_.contact_max_distance) return StopReason::kInvalidContact;
  }
  return StopReason::kNone;
}

const PipelineOutput& Pipeline::fault(StopReason why) noexcept {
  supervisor_.fault(sup_state_, why);
  out_.mode_changed = sup_state_.entered;
  out_.mode = sup_state_.mode;
  out_.stop_reason = sup_state_.stop_reason;
  out_.tau.setZero();
  out_.torque_saturated = false;
  tau_applied_prev_.setZero();
  if (params_.robot_compensates_gravity && g_used_.allFinite()) tau_applied_prev_ = g_used_;
  has_hold_ = false;  // kFault holds the posture of the next valid cycle
  clearContactMean();  // the touch is over
  return out_;
}

void Pipeline::holdTorque(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq) {
  acc_ = -params_.hold.K_p.cwiseProduct(q - q_hold_) - params_.hold.K_d.cwiseProduct(dq);
  out_.tau.noalias() = data_.M * acc_;
  out_.tau += data_.Cdq;
  if (!params_.robot_compensates_gravity) out_.tau += data_.g;
}

void Pipeline::brakeTorque(const Eigen::Ref<const Eigen::VectorXd>& dq) {
  acc_ = -params_.hold.K_brake * dq;
  out_.tau.noalias() = data_.M * acc_;
  out_.tau += data_.Cdq;
  if (!params_.robot_compensates_gravity) out_.tau += data_.g;
}

const PipelineOutput& Pipeline::update(const Measurements& meas, const ControlReference& ref) noexcept {
  out_.mode_changed = false;
  out_.torque_saturated = false;

  if (const StopReason why = checkInputs(meas, ref); why != StopReason::kNone) return fault(why);
  const auto& q = meas.q;
  const auto& dq = meas.dq;

  // ---- model ----
  // Central-difference residual: C^T dq at sample k-1 first, into the same workspace (the
  // request below leaves C and C^T dq alone, so they stay those of k-1; one Pinocchio data).
  const bool central = params_.observer_velocity == ObserverVelocity::kCentralDifference;
  if (central && history_ >= 2) {
    dq_c_ = (q - q_h2_) / (2.0 * params_.dt);
    computeCoriolis(model_, data_, q_h1_, dq_c_);
  }
  computeDynamics(model_, data_, q, dq, dynamics_);

  // ---- observer ----
  g_used_ = params_.use_robot_gravity ? meas.g_robot : data_.g;
  if (params_.observer_torque == ObserverTorque::kMeasured)
    tau_in_ = meas.tau_msr;  // torque over (t_{k-1}, t_k]
  else
    tau_in_ = tau_applied_prev_;
  // the start-up tare; again after reset(), or after the observer refused a sample (it then
  // forgets its bias)
  if (params_.tare_time > 0.0 && !obs_state_.tared && obs_state_.tare_remaining == 0)
    observer_.startTare(obs_state_, std::max(1, static_cast<int>(std::lround(params_.tare_time / params_.dt))));
  if (params_.observer_velocity == ObserverVelocity::kMeasured) {
    beta_ = data_.CTdq - g_used_;
    observer_.update(obs_state_, data_.p, tau_in_, beta_);
  } else {
    // Sample k-1, with the lag-free central difference (q_k - q_{k-2}) / 2dt, paired with the
    // torque that acted over (t_{k-2}, t_{k-1}] and the gravity at q_{k-1}. M(q_{k-1}) is the
    // previous cycle's; only the Coriolis terms need the new velocity (computed before the model).
    if (history_ >= 2) {
      p_c_.noalias() = M_h1_ * dq_c_;
      beta_ = data_.CTdq - g_h1_;  // at (q_{k-1}, dq_c), computed above
      observer_.update(obs_state_, p_c_, tau_h1_, beta_);
    }
    q_h2_ = q_h1_;
    q_h1_ = q;
    M_h1_ = data_.M;
    tau_h1_ = tau_in_;
    g_h1_ = g_used_;
    if (history_ < 2) ++history_;
  }
  const bool observer_ready = params_.tare_time <= 0.0 || obs_state_.tared;

  // ---- contact point: the mean of the touch's camera fixes (link frame), kept while engaged or
  // stopping; with contact_fixes = 0 the paper's: latched while engaged, else the latest fix ----
  const bool latched = sup_state_.mode == Mode::kEngaged || sup_state_.mode == Mode::kStopping;
  if (params_.contact_fixes > 0 && meas.contact_valid) {
    // a new fix: its age restarted (a caller that always reports 0 adds every cycle, which
    // weights each fix by how long it was held)
    const bool new_fix = !(meas.contact_age > last_fix_age_);
    if (new_fix) {
      // the time since the previous fix, as counted last cycle: a long gap while not engaged
      // means the hand left, and this fix starts a new touch
      if (!latched && contact_age_ + params_.dt > params_.contact_gap) clearContactMean();
      addContactFix(meas.contact);
    }
  }
  last_fix_age_ = meas.contact_valid ? meas.contact_age : std::numeric_limits<double>::infinity();
  out_.contact_available = latched || meas.contact_valid;
  if (out_.contact_available) {
    if (params_.contact_fixes > 0 && mean_link_ > 0)
      out_.contact = ContactPoint{mean_link_, fix_mean_.col(mean_link_ - 1)};
    else
      out_.contact = latched ? latched_ : meas.contact;
  }

  // ---- estimator ----
  if (out_.contact_available) {
    computeContactKinematics(model_, data_, out_.contact);
    estimator_.estimate(data_.J_c, obs_state_.r, out_.force);
    out_.x_c = data_.x_c;
    out_.xdot_c = data_.xdot_c;
  } else {
    out_.force = ForceEstimate{};
  }

  // ---- frame ----
  out_.frame_status = frame_.update(frame_state_, out_.force.F, out_.R);

  // ---- limits: F_d cap, joint position and speed ----
  ref_ = ref;
  out_.F_d_capped = ref.F_d > params_.max_desired_force;
  if (out_.F_d_capped) ref_.F_d = params_.max_desired_force;
  out_.F_d = ref_.F_d;
  double margin = std::numeric_limits<double>::infinity(), speed_ratio = 0.0;
  const Eigen::VectorXd &q_lo = model_.positionLower(), &q_hi = model_.positionUpper(), &dq_hi = model_.velocityLimit();
  for (Eigen::Index i = 0; i < q.size(); ++i) {
    margin = std::min({margin, q_hi[i] - q[i], q[i] - q_lo[i]});
    if (dq_hi[i] > 0.0) speed_ratio = std::max(speed_ratio, std::abs(dq[i]) / dq_hi[i]);
  }
  out_.joint_margin = margin;
  // camera fix age: the caller's, or counted here while it reports no fix
  contact_age_ = meas.contact_valid ? meas.contact_age : contact_age_ + params_.dt;

  // ---- why not engage ----
  const auto& sp = params_.supervisor;
  if (!observer_ready)
    out_.engage_blocker = EngageBlocker::kObserverNotReady;
  else if (!out_.contact_available)
    out_.engage_blocker = EngageBlocker::kNoContact;
  else if (!(contact_age_ <= sp.camera_timeout))
    out_.engage_blocker = EngageBlocker::kContactStale;
  else if (out_.force.rank < 3 || !(out_.force.sigma_min() >= params_.min_engage_sigma))
    out_.engage_blocker = EngageBlocker::kIllConditioned;
  else if (out_.frame_status == FrameStatus::kNoFrame)
    out_.engage_blocker = EngageBlocker::kNoFrame;
  else if (!(margin >= sp.min_joint_margin))
    out_.engage_blocker = EngageBlocker::kNearJointLimit;
  else
    out_.engage_blocker = EngageBlocker::kNone;

  // ---- supervisor ----
  SupervisorInput in;
  in.force = out_.force.norm();
  in.F_d = ref_.F_d;
  in.can_engage = out_.engage_blocker == EngageBlocker::kNone;
  in.law_ok = true;
  in.contact_speed = out_.contact_available ? data_.xdot_c.norm() : 0.0;
  in.joint_speed = dq.cwiseAbs().maxCoeff();
  in.joint_margin = margin;
  in.joint_speed_ratio = speed_ratio;
  in.contact_age = contact_age_;
  in.inputs_finite = true;
  const Mode mode = supervisor_.step(sup_state_, in);
  if (sup_state_.entered) {
    out_.mode_changed = true;
    if (mode == Mode::kEngaged) {
      latched_ = out_.contact;
      controller_.reset(ctrl_state_, q);  // posture reference: q at engagement
    }
    if (mode == Mode::kIdle || mode == Mode::kHold) has_hold_ = false;
    if (mode == Mode::kHold || mode == Mode::kFault) clearContactMean();  // the touch is over
  }
  if (!has_hold_) {
    q_hold_ = q;
    has_hold_ = true;
  }

  // ---- controller ----
  switch (mode) {
    case Mode::kEngaged: {
      const bool ok = out_.frame_status != FrameStatus::kNoFrame &&
                      controller_.compute(data_, q, dq, out_.R, out_.force.F, ref_, ctrl_state_, out_.tau, out_.control);
      if (!ok) {  // singular contact or lost frame: brake now, the supervisor stops next cycle
        brakeTorque(dq);
        SupervisorInput stop = in;
        stop.law_ok = false;
        supervisor_.step(sup_state_, stop);
        out_.mode_changed = true;
      }
      break;
    }
    case Mode::kStopping:
      brakeTorque(dq);
      break;
    case Mode::kIdle:
    case Mode::kHold:
    case Mode::kFault:  // inputs are valid again: hold the posture found (captured above)
      holdTorque(q, dq);
      break;
  }
  out_.mode = sup_state_.mode;
  out_.stop_reason = sup_state_.stop_reason;

  // ---- torque limits: the total joint torque (with the robot's gravity term) stays inside;
  // a non-finite torque is a fault, never a number to clip ----
  if (!out_.tau.allFinite()) return fault(StopReason::kNonFiniteTorque);
  const Eigen::VectorXd& lim = model_.torqueLimit();
  const bool add_g = params_.robot_compensates_gravity;
  for (Eigen::Index i = 0; i < out_.tau.size(); ++i) {
    const double gi = add_g ? g_used_[i] : 0.0;
    const double hi = lim[i] - gi, lo = -lim[i] - gi;
    if (out_.tau[i] > hi || out_.tau[i] < lo) {
      out_.tau[i] = std::min(std::max(out_.tau[i], lo), hi);
      out_.torque_saturated = true;
    }
  }
  ctrl_state_.hold_integral = out_.torque_saturated;  // anti-windup for the next cycle
  tau_applied_prev_ = out_.tau;
  if (add_g) tau_applied_prev_ += g_used_;
  return out_;
}

}  // namespace hfvc
