// hfvc — supervisor stage: when the hybrid law runs (paper Sec. V, last paragraph).
//
//   kIdle ──|F_hat| > engage_force for engage_time, estimator and frame usable──► kEngaged
//   kEngaged ──|F_hat| < release_ratio·F_d for release_time (once armed)──────────► kStopping
//   kEngaged ──law unusable (singular contact, contact lost)───────────────────────► kStopping
//   kEngaged ──|x_c'| > max_contact_speed, or |F_hat| > max_force──────────────────► kStopping
//   kEngaged ──a joint within min_joint_margin of a limit, or faster than
//              max_joint_speed_ratio of its limit; or no camera fix for camera_timeout──► kStopping
//   kStopping ──contact and joints at rest for rest_time, or after max_brake_time──► kHold
//   kHold ──|F_hat| < engage_force for rearm_time (the person has let go)──────────► kIdle
//   any ──invalid input (non-finite, implausible, bad contact) or a non-finite torque──► kFault
//
// The release test is armed only once |F_hat| has stayed above release_ratio·F_d + arm_margin
// for arm_time after engagement (engagement happens at 5 N, below the 7.5 N release level). Every
// threshold is paired with a dwell time, so a noisy force hovering at a threshold gives one
// transition, not a chatter. kFault is left only by reset.
#pragma once

namespace hfvc {

enum class Mode { kIdle = 0, kEngaged = 1, kStopping = 2, kHold = 3, kFault = 4 };
const char* toString(Mode m);

/// Why the supervisor last left kEngaged (or entered kFault). Logged with every stop.
enum class StopReason {
  kNone = 0,         ///< no stop since reset
  kReleased = 1,     ///< |F_hat| fell below release_ratio·F_d: the person let go
  kLawUnusable = 2,  ///< singular contact or no task frame
  kOverSpeed = 3,    ///< the contact point moved faster than max_contact_speed
  kOverForce = 4,    ///< |F_hat| exceeded max_force
  kNonFinite = 5,    ///< a non-finite measurement (kFault)
  kJointLimit = 6,   ///< a joint came within min_joint_margin of a limit or exceeded its speed share
  kCameraTimeout = 7,  ///< no camera localization for camera_timeout
  kImplausibleInput = 8,  ///< a measurement of the wrong size or outside its plausibility bounds (kFault)
  kInvalidContact = 9,    ///< a contact link out of range, or a non-finite point or age (kFault)
  kNonFiniteTorque = 10,  ///< the computed torque was not finite (kFault; zero torque commanded)
  kInvalidReference = 11, ///< ControlReference::F_d <= 0 (kFault)
};
const char* toString(StopReason r);

struct SupervisorParams {
  double engage_force = 5.0;     ///< [N], (0, 1e3]
  double engage_time = 0.003;    ///< [s] dwell above engage_force, [0, 1]
  double release_ratio = 0.5;    ///< stop below release_ratio·F_d, (0, 1)
  double arm_margin = 0.5;       ///< [N] above the release level to arm the release test, [0, 1e3]
  double arm_time = 0.05;        ///< [s] the force must stay above that for this long to arm, [0, 10]
  double release_time = 0.003;   ///< [s] dwell below the release level, [0, 1]
  double rest_speed = 0.002;     ///< [m/s] contact-point speed counted as rest, (0, 1]
  double rest_joint_speed = 0.01;///< [rad/s] largest joint speed counted as rest, (0, 10]
  double rest_time = 0.05;       ///< [s] dwell at rest before kHold, [0, 10]
  /// [s] braking ends after this long even if not at rest, (0, 10]: pure damping cannot
  /// stop a drift (e.g. from a gravity-model error); the hold's posture PD does.
  double max_brake_time = 0.3;
  double rearm_time = 0.5;       ///< [s] below engage_force in kHold before kIdle, [0, 1e3]
  /// [m/s] contact-point speed cap while engaged, (0, 10]; above it the arm stops at once.
  /// Default: the ISO 10218-1 reduced speed.
  double max_contact_speed = 0.25;
  /// [N] estimated-force safety threshold while engaged, (0, 1e4]; above it the arm stops
  /// at once (it removes its force command and brakes). Must exceed engage_force.
  double max_force = 80.0;
  /// [rad] while engaged, a joint closer than this to a position limit stops the arm, [0, 1]
  double min_joint_margin = 0.05;
  /// while engaged, a joint faster than this fraction of its velocity limit stops the arm, (0, 1]
  double max_joint_speed_ratio = 0.8;
  /// [s] while engaged, the latched contact point is kept while the camera has no fix; after
  /// this long without one the arm stops, (0, 60]. Also the oldest fix that may engage.
  double camera_timeout = 2.0;
  double dt = 1e-3;              ///< [s] supervisor period, (0, 0.1]
  void validate() const;
};

/// What the supervisor looks at each cycle.
struct SupervisorInput {
  double force = 0.0;          ///< |F_hat| [N]
  double F_d = 15.0;           ///< desired force [N]
  bool can_engage = false;     ///< observer ready, contact located, estimator rank 3, frame ok
  bool law_ok = true;          ///< the hybrid law computed a torque this cycle
  double contact_speed = 0.0;  ///< |x_c'| [m/s]
  double joint_speed = 0.0;    ///< max_i |dq_i| [rad/s]
  double joint_margin = 1e9;   ///< min_i distance of q_i to its nearer limit [rad]
  double joint_speed_ratio = 0.0;  ///< max_i |dq_i| / dq_max,i
  double contact_age = 0.0;    ///< [s] since the camera last located the contact
  bool inputs_finite = true;   ///< all measurements finite (Pipeline uses Supervisor::fault() for its reasons)
};

struct SupervisorState {
  Mode mode = Mode::kIdle;
  double timer = 0.0;         ///< dwell timer of the pending transition [s]
  double in_mode = 0.0;       ///< time spent in the current mode [s]
  double arm_timer = 0.0;     ///< time above the arming level [s]
  bool release_armed = false;
  StopReason stop_reason = StopReason::kNone;  ///< reason of the last stop or fault
  bool entered = false;       ///< the mode changed in the last step
  long transitions = 0;       ///< number of mode changes since reset
};

class Supervisor {
 public:
  explicit Supervisor(SupervisorParams params = {});  ///< validates; throws ConfigError
  /// Advances one period. Returns the new mode; sets s.entered when it changed. No allocation.
  Mode step(SupervisorState& s, const SupervisorInput& in) const;
  void reset(SupervisorState& s) const { s = SupervisorState{}; }
  /// Enters kFault at once with `why` (a fault found after step() in the same cycle, e.g. a
  /// non-finite torque). No allocation.
  void fault(SupervisorState& s, StopReason why) const;
  const SupervisorParams& params() const { return params_; }

 private:
  void enter(SupervisorState& s, Mode m, StopReason why = StopReason::kNone) const;
  SupervisorParams params_;
};

}  // namespace hfvc
