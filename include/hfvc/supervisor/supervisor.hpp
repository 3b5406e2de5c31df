// hfvc — supervisor stage: when the hybrid law runs (paper Sec. V, last paragraph).
//
//   kIdle ──engage_force < |F_hat| <= max_force for engage_time, and the EngageConditions hold──► kEngaged
//   kEngaged ──|F_hat| < release_ratio·F_d for release_time (once armed)──────────► kStopping
//   kEngaged ──law unusable (singular contact, contact lost): stop()───────────────► kStopping
//   kEngaged ──|x_c'| > max_contact_speed, or |F_hat| > max_force──────────────────► kStopping
//   kEngaged ──the point moved answer_travel into the person with no force answer──► kStopping
//   kEngaged ──a camera-free fix farther than max_contact_jump from the contact in use──► kStopping
//   kEngaged ──in the first misfit_horizon, most of the last misfit_window's cycles
//              left more than max_misfit of r unexplained (camera-free)──────────────► kStopping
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
//
// The force answer (docs/safety.md#no-answer). |F_hat| alone cannot tell a hand from a bias:
// a torque signal that includes joint friction holds |F_hat| near F_d with nobody touching the
// arm, and the force loop then drives the point along -w for ever. A real contact answers: a
// hand of stiffness K >= answer_stiffness pushed y deeper pushes back K y harder. So while
// engaged the supervisor integrates y, the point's travel into the person (along -w) since its
// farthest-back position (the anchor, re-set whenever the point backs out past it, with the
// force there), and stops (kNoAnswer) once y > answer_travel while |F_hat| - F_anchor <
// answer_stiffness * y. While the point slides at speed s, a task frame tilted by a few degrees
// from the hand's normal moves it along w by s sin(tilt) with no change of force, so y
// integrates the speed into the person less answer_tilt * s. Measured offline on logs while
// touched: y stayed below 0.2 mm (exp 1), 2.7 mm (exp 2, 75 mm/s sliding, 5 seeds), 4 mm (the
// FR3 line on franky-sim) and 8-15 mm (the FR3 circle: the force loop's bursts after estimate
// transients), hence 30 mm; with a friction-biased |F_hat| and nobody touching it passed that
// within a second (tests/python/test_no_answer.py, tests/franka).
//
// The misfit (docs/safety.md#misfit). A camera-free fix is one push that explains r; two hands,
// or a push the localizer placed wrongly, often leave more of r unexplained than one hand does
// (the fit, |r - J_c^T F|). Per cycle the two overlap; over a window they separate at the start
// of a touch, before the posture's drift builds up the model error that one hand's fit also
// carries. So, for misfit_horizon after engagement, the supervisor keeps s, an exponentially
// weighted share of cycles whose fit exceeded max_misfit (time constant misfit_window):
//   s <- s + (dt / misfit_window) (1[fit > max_misfit] - s),   s = 0 at engagement,
// and stops (kMisfit) once s > 1/2 (a fit above throughout: after misfit_window ln 2). Cycles
// without a fit (the localizer scored no push, or none runs: misfit < 0) leave s as it is.
// Measured by scripts/misfit_study.py over random single and double touches (docs/method.md#misfit).
#pragma once

#include "hfvc/common/params.hpp"

#include <string>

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
  kNoAnswer = 12,         ///< the point moved answer_travel into the person and |F_hat| did not answer
  kContactJump = 13,      ///< the localizer placed the push max_contact_jump or more from the contact in use
  kMisfit = 14,           ///< early in the touch, no single push explained r for most of misfit_window
};
const char* toString(StopReason r);

struct SupervisorParams {
  double engage_force = 5.0;      ///< [N]
  double engage_time = 0.003;     ///< [s]
  double release_ratio = 0.5;
  double arm_margin = 0.5;        ///< [N]
  double arm_time = 0.05;         ///< [s]
  double release_time = 0.003;    ///< [s]
  double rest_speed = 0.002;      ///< [m/s]
  double rest_joint_speed = 0.01; ///< [rad/s]
  double rest_time = 0.05;        ///< [s]
  double max_brake_time = 0.3;    ///< [s]
  double rearm_time = 0.5;        ///< [s]
  double max_contact_speed = 0.25;///< [m/s]
  double max_force = 80.0;        ///< [N]
  double min_joint_margin = 0.05; ///< [rad]
  double max_joint_speed_ratio = 0.8;
  double camera_timeout = 2.0;    ///< [s]
  double min_engage_sigma = 0.05; ///< [m]
  double answer_travel = 0.03;    ///< [m] (0: off)
  double answer_stiffness = 100.0;///< [N/m]
  double answer_tilt = 0.1;       ///< sin of the frame tilt allowed while sliding
  double max_contact_jump = 0.06; ///< [m] (0: off)
  double max_misfit = 0.07;       ///< [N m] (0: off)
  double misfit_window = 0.25;    ///< [s]
  double misfit_horizon = 0.5;    ///< [s]

