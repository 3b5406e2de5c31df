// hfvc — the whole chain in one real-time entry point.
//
//   Pipeline pipe(model, PipelineParams::defaults(model.n()), dt);  // configuration: validates, allocates
//   loop at 1/dt:  const PipelineOutput& out = pipe.update(measurements, references);
//                  send out.tau to the robot (without gravity if the robot compensates it)
//
// Each update(), in order:
//   model      computeDynamics(q, dq)                     M, C dq, p = M dq; C, g where used
//   observer   residual r, eq. (7), from the joint torque and beta = C^T dq - g
//   estimator  F_hat = (J_c^T)^# r, eq. (9), at the contact point (latched once engaged)
//   frame      R_t = [u v w], w = F_hat/|F_hat|, eqs. (10)-(15) corrected
//   supervisor idle / engaged / stopping / hold / fault, stepped once (with every engage condition)
//   controller engaged: hybrid law (16)-(23) corrected; otherwise hold or brake in joint space
//
// update() never allocates, throws, locks or does I/O (tests/test_realtime.cpp checks the
// allocation part with a counting allocator).
#pragma once

#include "hfvc/controller/hybrid_controller.hpp"
#include "hfvc/estimator/force_estimator.hpp"
#include "hfvc/frame/task_frame.hpp"
#include "hfvc/localization/proprioceptive_localizer.hpp"
#include "hfvc/model/robot_model.hpp"
#include "hfvc/observer/residual_observer.hpp"
#include "hfvc/supervisor/supervisor.hpp"

#include <limits>
#include <optional>

namespace hfvc {

/// Joint-space laws used outside engagement. Accelerations are scaled by M (computed torque).
struct HoldParams {
  Eigen::VectorXd stiffness;  ///< n [1/s^2]
  Eigen::VectorXd damping;    ///< n [1/s]
  double brake_gain = 20.0;   ///< [1/s]

  template <class V>
  static void describe(V& v) {
    using P = HoldParams;
    v(&P::stiffness, {"stiffness", "1/s^2", above(0, 1e5), "posture hold stiffness (idle, hold, fault, and the brake's spring): ddq = -stiffness (q - q_hold) - damping dq", 2500.0});
    v(&P::damping, {"damping", "1/s", above(0, 1e4), "posture hold damping (idle, hold, fault, and the brake's)", 100.0});
    v(&P::brake_gain, {"brake_gain", "1/s", above(0, 1e4), "braking while stopping: ddq = -brake_gain dq at the stop, then the hold's spring toward the point where it comes to rest, q + (damping - brake_gain)/stiffness dq (no overshoot while brake_gain <= damping/2 with the critically damped defaults)"});
    v.rule("brake_gain", [](const P& p, const std::string& at) -> std::string {
      for (Eigen::Index i = 0; i < p.damping.size(); ++i)
        if (!(p.brake_gain <= p.damping[i]))
          return "must be at most " + at + "damping, else the brake's lead (damping - brake_gain)/stiffness is negative, "
                 "clipped to 0, and the brake starts at -damping dq instead of -brake_gain dq (got " +
                 detail::str(p.brake_gain) + " > " + detail::str(p.damping[i]) + " 1/s at joint " + std::to_string(i + 1) + ")";
      return "";
    });
  }
  void validate(int n) const { validateParams(*this, "hold.", n); }
};

/// Plausibility bounds on the measurements (docs/safety.md#input-guard). A sample outside them is
/// invalid input, exactly like a NaN: no real arm reports it, so it is a sensor or bus fault.
/// Limits the model does not give (0 or infinite in the URDF) are replaced by kUnboundedLimit.
/// |g_robot,i| <= tau_max,i always (an arm cannot hold a posture whose gravity exceeds its torques).
struct InputBounds {
  static constexpr double kUnboundedLimit = 1e4;
  double position_margin = 0.5;  ///< [rad]
  double velocity_factor = 3.0;
  double torque_factor = 3.0;

