#include "hfvc/pipeline.hpp"

#include "hfvc/common/validation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace hfvc {

void Measurements::resize(int n) {
  q = dq = tau_msr = g_robot = Eigen::VectorXd::Zero(n);
}

namespace {
const PipelineParams& validated(PipelineParams& p, int n, double dt) {
  requireRange("dt", dt, 1e-5, 0.1, false, "s");
  p.observer.friction.fillEmpty(n);
  p.validate(n);
  return p;
}
}  // namespace

Pipeline::Pipeline(const RobotModel& model, PipelineParams params, double dt)
    : model_(model),
      params_(validated(params, model.n(), dt)),
      dt_(dt),
      // C and C^T dq only where the residual uses them at this sample; g only where it is not
      // the robot's (reported and compensated by the robot)
      dynamics_{params_.observer.velocity == ObserverVelocity::kMeasured,
                !params_.observer.use_robot_gravity || !params_.robot_compensates_gravity},
      data_(model),
      observer_(model.n(), params_.observer, dt),
      gravity_fit_(model.n(), params_.observer.gravity_fit),
      estimator_(model.n(), params_.estimator),
      frame_(params_.frame),
      // |F_hat| lags the contact force by the residual's filter; the stiffness fit lags y_f' alike
      controller_(model.n(), params_.control, dt, params_.observer.gain.minCoeff(), !params_.robot_compensates_gravity,
                  model.positionLower(), model.positionUpper()),
      supervisor_(params_.supervisor, dt),
      obs_state_(observer_.makeState()),
      fit_state_(gravity_fit_.makeState()) {
  if (params_.localization.source != ContactSource::kCamera)
    localizer_.emplace(model, params_.localization.proprioceptive);
  const int n = model.n();
  out_.tau = Eigen::VectorXd::Zero(n);
  tau_in_ = beta_ = cdq_delayed_ = g_used_ = g_residual_ = q_hold_ = q_brake_ = acc_ = tau_applied_prev_ = Eigen::VectorXd::Zero(n);
  // >= 0: the rule hold.brake_gain <= hold.damping (validated above)
  brake_lead_ = ((params_.hold.damping.array() - params_.hold.brake_gain) / params_.hold.stiffness.array()).matrix();
  fixes_.resize(n);
  camera_fixes_.resize(n);
  controller_.reset(ctrl_state_, Eigen::VectorXd::Zero(n));  // sizes the state once
}

void Pipeline::reset() noexcept {
  observer_.clear(obs_state_);  // the tare runs again on the next update()
  gravity_fit_.clear(fit_state_);  // and the gravity fit after it
  fit_pending_ = true;
  controller_.reset(ctrl_state_, q_hold_);
  supervisor_.reset(sup_state_);
  frame_state_ = TaskFrameState{};
  has_hold_ = false;
  has_brake_ = false;
  saturated_prev_ = false;
  contact_age_ = 0.0;
  tau_applied_prev_.setZero();
  g_used_.setZero();
  clearContactMean();
  last_fix_age_ = std::numeric_limits<double>::infinity();
  localizer_state_ = ProprioceptiveLocalizerState{};
  has_camera_fix_ = false;
  camera_fix_age_ = 0.0;
  last_camera_age_ = std::numeric_limits<double>::infinity();
  Eigen::VectorXd tau = std::move(out_.tau);
  out_ = PipelineOutput{};
  out_.tau = std::move(tau);
  out_.tau.setZero();
}

const PipelineOutput& Pipeline::update(const Measurements& meas, const ControlReference& ref) noexcept {
  out_.mode_changed = false;
  out_.torque_saturated = false;
  if (const StopReason why = checkInputs(meas, ref); why != StopReason::kNone) return fault(why);
  updateResidual(meas);
  updateContact(meas);
  estimateForce();
  const Mode mode = supervise(meas, ref);
  commandTorque(mode, meas);
  // a non-finite torque is a fault, never a number to clip
  if (!out_.tau.allFinite()) return fault(StopReason::kNonFiniteTorque);
  limitTorque();
  return out_;
}

// ---------------------------------------------------------------- inputs

