// hfvc — the whole chain in one real-time entry point.
//
//   Pipeline pipe(model, params);                 // configuration: validates and allocates
//   loop at 1/dt:  const PipelineOutput& out = pipe.update(measurements, references);
//                  send out.tau to the robot (without gravity if the robot compensates it)
//
// Each update(), in order:
//   model      computeDynamics(q, dq)                     M, C dq, p = M dq; C, g where used
//   observer   residual r, eq. (7), from the joint torque and beta = C^T dq - g
//   estimator  F_hat = (J_c^T)^# r, eq. (9), at the contact point (latched once engaged)
//   frame      R_t = [u v w], w = F_hat/|F_hat|, eqs. (10)-(15) corrected
//   supervisor idle / engaged / stopping / hold / fault
//   controller engaged: hybrid law (16)-(23) corrected; otherwise hold or brake in joint space
//
// update() never allocates, throws, locks or does I/O (tests/test_realtime.cpp checks the
// allocation part with a counting allocator).
#pragma once

#include "hfvc/controller/hybrid_controller.hpp"
#include "hfvc/estimator/force_estimator.hpp"
#include "hfvc/frame/task_frame.hpp"
#include "hfvc/model/robot_model.hpp"
#include "hfvc/observer/residual_observer.hpp"
#include "hfvc/supervisor/supervisor.hpp"

#include <limits>

namespace hfvc {

/// Which torque feeds the residual (docs/method.md#residual-inputs).
enum class ObserverTorque {
  kMeasured,   ///< the link-side joint torque sensors (LWR4: msrJntTrq): excludes motor friction
  kCommanded,  ///< last commanded torque + the gravity compensation the robot adds
};

/// Which velocity feeds the residual's momentum p = M q' (docs/method.md#residual).
enum class ObserverVelocity {
  kMeasured,           ///< Measurements::dq as given (exact in simulation; lags if filtered)
  kCentralDifference,  ///< (q_k - q_{k-2}) / 2dt at q_{k-1}: no lag; the residual runs one sample late
};

/// Joint-space laws used outside engagement. Accelerations are scaled by M (computed torque).
struct HoldParams {
  Eigen::VectorXd K_p;   ///< n posture stiffness [1/s^2], (0, 1e5]
  Eigen::VectorXd K_d;   ///< n posture damping [1/s], (0, 1e4]
  double K_brake = 20.0; ///< braking: ddq = -K_brake dq [1/s], (0, 1e4]
  void validate(int n) const;
};

/// Plausibility bounds on the measurements (docs/safety.md#input-guard). A sample outside them is
/// invalid input, exactly like a NaN: no real arm reports it, so it is a sensor or bus fault.
/// Limits the model does not give (0 or infinite in the URDF) are replaced by kUnboundedLimit.
struct InputBounds {
  static constexpr double kUnboundedLimit = 1e4;
  double position_margin = 0.5;  ///< [rad] q_i within [q_min,i - margin, q_max,i + margin], [0, 10]
  double velocity_factor = 3.0;  ///< |dq_i| <= factor dq_max,i, (0, 100]
  double torque_factor = 3.0;    ///< |tau_msr,i| <= factor tau_max,i, (0, 100]; |g_robot,i| <= tau_max,i always
                                 ///< (an arm cannot hold a posture whose gravity exceeds its torques)
  void validate() const;
};

struct PipelineParams {
  double dt = 1e-3;  ///< control period [s], [1e-5, 0.1]; copied into every stage
  ResidualObserverParams observer;
  ForceEstimatorParams estimator;
  TaskFrameParams frame;
  HybridControllerParams control;
  SupervisorParams supervisor;
  HoldParams hold;
  ObserverTorque observer_torque = ObserverTorque::kMeasured;
  ObserverVelocity observer_velocity = ObserverVelocity::kMeasured;
  /// Use the robot's reported gravity vector (Measurements::g_robot) in the residual and for
  /// the commanded-torque input; false: the model's g(q).
  bool use_robot_gravity = true;
  /// The robot adds its own gravity compensation to the command (LWR4 FRI): tau excludes g.
  bool robot_compensates_gravity = true;
  /// Bias taring at start-up, at rest before contact [s], [0, 60]. 0: no taring.
  double tare_time = 0.2;
  /// [m] a located contact must lie within this distance of the link's collision surface, (0, 1];
  /// a farther one is invalid input (kFault, StopReason::kInvalidContact).
  double contact_max_distance = 0.05;
  /// [N] cap on the desired force F_d, (0, supervisor.max_force). A larger ControlReference::F_d
  /// is replaced by the cap and PipelineOutput::F_d_capped says so. The default is well below
  /// the ISO/TS 15066 quasi-static limit for the hand (140 N).
  double max_desired_force = 50.0;
  /// [m] the estimator's smallest singular value of J_c needed to engage, (0, 1]: below it the
  /// force estimate amplifies the residual's noise by 1/sigma_min, and engagement is refused
  /// (PipelineOutput::engage_blocker = kIllConditioned).
  double min_engage_sigma = 0.05;
  InputBounds input_bounds;
  /// Camera fixes averaged into the contact point, [0, 1e6]. The contact does not move on the
  /// link, so each fix of one touch measures the same point of the link frame: the pipeline uses
  /// the running mean of the fixes (in the link frame, on the link most of them were located on)
  /// while idle and keeps averaging while engaged. Beyond this many fixes on a link the mean
  /// forgets with weight 1/contact_fixes. 0: the paper's single fix, latched at engagement.
  int contact_fixes = 300;
  /// [s] while not engaged, a fix arriving more than this after the previous one starts a new
  /// touch (a new mean), (0, 60]. Leaving engagement (entering hold) also starts a new one.
  double contact_gap = 0.2;