  template <class V>
  static void describe(V& v) {
    using P = InputBounds;
    v(&P::position_margin, {"position_margin", "rad", within(0, 10), "a measured q outside the joint limits by more than this is invalid input (fault: implausible_input)"});
    v(&P::velocity_factor, {"velocity_factor", "", above(0, 100), "a measured |dq_i| above this multiple of the joint's velocity limit is invalid input"});
    v(&P::torque_factor, {"torque_factor", "", above(0, 100), "a measured |tau_i| above this multiple of the joint's torque limit is invalid input"});
  }
  void validate() const { validateParams(*this, "input_bounds.", -1); }
};

/// Where the contact point comes from (docs/method.md#proprioceptive).
enum class ContactSource {
  kCamera,          ///< Measurements::contact: a camera, or any localizer of the caller's
  kProprioceptive,  ///< the residual alone (ProprioceptiveLocalizer); Measurements::contact unused
  kFused,           ///< proprioceptive, with the mean of the Measurements::contact fixes as prior and gate
};
inline constexpr std::array<Choice<ContactSource>, 3> kContactSourceChoices{
    {{"camera", ContactSource::kCamera}, {"proprioceptive", ContactSource::kProprioceptive}, {"fused", ContactSource::kFused}}};

struct ContactLocalizationParams {
  ContactSource source = ContactSource::kCamera;
  double fused_gate = 0.05;  ///< [m]
  ProprioceptiveLocalizerParams proprioceptive;

  template <class V>
  static void describe(V& v) {
    using P = ContactLocalizationParams;
    v(&P::source, {"source", "", {}, "the contact point: camera (Measurements.contact: a camera, or any localizer of yours), proprioceptive (from the residual alone: no camera), fused (proprioceptive, with the camera's point, the mean of the touch's camera fixes, as its prior: it rules out the alternatives farther than fused_gate from it, a fix is used only within fused_gate of it, and engaged the camera keeps the contact while the localizer has no fix; docs/method.md#fused)"},
      std::span<const Choice<ContactSource>>(kContactSourceChoices));
    v(&P::fused_gate, {"fused_gate", "m", above(0, 1), "fused: how far from the camera's point (the mean of the touch's camera fixes, at the current posture) the push is sought; a proprioceptive fix farther than this is not used"});
    v.group(&P::proprioceptive, "proprioceptive");
  }
};

/// Every parameter of the chain. Start from PipelineParams::defaults(n): the per-joint gains
/// need the robot's n. The control period is not a parameter: it is Pipeline's constructor
/// argument, handed to every stage.
struct PipelineParams {
  ResidualObserverParams observer;
  ForceEstimatorParams estimator;
  TaskFrameParams frame;
  HybridControllerParams control;
  SupervisorParams supervisor;
  HoldParams hold;
  InputBounds input_bounds;
  ContactLocalizationParams localization;
  bool robot_compensates_gravity = true;
  bool compensate_friction = false;
  double contact_max_distance = 0.05;  ///< [m]
  double max_desired_force = 50.0;     ///< [N]
  int contact_fixes = 300;
  double contact_gap = 0.2;            ///< [s]