namespace {
/// the bound on |x| from a model limit (0 or infinite: no limit given)
double bound(double factor, double limit) {
  return limit > 0.0 && std::isfinite(limit) ? factor * limit : InputBounds::kUnboundedLimit;
}
}  // namespace

StopReason Pipeline::checkInputs(const Measurements& m, const ControlReference& ref) const {
  const Eigen::Index n = model_.n();
  const bool measured_tau = params_.observer.torque == ObserverTorque::kMeasured;
  const bool robot_g = params_.observer.use_robot_gravity;
  if (m.q.size() != n || m.dq.size() != n || (measured_tau && m.tau_msr.size() != n) ||
      (robot_g && m.g_robot.size() != n))
    return StopReason::kImplausibleInput;
  if (!m.q.allFinite() || !m.dq.allFinite() || (measured_tau && !m.tau_msr.allFinite()) ||
      (robot_g && !m.g_robot.allFinite()))
    return StopReason::kNonFinite;
  if (!std::isfinite(ref.F_d) || !ref.nu_d.allFinite() || !ref.dnu_d.allFinite()) return StopReason::kNonFinite;
  if (!(ref.F_d > 0.0)) return StopReason::kInvalidReference;
  const InputBounds& b = params_.input_bounds;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double tau_bound = bound(b.torque_factor, model_.torqueLimit()[i]);
    if (m.q[i] < model_.positionLower()[i] - b.position_margin || m.q[i] > model_.positionUpper()[i] + b.position_margin ||
        std::abs(m.dq[i]) > bound(b.velocity_factor, model_.velocityLimit()[i]) ||
        (measured_tau && std::abs(m.tau_msr[i]) > tau_bound) ||
        (robot_g && std::abs(m.g_robot[i]) > bound(1.0, model_.torqueLimit()[i])))
      return StopReason::kImplausibleInput;
  }
  if (m.contact_valid && params_.localization.source != ContactSource::kProprioceptive) {  // (unused then)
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
  out_.localization_used = false;
  saturated_prev_ = false;
  tau_applied_prev_.setZero();
  if (params_.robot_compensates_gravity && g_used_.allFinite()) tau_applied_prev_ = g_used_;
  has_hold_ = false;  // kFault holds the posture of the next valid cycle
  clearContactMean();  // the touch is over
  return out_;
}

// ---------------------------------------------------------------- model and observer

void Pipeline::updateResidual(const Measurements& meas) noexcept {
  const auto& q = meas.q;
  // Central-difference residual: C dq at sample k-1 first (one Pinocchio workspace, which the
  // cycle's computeDynamics then overwrites); the observer forms C^T dq from it and M.
  const bool central = params_.observer.velocity == ObserverVelocity::kCentralDifference;
  if (central && observer_.delayedPoint(obs_state_, q))
    computeCoriolisProduct(model_, data_, obs_state_.delayed.q1, obs_state_.delayed.dq_c, cdq_delayed_);
  computeDynamics(model_, data_, q, meas.dq, dynamics_);

  g_used_ = params_.observer.use_robot_gravity ? meas.g_robot : data_.g;
  // the gravity the model lacks, as fitted at the tare pose: its change since then
  g_residual_ = g_used_;
  if (fit_state_.fitted) {
    if (params_.observer.gravity_fit.load) computeLoadGravityRegressor(model_, data_, q);
    gravity_fit_.evaluate(fit_state_, g_used_, data_.Y_load);
    g_residual_ += fit_state_.dg;
    g_residual_ -= fit_state_.dg0;
  }
  if (params_.observer.torque == ObserverTorque::kMeasured)
    tau_in_ = meas.tau_msr;  // torque over (t_{k-1}, t_k]
  else
    tau_in_ = tau_applied_prev_;
  if (central) {
    observer_.updateCentral(obs_state_, q, data_.M, tau_in_, g_residual_, cdq_delayed_);
  } else {
    beta_ = data_.CTdq - g_residual_;
    observer_.subtractFriction(meas.dq, beta_);
    observer_.update(obs_state_, data_.p, tau_in_, beta_);
  }
  if (!gravity_fit_.enabled()) return;
  if (!obs_state_.tared) {  // not yet, or the observer forgot its bias (a refused sample)
    if (!fit_pending_) gravity_fit_.clear(fit_state_);
    fit_pending_ = true;
  } else if (fit_pending_) {  // the tare has just completed, at rest: fit to its bias here
    if (params_.observer.gravity_fit.load) computeLoadGravityRegressor(model_, data_, q);
    gravity_fit_.fit(fit_state_, obs_state_.bias, g_used_, data_.Y_load);
    fit_pending_ = false;
  }
}

