#include "hfvc/supervisor/supervisor.hpp"

#include "hfvc/common/validation.hpp"

#include <cmath>

namespace hfvc {

const char* toString(Mode m) {
  switch (m) {
    case Mode::kIdle: return "idle";
    case Mode::kEngaged: return "engaged";
    case Mode::kStopping: return "stopping";
    case Mode::kHold: return "hold";
    case Mode::kFault: return "fault";
  }
  return "unknown";
}

const char* toString(StopReason r) {
  switch (r) {
    case StopReason::kNone: return "none";
    case StopReason::kReleased: return "released";
    case StopReason::kLawUnusable: return "law_unusable";
    case StopReason::kOverSpeed: return "over_speed";
    case StopReason::kOverForce: return "over_force";
    case StopReason::kNonFinite: return "non_finite";
    case StopReason::kJointLimit: return "joint_limit";
    case StopReason::kCameraTimeout: return "camera_timeout";
    case StopReason::kImplausibleInput: return "implausible_input";
    case StopReason::kInvalidContact: return "invalid_contact";
    case StopReason::kNonFiniteTorque: return "non_finite_torque";
    case StopReason::kInvalidReference: return "invalid_reference";
    case StopReason::kNoAnswer: return "no_answer";
    case StopReason::kContactJump: return "contact_jump";
    case StopReason::kMisfit: return "misfit";
  }
  return "unknown";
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

Supervisor::Supervisor(SupervisorParams params, double dt) : params_(params), dt_(dt) {
  params_.validate();
  requireRange("dt", dt, 1e-5, 0.1, false, "s");
  checkPeriod(params_, dt);
}

void Supervisor::checkPeriod(const SupervisorParams& p, double dt, const std::string& at) {
  if (!(p.max_misfit > 0.0)) return;
  // s moves by a = dt / misfit_window per cycle: above 1/2 a single cycle would stop the arm
  if (p.misfit_window < 2.0 * dt)
    throw ConfigError(at + "misfit_window: must be at least 2 control periods, " + detail::str(2.0 * dt) + " s (got " +
                      detail::str(p.misfit_window) + ")");
  // a fit above throughout stops after n cycles, 1 - (1 - a)^n > 1/2: the horizon must hold them
  const double a = dt / p.misfit_window;
  const double n = std::floor(std::log(0.5) / std::log(1.0 - a)) + 1.0;
  if (p.misfit_horizon + 1e-12 < n * dt)
    throw ConfigError(at + "misfit_horizon: must be at least the " + detail::str(n) + " control periods (" +
                      detail::str(n * dt) + " s) a misfit stop takes with " + at + "misfit_window " +
                      detail::str(p.misfit_window) + " s (got " + detail::str(p.misfit_horizon) + ")");
}

EngageBlocker Supervisor::engageBlocker(const SupervisorInput& in) const {
  const EngageConditions& c = in.engage;
  if (!c.observer_ready) return EngageBlocker::kObserverNotReady;
  if (!c.contact_available) return EngageBlocker::kNoContact;
  if (!(in.contact_age <= params_.camera_timeout)) return EngageBlocker::kContactStale;
  if (c.rank < 3 || !(c.sigma_min >= params_.min_engage_sigma)) return EngageBlocker::kIllConditioned;
  if (!c.frame_ok) return EngageBlocker::kNoFrame;
  if (!(in.joint_margin >= params_.min_joint_margin)) return EngageBlocker::kNearJointLimit;
  return EngageBlocker::kNone;
}

void Supervisor::stop(SupervisorState& s, StopReason why) const {
  if (s.mode == Mode::kEngaged) enter(s, Mode::kStopping, why);
}

void Supervisor::enter(SupervisorState& s, Mode m, StopReason why) const {
  if (why != StopReason::kNone) s.stop_reason = why;
  s.mode = m;
  s.timer = 0.0;
  s.in_mode = 0.0;
  s.arm_timer = 0.0;
  s.release_armed = false;
  s.entered = true;
  ++s.transitions;
}

void Supervisor::fault(SupervisorState& s, StopReason why) const {
  s.entered = false;
  if (s.mode != Mode::kFault) enter(s, Mode::kFault, why == StopReason::kNone ? StopReason::kNonFinite : why);
}

Mode Supervisor::step(SupervisorState& s, const SupervisorInput& in) const {
  const auto& p = params_;
  s.entered = false;
  s.in_mode += dt_;
  s.engage_blocker = engageBlocker(in);
  // A dwell timer: counts while `cond` holds, resets otherwise; true once it reaches `time`.
  // Conditions are checked before the timer increments, so a dwell of 0 fires at once.
  auto dwell = [&](bool cond, double time) {
    if (!cond) {
      s.timer = 0.0;
      return false;
    }
    if (s.timer + 1e-12 >= time) return true;
    s.timer += dt_;
    return s.timer + 1e-12 >= time;
  };
  const double release_level = p.release_ratio * in.F_d;
  switch (s.mode) {
    case Mode::kIdle:
      // never into engagement above the force that would stop it (a person pushing an idle arm
      // that hard is not answered by the force loop)
      if (dwell(s.engage_blocker == EngageBlocker::kNone && in.force > p.engage_force && in.force <= p.max_force,
                p.engage_time)) {
        enter(s, Mode::kEngaged);
        s.travel = 0.0;
        s.anchor_force = in.force;
        s.misfit_share = 0.0;
      }
      break;
    case Mode::kEngaged:
      if (!(in.force <= p.max_force)) {
        enter(s, Mode::kStopping, StopReason::kOverForce);
        break;
      }
      if (!(in.contact_speed <= p.max_contact_speed)) {
        enter(s, Mode::kStopping, StopReason::kOverSpeed);
        break;
      }
      if (!(in.joint_margin >= p.min_joint_margin) || !(in.joint_speed_ratio <= p.max_joint_speed_ratio)) {
        enter(s, Mode::kStopping, StopReason::kJointLimit);
        break;
      }
      if (!(in.contact_age <= p.camera_timeout)) {
        enter(s, Mode::kStopping, StopReason::kCameraTimeout);
        break;
      }
      if (p.max_contact_jump > 0.0 && in.contact_jump >= p.max_contact_jump) {
        enter(s, Mode::kStopping, StopReason::kContactJump);
        break;
      }
      if (p.max_misfit > 0.0 && in.misfit >= 0.0 && s.in_mode <= p.misfit_horizon + 1e-12) {
        s.misfit_share += dt_ / p.misfit_window * ((in.misfit > p.max_misfit ? 1.0 : 0.0) - s.misfit_share);
        if (s.misfit_share > 0.5) {
          enter(s, Mode::kStopping, StopReason::kMisfit);
          break;
        }
      }
      if (p.answer_travel > 0.0 && std::isfinite(in.penetration_rate) && std::isfinite(in.slide_speed)) {
        s.travel += (in.penetration_rate - p.answer_tilt * in.slide_speed) * dt_;
        if (s.travel <= 0.0) {  // backed out past the anchor: a new anchor here
          s.travel = 0.0;
          s.anchor_force = in.force;
        } else if (s.travel > p.answer_travel && in.force - s.anchor_force < p.answer_stiffness * s.travel) {
          enter(s, Mode::kStopping, StopReason::kNoAnswer);
          break;
        }
      }
      if (!s.release_armed) {
        s.arm_timer = in.force >= release_level + p.arm_margin ? s.arm_timer + dt_ : 0.0;
        if (s.arm_timer + 1e-12 >= p.arm_time) s.release_armed = true;
      }
      if (s.release_armed && dwell(in.force < release_level, p.release_time))
        enter(s, Mode::kStopping, StopReason::kReleased);
      break;
    case Mode::kStopping:
      if (dwell(in.contact_speed < p.rest_speed && in.joint_speed < p.rest_joint_speed, p.rest_time) ||
          s.in_mode >= p.max_brake_time - 1e-12)
        enter(s, Mode::kHold);
      break;
    case Mode::kHold:
      if (dwell(in.force < p.engage_force, p.rearm_time)) enter(s, Mode::kIdle);
      break;
    case Mode::kFault:
      break;
  }
  return s.mode;
}

}  // namespace hfvc