  template <class V>
  static void describe(V& v) {
    using P = PipelineParams;
    v.group(&P::observer, "observer");
    v.group(&P::estimator, "estimator");
    v.group(&P::frame, "frame");
    v.group(&P::control, "control");
    v.group(&P::supervisor, "supervisor");
    v.group(&P::hold, "hold");
    v.group(&P::input_bounds, "input_bounds");
    v.group(&P::localization, "localization");
    v(&P::robot_compensates_gravity, {"robot_compensates_gravity", "", {}, "the robot adds g(q) to the command (LWR4 FRI, Franka): tau excludes g"});
    v(&P::compensate_friction, {"compensate_friction", "", {}, "while engaged, add the residual's friction model (observer.friction) to the command: for joints that lose friction after the command (franky-sim; a real FR3's torque control compensates its own)"});
    v(&P::contact_max_distance, {"contact_max_distance", "m", above(0, 1), "a located contact farther than this from its link's collision surface is invalid input (fault: invalid_contact)"});
    v(&P::max_desired_force, {"max_desired_force", "N", above(0, 1e4), "cap on F_d, below supervisor.max_force (ISO/TS 15066 hand: 140 N); a larger F_d is replaced by the cap and F_d_capped set"});
    v(&P::contact_fixes, {"contact_fixes", "", within(0, 1e6), "fixes averaged into the contact point (link frame), also while engaged; beyond this many the mean forgets with weight 1/contact_fixes (0: the paper's single fix latched at engagement). Camera: one fix per frame (30 Hz: 300 is 10 s); proprioceptive: one per cycle with a valid fix (1 kHz: 300 is 0.3 s)"});
    v(&P::contact_gap, {"contact_gap", "s", above(0, 60), "while not engaged, a camera fix after a longer gap starts a new contact mean (a new touch)"});
    v.rule("max_desired_force", [](const P& p, const std::string& at) {
      return p.max_desired_force < p.supervisor.max_force
                 ? std::string()
                 : "must be below " + at + "supervisor.max_force (got " + detail::str(p.max_desired_force) +
                       " >= " + detail::str(p.supervisor.max_force) + ")";
    });
    // dg is fitted against the residual's gravity and added to the command: they must be the
    // gravity the robot adds (use_robot_gravity with a gravity-compensating robot), or the model's
    // g that the law adds itself
    v.rule("observer.gravity_fit", [](const P& p, const std::string& at) {
      const bool same = p.observer.use_robot_gravity == p.robot_compensates_gravity;
      return !p.observer.gravity_fit.enabled() || same
                 ? std::string()
                 : "needs the residual's gravity to be the one added to the command: " + at +
                       "observer.use_robot_gravity and " + at + "robot_compensates_gravity both true or both false (got " +
                       (p.observer.use_robot_gravity ? "true" : "false") + " and " +
                       (p.robot_compensates_gravity ? "true" : "false") + ")";
    });
    v.rule("observer.gravity_fit", [](const P& p, const std::string& at) {
      return !p.observer.gravity_fit.enabled() || p.observer.tare_time > 0.0
                 ? std::string()
                 : "fits the start-up tare: " + at + "observer.tare_time must be > 0 (got 0)";
    });
  }

  /// The defaults (the paper's experiment 1) with every per-joint vector sized for n joints.
  static PipelineParams defaults(int n) { return defaultsFor<PipelineParams>(n); }
  /// Throws ConfigError naming the key and its range.
  void validate(int n) const {
    validateParams(*this, "", n);
    if (localization.source != ContactSource::kCamera) localization.proprioceptive.validate(n, "localization.proprioceptive.");
  }
};

/// One cycle's measurements. Vectors have size n.
struct Measurements {
  Eigen::VectorXd q;        ///< joint positions [rad]
  Eigen::VectorXd dq;       ///< joint velocities [rad/s]
  Eigen::VectorXd tau_msr;  ///< link-side joint torques over the last period [N m] (kMeasured)
  Eigen::VectorXd g_robot;  ///< gravity torques reported by the robot [N m] (use_robot_gravity)
  bool contact_valid = false;  ///< a located contact point is available (camera, 30 Hz; unused if localization.source is proprioceptive)
  ContactPoint contact;        ///< latest located contact (link k, p_c in link frame)
  /// [s] since the camera located `contact` (0 when it is this cycle's fix), >= 0. While
  /// engaged the latched point is kept; supervisor.camera_timeout bounds how old it may get.
  /// While contact_valid is false, the pipeline counts the age on from the last one reported.
  double contact_age = 0.0;