// ---------------------------------------------------------------- contact point

void Pipeline::ContactMean::resize(int n) {
  mean = Eigen::Matrix3Xd::Zero(3, n);
  count = Eigen::VectorXd::Zero(n);
  link = 0;
}

void Pipeline::ContactMean::clear() noexcept {
  count.setZero();
  link = 0;
}

void Pipeline::ContactMean::add(const ContactPoint& c, int memory) noexcept {
  const int k = c.link - 1;
  count[k] += 1.0;
  if (count[k] == 1.0) {
    mean.col(k) = c.p_link;
  } else {
    const double weight = 1.0 / std::min(count[k], static_cast<double>(std::max(memory, 1)));
    mean.col(k) += weight * (c.p_link - mean.col(k));
  }
  if (link == 0 || count[k] > count[link - 1]) link = c.link;
}

void Pipeline::clearContactMean() noexcept {
  fixes_.clear();
  camera_fixes_.clear();
}

// The proprioceptive fix of this cycle, if it is to be used: valid, after the start-up tare,
// and (fused) within fused_gate of the camera's point (the mean of its fixes) at the current posture, which is also
// the localizer's prior (docs/method.md#fused).
bool Pipeline::locateProprioceptive(const Measurements& meas, bool latched) noexcept {
  const bool fused = params_.localization.source == ContactSource::kFused;
  if (fused) {
    // the camera's fixes of this touch, averaged as the camera alone would (contact_fixes; a
    // gap longer than contact_gap while not engaged starts a new touch): a single camera fix is
    // noisier than the gate is wide
    const bool new_camera_fix = meas.contact_valid && !(meas.contact_age > last_camera_age_);
    if (new_camera_fix && params_.contact_fixes > 0) {
      if (!latched && camera_fix_age_ + dt_ > params_.contact_gap) camera_fixes_.clear();
      camera_fixes_.add(meas.contact, params_.contact_fixes);
    }
    last_camera_age_ = meas.contact_valid ? meas.contact_age : std::numeric_limits<double>::infinity();
    if (meas.contact_valid) {
      camera_fix_ = params_.contact_fixes > 0 && camera_fixes_.link > 0 ? camera_fixes_.point() : meas.contact;
      camera_fix_age_ = meas.contact_age;
      has_camera_fix_ = true;
    } else {
      camera_fix_age_ += dt_;
    }
  }
  // the camera's point, as prior and gate: not engaged, only one the camera alone could engage on
  // (at most camera_timeout old); engaged, the latest, however old (the same touch)
  const bool camera_ok = has_camera_fix_ && (latched || camera_fix_age_ <= params_.supervisor.camera_timeout);
  const ContactPoint* prior = fused && camera_ok ? &camera_fix_ : nullptr;
  out_.localization = observer_.ready(obs_state_)
                          ? localizer_->update(data_, obs_state_.r, localizer_state_, prior, params_.localization.fused_gate)
                          : ProprioceptiveFix{};
  bool use = out_.localization.valid();
  if (use && fused) {
    const Eigen::Vector3d cam = data_.pin.oMi[static_cast<size_t>(camera_fix_.link)].act(camera_fix_.p_link);
    use = camera_ok && (cam - out_.localization.point).norm() <= params_.localization.fused_gate;
  }
  if (use) proprio_fix_ = out_.localization.contact;
  return use;
}