  /// `control` with the fields the pipeline owns filled in: dt, include_gravity (from
  /// robot_compensates_gravity) and stiffness.observer_rate (the smallest observer gain K_I).
  /// Use it to run a HybridController on its own with the same gains as the pipeline.
  HybridControllerParams controllerParams() const;

  /// Defaults of the paper's experiment 1 for an n-joint robot.
  static PipelineParams defaults(int n);
  void validate(int n) const;  ///< throws ConfigError naming the key and its range
};

/// One cycle's measurements. Vectors have size n.
struct Measurements {
  Eigen::VectorXd q;        ///< joint positions [rad]
  Eigen::VectorXd dq;       ///< joint velocities [rad/s]
  Eigen::VectorXd tau_msr;  ///< link-side joint torques over the last period [N m] (kMeasured)
  Eigen::VectorXd g_robot;  ///< gravity torques reported by the robot [N m] (use_robot_gravity)
  bool contact_valid = false;  ///< a located contact point is available (camera, 30 Hz)
  ContactPoint contact;        ///< latest located contact (link k, p_c in link frame)
  /// [s] since the camera located `contact` (0 when it is this cycle's fix), >= 0. While
  /// engaged the latched point is kept; supervisor.camera_timeout bounds how old it may get.
  double contact_age = 0.0;

  void resize(int n);  ///< allocates: call at configuration
};

/// Why the pipeline would not engage this cycle (kNone: nothing stops it; the force threshold
/// and its dwell still apply). Reported in every mode; meaningful in kIdle.
enum class EngageBlocker {
  kNone = 0,
  kObserverNotReady = 1,  ///< the residual's start-up taring is not finished
  kNoContact = 2,         ///< no located contact point
  kContactStale = 3,      ///< the last camera fix is older than supervisor.camera_timeout
  kIllConditioned = 4,    ///< estimator rank < 3 or sigma_min < min_engage_sigma
  kNoFrame = 5,           ///< |F_hat| too small for a task frame
  kNearJointLimit = 6,    ///< a joint within supervisor.min_joint_margin of a limit
};
const char* toString(EngageBlocker b);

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
};

class Pipeline {
 public:
  /// Validates every parameter and sizes every buffer. Throws ConfigError. `model` must
  /// outlive the pipeline.
  Pipeline(const RobotModel& model, PipelineParams params);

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
  const RobotModel& model() const { return model_; }
  const RobotData& data() const { return data_; }
  const ResidualObserverState& observerState() const { return obs_state_; }
  const PipelineOutput& output() const { return out_; }

 private:
  void holdTorque(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& dq);
  void brakeTorque(const Eigen::Ref<const Eigen::VectorXd>& dq);
  /// StopReason::kNone if the inputs are valid, else why not (non-finite, implausible, contact).
  StopReason checkInputs(const Measurements& meas, const ControlReference& ref) const;
  const PipelineOutput& fault(StopReason why) noexcept;  ///< zero torque, kFault
  void addContactFix(const ContactPoint& c) noexcept;
  void clearContactMean() noexcept;

  const RobotModel& model_;
  PipelineParams params_;
  DynamicsRequest dynamics_;  ///< the terms this configuration uses (fixed at construction)
  RobotData data_;
  ResidualObserver observer_;
  ForceEstimator estimator_;
  TaskFrame frame_;
  HybridController controller_;
  Supervisor supervisor_;

  ResidualObserverState obs_state_;
  TaskFrameState frame_state_;
  HybridControllerState ctrl_state_;
  SupervisorState sup_state_;

  PipelineOutput out_;
  ControlReference ref_;  ///< the reference after the F_d cap
  Eigen::VectorXd tau_in_, beta_, g_used_, q_hold_, acc_, tau_applied_prev_;
  // residual one sample late (kCentralDifference): q_{k-1}, q_{k-2}, M, torque and gravity at
  // k-1 (all from the previous cycle); C^T dq at (q_{k-1}, central-difference velocity) is in
  // data_.CTdq (computeDynamics is asked not to touch it in that mode)
  Eigen::MatrixXd M_h1_;
  Eigen::VectorXd q_h1_, q_h2_, tau_h1_, g_h1_, dq_c_, p_c_;
  int history_ = 0;
  double contact_age_ = 0.0;  ///< [s] age of the camera fix (see Measurements::contact_age)
  ContactPoint latched_;
  // running mean of the camera fixes of the current touch, per link (link frame), and the counts
  Eigen::Matrix3Xd fix_mean_;
  Eigen::VectorXd fix_count_;
  int mean_link_ = 0;  ///< the link with the most fixes (0: none yet)
  double last_fix_age_ = std::numeric_limits<double>::infinity();  ///< previous cycle's contact_age
  bool has_hold_ = false;
};

}  // namespace hfvc