  void resize(int n);  ///< allocates: call at configuration
};

/// Everything the pipeline computed this cycle.
struct PipelineOutput {
  Eigen::VectorXd tau;      ///< commanded torque [N m], size n (excludes g if the robot adds it)
  Mode mode = Mode::kIdle;
  bool mode_changed = false;
  StopReason stop_reason = StopReason::kNone;  ///< reason of the last stop or fault
  FrameStatus frame_status = FrameStatus::kNoFrame;
  ForceEstimate force;      ///< F_hat, rank and singular values of J_c
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  ///< task frame (world <- task)
  bool contact_available = false;
  ContactPoint contact;     ///< the contact point used this cycle
  Eigen::Vector3d x_c = Eigen::Vector3d::Zero();     ///< its world position [m]
  Eigen::Vector3d xdot_c = Eigen::Vector3d::Zero();  ///< its world velocity [m/s]
  HybridControllerDiagnostics control;               ///< valid while engaged
  bool torque_saturated = false;  ///< tau was clipped to the torque limits this cycle
  EngageBlocker engage_blocker = EngageBlocker::kNone;
  double F_d = 0.0;               ///< [N] the desired force used (after the cap)
  bool F_d_capped = false;        ///< ControlReference::F_d exceeded max_desired_force
  double joint_margin = 0.0;      ///< [rad] min_i distance of q_i to its nearer limit
  /// The proprioceptive localizer's answer this cycle (localization.source proprioceptive or
  /// fused; status kNoForce otherwise), and whether it was used (fused: inside the gate).
  ProprioceptiveFix localization;
  bool localization_used = false;
};

class Pipeline {
 public:
  /// Validates every parameter and sizes every buffer. Throws ConfigError. dt: the control
  /// period [s], [1e-5, 0.1], handed to every stage. `model` must outlive the pipeline.
  Pipeline(const RobotModel& model, PipelineParams params, double dt);

  /// Runs the whole chain for one period. No allocation; never throws. On invalid input (a wrong
  /// size, a non-finite value, a value outside PipelineParams::input_bounds, an invalid contact)
  /// or a non-finite computed torque, the pipeline enters Mode::kFault with the reason and
  /// commands zero torque for that cycle (the robot's own gravity compensation still acts); from
  /// the next valid cycle on, kFault holds the posture it finds (joint PD, HoldParams) until
  /// reset(). The torque it returns is always finite and within the torque limits.
  const PipelineOutput& update(const Measurements& meas, const ControlReference& ref) noexcept;

  /// Back to the state after construction: the observer integral and its bias are cleared and
  /// the start-up tare runs again (so call it with the arm at rest and untouched), the latched
  /// contact, the controller's integral and the supervisor (kFault included) are cleared. The
  /// next update() captures the hold posture. No allocation.
  void reset() noexcept;

  const PipelineParams& params() const { return params_; }
  double dt() const { return dt_; }
  const RobotModel& model() const { return model_; }
  const RobotData& data() const { return data_; }
  const ResidualObserverState& observerState() const { return obs_state_; }
  /// The gravity fit to the start-up tare (observer.gravity_fit; docs/method.md#gravity-fit).
  const GravityFitState& gravityFit() const { return fit_state_; }
  const HybridController& controller() const { return controller_; }
  const HybridControllerState& controllerState() const { return ctrl_state_; }
  const SupervisorState& supervisorState() const { return sup_state_; }
  const PipelineOutput& output() const { return out_; }

 private:
  // the chain, one stage per function, in the order update() calls them
  StopReason checkInputs(const Measurements& meas, const ControlReference& ref) const;
  void updateResidual(const Measurements& meas) noexcept;    ///< model and observer
  void updateContact(const Measurements& meas) noexcept;     ///< the contact point to use
  void estimateForce() noexcept;                             ///< estimator and task frame
  Mode supervise(const Measurements& meas, const ControlReference& ref) noexcept;  ///< limits, supervisor
  void commandTorque(Mode mode, const Measurements& meas) noexcept;  ///< law, brake or hold
  void limitTorque() noexcept;                               ///< torque limits, applied torque
  const PipelineOutput& fault(StopReason why) noexcept;      ///< zero torque, kFault

