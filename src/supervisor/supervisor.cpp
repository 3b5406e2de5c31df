#include "hfvc/supervisor/supervisor.hpp"

#include "hfvc/common/validation.hpp"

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
  }
  return "unknown";
}

void SupervisorParams::validate() const {
  requireRange("supervisor.engage_force", engage_force, 0.0, 1e3, true, "N");
  requireRange("supervisor.engage_time", engage_time, 0.0, 1.0, false, "s");
  requireRange("supervisor.release_ratio", release_ratio, 0.0, 1.0 - 1e-12, true);
  requireRange("supervisor.arm_margin", arm_margin, 0.0, 1e3, false, "N");
  requireRange("supervisor.arm_time", arm_time, 0.0, 10.0, false, "s");
  requireRange("supervisor.release_time", release_time, 0.0, 1.0, false, "s");
  requireRange("supervisor.rest_speed", rest_speed, 0.0, 1.0, true, "m/s");
  requireRange("supervisor.rest_joint_speed", rest_joint_speed, 0.0, 10.0, true, "rad/s");
  requireRange("supervisor.rest_time", rest_time, 0.0, 10.0, false, "s");
  requireRange("supervisor.max_brake_time", max_brake_time, 0.0, 10.0, true, "s");
  requireRange("supervisor.rearm_time", rearm_time, 0.0, 1e3, false, "s");
  requireRange("supervisor.dt", dt, 0.0, 0.1, true, "s");
  requireRange("supervisor.max_contact_speed", max_contact_speed, 0.0, 10.0, true, "m/s");
  requireRange("supervisor.max_force", max_force, engage_force, 1e4, true, "N");
  requireRange("supervisor.min_joint_margin", min_joint_margin, 0.0, 1.0, false, "rad");
  requireRange("supervisor.max_joint_speed_ratio", max_joint_speed_ratio, 0.0, 1.0, true);
  requireRange("supervisor.camera_timeout", camera_timeout, 0.0, 60.0, true, "s");
}

Supervisor::Supervisor(SupervisorParams params) : params_(params) { params_.validate(); }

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
  s.in_mode += p.dt;
  if (!in.inputs_finite) {
    if (s.mode != Mode::kFault) enter(s, Mode::kFault, StopReason::kNonFinite);
    return s.mode;
  }
  // A dwell timer: counts while `cond` holds, resets otherwise; true once it reaches `time`.
  // Conditions are checked before the timer increments, so a dwell of 0 fires at once.
  auto dwell = [&](bool cond, double time) {
    if (!cond) {
      s.timer = 0.0;
      return false;
    }
    if (s.timer + 1e-12 >= time) return true;
    s.timer += p.dt;
    return s.timer + 1e-12 >= time;
  };
  const double release_level = p.release_ratio * in.F_d;
  switch (s.mode) {
    case Mode::kIdle:
      if (dwell(in.can_engage && in.force > p.engage_force, p.engage_time)) enter(s, Mode::kEngaged);
      break;
    case Mode::kEngaged:
      if (!in.law_ok) {
        enter(s, Mode::kStopping, StopReason::kLawUnusable);
        break;
      }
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
      if (!s.release_armed) {
        s.arm_timer = in.force >= release_level + p.arm_margin ? s.arm_timer + p.dt : 0.0;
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