// The mean of the touch's fixes (link frame), kept while engaged or stopping; with
// contact_fixes = 0 the paper's: latched while engaged, else the latest fix. The fixes are the
// camera's (Measurements::contact), or the proprioceptive localizer's (one per cycle it is valid).
void Pipeline::updateContact(const Measurements& meas) noexcept {
  const bool latched = sup_state_.mode == Mode::kEngaged || sup_state_.mode == Mode::kStopping;
  const bool camera = params_.localization.source == ContactSource::kCamera;
  // a fix this cycle, and whether it is new (the camera's: its age restarted; a caller that
  // always reports 0 adds every cycle, which weights each fix by how long it was held)
  const bool proprio = !camera && locateProprioceptive(meas, latched);
  out_.localization_used = proprio;
  const bool new_camera_fix = meas.contact_valid && !(meas.contact_age > last_fix_age_);
  // fused, engaged or stopping: a camera fix keeps the contact when the localizer has no fix, as
  // with the camera alone (engaging still needs the localizer's fix; a valid fix outside the gate
  // is not overridden: the contact-jump check sees it; docs/method.md#fused)
  const bool fallback = params_.localization.source == ContactSource::kFused && latched &&
                        !out_.localization.valid() && new_camera_fix;
  const bool new_fix = camera ? new_camera_fix : proprio || fallback;
  const ContactPoint& fix = camera || fallback ? meas.contact : proprio_fix_;
  if (params_.contact_fixes > 0 && new_fix) {
    // the time since the previous fix, as counted last cycle: a long gap while not engaged
    // means the hand left, and this fix starts a new touch
    if (!latched && contact_age_ + dt_ > params_.contact_gap) fixes_.clear();
    fixes_.add(fix, params_.contact_fixes);
  }
  last_fix_age_ = meas.contact_valid ? meas.contact_age : std::numeric_limits<double>::infinity();
  // fix age: the caller's, or counted on here while there is no fix
  if (camera)
    contact_age_ = meas.contact_valid ? meas.contact_age : contact_age_ + dt_;
  else if (proprio)
    contact_age_ = 0.0;
  else if (fallback)
    contact_age_ = std::min(contact_age_ + dt_, meas.contact_age);
  else
    contact_age_ += dt_;
  // proprioceptive: engaged, the touch's mean stays in use between fixes (its age says how old
  // it is); not engaged, only in a cycle with a fix, so that a stale mean of an earlier touch
  // never engages on a push the localizer cannot place
  const bool available = camera ? meas.contact_valid : proprio;
  out_.contact_available = latched || available;
  if (out_.contact_available) {
    if (params_.contact_fixes > 0 && fixes_.link > 0)
      out_.contact = fixes_.point();
    else
      out_.contact = latched ? latched_ : fix;
  }
}

// ---------------------------------------------------------------- estimator and frame

void Pipeline::estimateForce() noexcept {
  if (out_.contact_available) {
    computeContactKinematics(model_, data_, out_.contact);
    estimator_.estimate(data_.J_c, obs_state_.r, out_.force);
    out_.x_c = data_.x_c;
    out_.xdot_c = data_.xdot_c;
  } else {
    out_.force = ForceEstimate{};
  }
  out_.frame_status = frame_.update(frame_state_, out_.force.F, out_.R);
}

// ---------------------------------------------------------------- supervisor

Mode Pipeline::supervise(const Measurements& meas, const ControlReference& ref) noexcept {
  const auto& q = meas.q;
  const auto& dq = meas.dq;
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

  SupervisorInput in;
  in.force = out_.force.norm();
  in.F_d = ref_.F_d;
  in.engage = {observer_.ready(obs_state_), out_.contact_available, out_.force.rank, out_.force.sigma_min(),
               out_.frame_status != FrameStatus::kNoFrame};
  in.contact_speed = out_.contact_available ? data_.xdot_c.norm() : 0.0;
  in.joint_speed = dq.cwiseAbs().maxCoeff();
  in.joint_margin = margin;
  in.joint_speed_ratio = speed_ratio;
  in.contact_age = contact_age_;
  // what the localizer's best single push leaves unexplained this cycle (best_fit: a kept track
  // may fit less well than the update's best); none: no localizer, or it scored no push (invalid
  // input, or no candidate pushes)
  in.misfit = localizer_ && out_.localization.fitted ? out_.localization.best_fit : -1.0;
  // a proprioceptive fix this cycle, against the contact in use (its kinematics: estimateForce)
  // (fused: a valid fix outside the gate too, which the camera's fix contradicts)
  in.contact_jump = out_.localization.valid() && out_.contact_available ? (out_.localization.point - data_.x_c).norm() : 0.0;
  // into the person is along -w (w: the force on the robot); no frame, no travel
  if (out_.contact_available && out_.frame_status != FrameStatus::kNoFrame) {
    const double along_w = out_.R.col(2).dot(data_.xdot_c);
    in.penetration_rate = -along_w;
    in.slide_speed = (data_.xdot_c - along_w * out_.R.col(2)).norm();
  }
  const Mode mode = supervisor_.step(sup_state_, in);
  out_.engage_blocker = sup_state_.engage_blocker;
  if (sup_state_.entered) {
    out_.mode_changed = true;
    const bool braked = has_brake_;
    has_brake_ = false;  // a stop entered now sets its own target
    if (mode == Mode::kEngaged) {
      latched_ = out_.contact;
      controller_.reset(ctrl_state_, q);  // posture reference: q at engagement
      saturated_prev_ = false;  // the hold torque's clipping is not the law's: its integrals start now
    }
    if (mode == Mode::kIdle || mode == Mode::kHold) has_hold_ = false;
    if (mode == Mode::kHold && braked) {  // the hold keeps the brake's spring: recapturing q would
      q_hold_ = q_brake_;                 // drop its deflection, and an unmodelled load sag anew
      has_hold_ = true;
    }
    if (mode == Mode::kHold || mode == Mode::kFault) clearContactMean();  // the touch is over
  }
  if (!has_hold_) {
    q_hold_ = q;
    has_hold_ = true;
  }
  return mode;
}