  void holdTorque(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq,
                  const Eigen::VectorXd& target);
  void brakeTorque(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq);
  bool locateProprioceptive(const Measurements& meas, bool latched) noexcept;  ///< true: a fix to use this cycle
  void clearContactMean() noexcept;

  /// A running mean of one touch's fixes per link (link frame), and their counts; the link with
  /// the most fixes is the mean's. Sized at configuration; add() and clear() do not allocate.
  struct ContactMean {
    Eigen::Matrix3Xd mean;
    Eigen::VectorXd count;
    int link = 0;  ///< the link with the most fixes (0: none yet)
    void resize(int n);
    void clear() noexcept;
    void add(const ContactPoint& c, int memory) noexcept;  ///< memory: contact_fixes
    ContactPoint point() const noexcept { return ContactPoint{link, mean.col(link - 1)}; }
  };

  const RobotModel& model_;
  PipelineParams params_;
  double dt_;
  DynamicsRequest dynamics_;  ///< the terms this configuration uses (fixed at construction)
  RobotData data_;
  ResidualObserver observer_;
  GravityFit gravity_fit_;
  ForceEstimator estimator_;
  TaskFrame frame_;
  HybridController controller_;
  Supervisor supervisor_;
  std::optional<ProprioceptiveLocalizer> localizer_;  ///< localization.source proprioceptive or fused
  ProprioceptiveLocalizerState localizer_state_;

  ResidualObserverState obs_state_;
  GravityFitState fit_state_;
  bool fit_pending_ = true;  ///< fit when the start-up tare completes
  TaskFrameState frame_state_;
  HybridControllerState ctrl_state_;
  SupervisorState sup_state_;

  PipelineOutput out_;
  ControlReference ref_;  ///< the reference after the F_d cap
  Eigen::VectorXd tau_in_, beta_, g_used_, q_hold_, acc_, tau_applied_prev_;
  Eigen::VectorXd cdq_delayed_;  ///< C(q_{k-1}, dq_c) dq_c, for the central-difference residual
  Eigen::VectorXd g_residual_;  ///< g_used + dg(q) - dg(q0): the residual's gravity
  Eigen::VectorXd q_brake_;     ///< the brake's target: where the stop came to rest [rad]
  Eigen::VectorXd brake_lead_;  ///< (damping - brake_gain) / stiffness per joint, >= 0 by the rule [s]
  bool has_brake_ = false;      ///< q_brake_ is set for the current stop
  bool saturated_prev_ = false;  ///< the last torque was clipped: the law's anti-windup input
  double contact_age_ = 0.0;  ///< [s] age of the camera fix (see Measurements::contact_age)
  ContactPoint latched_;
  ContactMean fixes_;  ///< the current touch's fixes (the camera's, or the localizer's): the contact used
  double last_fix_age_ = std::numeric_limits<double>::infinity();  ///< previous cycle's contact_age
  bool has_hold_ = false;
  ContactPoint camera_fix_;       ///< fused: the camera's point (the mean of the touch's fixes; the latest with contact_fixes 0)
  ContactMean camera_fixes_;      ///< fused: the touch's camera fixes, whose mean is the prior and the gate
  double camera_fix_age_ = 0.0;   ///< [s] its age (Measurements::contact_age, counted on without one)
  double last_camera_age_ = std::numeric_limits<double>::infinity();  ///< fused: previous cycle's contact_age
  bool has_camera_fix_ = false;
  ContactPoint proprio_fix_;      ///< the latest proprioceptive fix used (contact_fixes = 0)
};

}  // namespace hfvc