  template <class V>
  static void describe(V& v) {
    using P = SupervisorParams;
    v(&P::engage_force, {"engage_force", "N", above(0, 1e3), "engage above this |F_hat| (after engage_time)"});
    v(&P::engage_time, {"engage_time", "s", within(0, 1), "dwell above engage_force before engaging"});
    v(&P::release_ratio, {"release_ratio", "", between(0, 1), "stop below release_ratio * F_d (the person let go)"});
    v(&P::arm_margin, {"arm_margin", "N", within(0, 1e3), "the release test is armed once |F_hat| stayed this far above the release level..."});
    v(&P::arm_time, {"arm_time", "s", within(0, 10), "...for this long after engagement"});
    v(&P::release_time, {"release_time", "s", within(0, 1), "dwell below the release level before stopping"});
    v(&P::rest_speed, {"rest_speed", "m/s", above(0, 1), "contact-point speed counted as rest while stopping"});
    v(&P::rest_joint_speed, {"rest_joint_speed", "rad/s", above(0, 10), "largest joint speed counted as rest while stopping"});
    v(&P::rest_time, {"rest_time", "s", within(0, 10), "dwell at rest before the hold"});
    v(&P::max_brake_time, {"max_brake_time", "s", above(0, 10), "braking hands over to the posture hold after this long even if not at rest (the person may still push)"});
    v(&P::rearm_time, {"rearm_time", "s", within(0, 1e3), "below engage_force this long in the hold before idle (the person has let go)"});
    v(&P::max_contact_speed, {"max_contact_speed", "m/s", above(0, 10), "contact-point speed cap while engaged (ISO 10218-1 reduced speed); above it: stop"});
    v(&P::max_force, {"max_force", "N", above(0, 1e4), "estimated-force safety threshold while engaged; above it: stop (must exceed engage_force)"});
    v(&P::min_joint_margin, {"min_joint_margin", "rad", within(0, 1), "a joint this close to a limit stops the arm while engaged, and blocks engagement"});
    v(&P::max_joint_speed_ratio, {"max_joint_speed_ratio", "", above(0, 1), "while engaged, a joint faster than this share of its velocity limit stops the arm"});
    v(&P::camera_timeout, {"camera_timeout", "s", above(0, 60), "while engaged, stop after this long without a camera fix (the latched point is kept until then); also the oldest fix that may engage"});
    v(&P::min_engage_sigma, {"min_engage_sigma", "m", above(0, 1), "smallest singular value of J_c that may engage (below it F_hat amplifies the residual's noise by 1/sigma_min)"});
    v(&P::answer_travel, {"answer_travel", "m", within(0, 1), "while engaged, stop once the contact point has moved this far into the person (along -w, from its farthest-back point) while |F_hat| rose by less than answer_stiffness times that: nothing answers the push (0: off)"});
    v(&P::answer_stiffness, {"answer_stiffness", "N/m", within(0, 1e5), "the softest contact that counts as an answer: below a hand's stiffness (hands: 200-5000 N/m)"});
    v(&P::answer_tilt, {"answer_tilt", "", within(0, 1), "while the point slides at speed s, up to answer_tilt * s of its speed along w is the task frame's tilt from the contact normal, not travel into the person"});
    v(&P::max_contact_jump, {"max_contact_jump", "m", within(0, 10), "while engaged, a proprioceptive fix this far or farther from the contact in use stops the arm: one hand does not jump, so a second hand arrived or a push is explained elsewhere (docs/safety.md#contact-jump; 0: off)"});
    v(&P::max_misfit, {"max_misfit", "N m", within(0, 1e4), "proprioceptive or fused localization: in the first misfit_horizon of a touch, stop once the localizer's fit |r - J_c^T F| exceeded this for most of the last misfit_window (a second hand, or a push placed wrongly; docs/safety.md#misfit; 0: off)"});
    v(&P::misfit_window, {"misfit_window", "s", above(0, 10), "the misfit test's time constant: s follows the share of cycles above max_misfit, and stops at s > 1/2 (at least 2 control periods)"});
    v(&P::misfit_horizon, {"misfit_horizon", "s", within(0, 1e3), "the misfit test runs for this long after engagement (later, one hand's fit grows with the model error as the posture moves); it must hold the cycles a stop takes, misfit_window ln 2 rounded up to a period"});
    v.rule("misfit_horizon", [](const P& p, const std::string& at) {
      // a fit above max_misfit throughout stops after misfit_window ln 2: a shorter horizon never stops
      const double first = p.misfit_window * 0.6931471805599453;
      return p.max_misfit <= 0.0 || p.misfit_horizon > first
                 ? std::string()
                 : "must exceed " + at + "misfit_window * ln 2 = " + detail::str(first) + " s (got " +
                       detail::str(p.misfit_horizon) + "), or the misfit test can never stop the arm (" + at +
                       "max_misfit = 0 turns it off)";
    });
    v.rule("max_force", [](const P& p, const std::string& at) {
      return p.max_force > p.engage_force ? std::string()
                                          : "must exceed " + at + "engage_force (got " + detail::str(p.max_force) +
                                                " <= " + detail::str(p.engage_force) + ")";
    });
  }
  void validate() const { validateParams(*this, "supervisor.", -1); }
};