// ---------------------------------------------------------------- torque

// The joint PD of the hold, the fault and the brake, toward `target`.
void Pipeline::holdTorque(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq,
                          const Eigen::VectorXd& target) {
  acc_ = -params_.hold.stiffness.cwiseProduct(q - target) - params_.hold.damping.cwiseProduct(dq);
  out_.tau.noalias() = data_.M * acc_;
  out_.tau += data_.Cdq;
  if (!params_.robot_compensates_gravity) out_.tau += data_.g;
}

// The brake is the hold's spring and damper toward the point where the stop will come to rest,
// q + lead dq at the stop (lead = (damping - brake_gain) / stiffness, kept inside the limits):
// at the stop ddq = -brake_gain dq, as a pure damper, but a load the model does not know
// (a payload, the person's push) deflects it by load / stiffness instead of making it drift at
// load / brake_gain (docs/safety.md#brake).
void Pipeline::brakeTorque(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq) {
  if (!has_brake_) {
    q_brake_ = q + brake_lead_.cwiseProduct(dq);
    q_brake_ = q_brake_.cwiseMax(model_.positionLower()).cwiseMin(model_.positionUpper());
    has_brake_ = true;
  }
  holdTorque(q, dq, q_brake_);
}

void Pipeline::commandTorque(Mode mode, const Measurements& meas) noexcept {
  switch (mode) {
    case Mode::kEngaged: {
      const bool ok = out_.frame_status != FrameStatus::kNoFrame &&
                      controller_.compute(data_, meas.q, meas.dq, out_.R, out_.force.F, ref_, saturated_prev_,
                                          ctrl_state_, out_.tau, out_.control);
      if (!ok) {  // singular contact or lost frame: stop now, and brake
        supervisor_.stop(sup_state_, StopReason::kLawUnusable);
        out_.mode_changed = true;
        brakeTorque(meas.q, meas.dq);
      } else if (params_.compensate_friction) {
        observer_.addFriction(meas.dq, out_.tau);
      }
      break;
    }
    case Mode::kStopping:
      brakeTorque(meas.q, meas.dq);
      break;
    case Mode::kIdle:
    case Mode::kHold:
    case Mode::kFault:  // inputs are valid again: hold the posture found (captured in supervise)
      holdTorque(meas.q, meas.dq, q_hold_);
      break;
  }
  if (fit_state_.fitted) out_.tau += fit_state_.dg;  // the gravity the model lacks, as fitted
  out_.mode = sup_state_.mode;
  out_.stop_reason = sup_state_.stop_reason;
}

// The total joint torque (with the robot's gravity term) stays inside the limits.
void Pipeline::limitTorque() noexcept {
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
  saturated_prev_ = out_.torque_saturated;  // the law's anti-windup input next cycle
  tau_applied_prev_ = out_.tau;
  if (add_g) tau_applied_prev_ += g_used_;
}

}  // namespace hfvc