/// Why the supervisor would not engage this cycle (kNone: nothing stops it; the force threshold
/// and its dwell still apply). Reported in every mode; meaningful in kIdle.
enum class EngageBlocker {
  kNone = 0,
  kObserverNotReady = 1,  ///< the residual's start-up taring is not finished
  kNoContact = 2,         ///< no located contact point
  kContactStale = 3,      ///< the last camera fix is older than camera_timeout
  kIllConditioned = 4,    ///< estimator rank < 3 or sigma_min < min_engage_sigma
  kNoFrame = 5,           ///< |F_hat| too small for a task frame
  kNearJointLimit = 6,    ///< a joint within min_joint_margin of a limit
};
const char* toString(EngageBlocker b);

/// Everything engagement needs besides the force threshold: the supervisor checks them all,
/// in this order, and reports the first that fails (Supervisor::engageBlocker).
struct EngageConditions {
  bool observer_ready = false;     ///< the residual's start-up tare is done
  bool contact_available = false;  ///< a located contact point
  int rank = 0;                    ///< estimator rank of J_c
  double sigma_min = 0.0;          ///< its smallest singular value [m]
  bool frame_ok = false;           ///< a task frame could be built
};

/// What the supervisor looks at each cycle.
struct SupervisorInput {
  double force = 0.0;          ///< |F_hat| [N]
  double F_d = 15.0;           ///< desired force [N]
  EngageConditions engage;     ///< what engagement needs besides the force
  double contact_speed = 0.0;  ///< |x_c'| [m/s]
  double joint_speed = 0.0;    ///< max_i |dq_i| [rad/s]
  double joint_margin = 1e9;   ///< min_i distance of q_i to its nearer limit [rad]
  double joint_speed_ratio = 0.0;  ///< max_i |dq_i| / dq_max,i
  double contact_age = 0.0;    ///< [s] since the camera last located the contact
  double penetration_rate = 0.0;  ///< -w . x_c' [m/s]: the point's speed into the person
  double slide_speed = 0.0;       ///< |x_c' - (w . x_c') w| [m/s]: its speed across w
  double contact_jump = 0.0;      ///< [m] this cycle's proprioceptive fix from the contact in use (0: none)
  double misfit = -1.0;           ///< [N m] the localizer's fit |r - J_c^T F| this cycle (< 0: none; NaN is not counted either)
};

struct SupervisorState {
  Mode mode = Mode::kIdle;
  double timer = 0.0;         ///< dwell timer of the pending transition [s]
  double in_mode = 0.0;       ///< time spent in the current mode [s]
  double arm_timer = 0.0;     ///< time above the arming level [s]
  bool release_armed = false;
  double travel = 0.0;        ///< y: travel into the person since the anchor [m] (kEngaged)
  double anchor_force = 0.0;  ///< |F_hat| at the anchor [N]
  double misfit_share = 0.0;  ///< s: the weighted share of cycles above max_misfit (kEngaged)
  StopReason stop_reason = StopReason::kNone;  ///< reason of the last stop or fault
  EngageBlocker engage_blocker = EngageBlocker::kNone;  ///< of the last step
  bool entered = false;       ///< the mode changed in the last step (or stop/fault after it)
  long transitions = 0;       ///< number of mode changes since reset
};

class Supervisor {
 public:
  /// Validates; throws ConfigError. dt: the period of step() [s], [1e-5, 0.1]; then checkPeriod.
  Supervisor(SupervisorParams params, double dt);
  /// The rules that need the period (misfit test on): misfit_window >= 2 dt, and misfit_horizon
  /// holds the whole cycles a stop takes. Throws ConfigError naming `at` + the key.
  static void checkPeriod(const SupervisorParams& p, double dt, const std::string& at = "supervisor.");
  /// Advances one period: writes s.engage_blocker, and returns the new mode; sets s.entered
  /// when it changed. Called once per cycle. No allocation.
  Mode step(SupervisorState& s, const SupervisorInput& in) const;
  void reset(SupervisorState& s) const { s = SupervisorState{}; }
  /// The first engage condition that fails (kNone: only the force threshold remains).
  EngageBlocker engageBlocker(const SupervisorInput& in) const;
  /// kEngaged -> kStopping at once with `why`, without advancing time: the law found, after
  /// step(), that it cannot run this cycle (kLawUnusable). No-op in other modes. No allocation.
  void stop(SupervisorState& s, StopReason why) const;
  /// Enters kFault at once with `why` (invalid input, or a non-finite torque found after
  /// step() in the same cycle). No allocation.
  void fault(SupervisorState& s, StopReason why) const;
  const SupervisorParams& params() const { return params_; }
  double dt() const { return dt_; }

 private:
  void enter(SupervisorState& s, Mode m, StopReason why = StopReason::kNone) const;
  SupervisorParams params_;
  double dt_;
};

}  // namespace hfvc
