// hfvc — controller stage: hybrid force/velocity control at the contact point,
// paper eqs. (16)-(23), in the corrected, dynamically decoupled form (docs/method.md).
//
//   tau = M a + C dq [+ g] - J_c^T F_hat
//   a   = J_c^# ( R_t a_c + Rdot_t tx_c' - J_c' dq ) + P_c q0'',
//   q0'' = -K_N dq + K_PN (q_N - q) + K_JL phi(q)   (K_PN = K_JL = 0: the paper's null-space damping)
//   (posture_projection = kinematic: the K_PN and K_JL terms act through P_k = I - J_c^+ J_c,
//    J_c^+ = J_c^T (J_c J_c^T)^-1, instead of P_c; the damping always acts through P_c)
//   phi_i = (z - (q_i - q_lo,i))+ - (z - (q_hi,i - q_i))+   (z: joint_limit_zone; a spring off the limits)
//   J_c^# = M^-1 J_c^T M_d,  M_d = (J_c M^-1 J_c^T)^-1,  P_c = I - J_c^# J_c
//
// In the ideal closed loop (exact model and force) this gives tx_c'' = a_c: three decoupled
// double integrators in the task frame. The printed (16)/(22) carry an extra M_d^-1 in front
// of R_t a_c, which couples the task axes through the contact inertia; it is dropped here.
//
// a_c = [nu'_u, nu'_v, a_z] in the task frame [u v w], w along F_hat:
//   velocity PI (20):  nu' = nud' + K_nu (nud - nu) + K_nu_i e_nu   (the paper's K_i),  e_nu = int (nud - nu) dt
//   force loop (19):   y_f is the displacement INTO the human, along -w (y_f' = -w.x_c'):
//                      y_f'' = k_df (sat(s k_f/k_df (F_d - |F_hat|)) - y_f'),   a_z = -y_f''
//                      s in (0, 1] scales k_f down against a stiff hand (contact_stiffness.hpp)
//                      which is the printed k_f e_f - k_df y_f' while |k_f e_f / k_df| is
//                      below max_force_speed. The saturation (an extension) bounds the
//                      speed at which the robot closes on, or backs away from, the person:
//                      unbounded, k_f F_d / k_df = 4.3 m/s, and 0.55 m/s was measured at
//                      engagement on experiment 1 (docs/method.md#force-loop-speed-limit).
//                      hfvc adds k_if int e_f to k_f e_f inside sat() (an extension; k_if = 0:
//                      the printed loop). The integral removes the steady force error
//                      k_df y_f' / (s k_f) while the hand's surface recedes at y_f', which the
//                      low scheduled gain makes large against a stiff hand
//                      (docs/method.md#force-integral).
// The posture term K_PN is an extension (docs/method.md#null-space-posture): with damping alone
// the redundancy drifts over a cyclic task (the inertia-weighted pseudo-inverse is not
// integrable), and on experiment 2 it carried joint 6 through its limit in 40 s.
// The joint-limit term K_JL is an extension too (docs/method.md#null-space-joint-limits): a
// spring that pushes each joint within joint_limit_zone of a limit back inside, through P_c
// only, so that the redundancy keeps the arm off its limits without touching the task.
// P_c is the inertia-weighted projector: on a light joint it keeps little of a push along that
// joint (LWR4 with the experiments' armature, joint 6, a contact on link 6: 22 % of it),
// because J^# moves the light joint itself to make the contact motion the push would cause.
// posture_projection = kinematic puts the two terms through P_k, which keeps most of it (71 %
// there): docs/method.md#null-space-projection.
// With y_f measured along +w, as the printed text reads, the loop is unstable against a
// compliant hand (docs/method.md#force-loop-sign); the sign above is the stable one.
#pragma once

#include "hfvc/controller/contact_stiffness.hpp"
#include "hfvc/common/params.hpp"
#include "hfvc/model/robot_model.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

namespace hfvc {

/// The projector the null-space posture (K_PN) and joint-limit (K_JL) terms act through
/// (docs/method.md#null-space-projection). Either keeps the contact's motion exact.
enum class PostureProjection {
  kDynamic,    ///< P_c = I - J_c^# J_c, inertia-weighted, as the damping (the paper's projector)
  kKinematic,  ///< P_k = I - J_c^+ J_c, J_c^+ = J_c^T (J_c J_c^T)^-1: unweighted
};
inline constexpr std::array<Choice<PostureProjection>, 2> kPostureProjectionChoices{
    {{"dynamic", PostureProjection::kDynamic}, {"kinematic", PostureProjection::kKinematic}}};

struct HybridControllerParams {
  double k_f = 5.3;                                  ///< [m/(s^2 N)]
  double k_df = 18.5;                                ///< [1/s]
  Eigen::Vector2d K_nu = Eigen::Vector2d(60, 60);    ///< [1/s]
  Eigen::Vector2d K_nu_i = Eigen::Vector2d(135, 135);  ///< [1/s^2]
  Eigen::VectorXd K_N;                               ///< n [1/s]
  Eigen::VectorXd K_PN;                              ///< n [1/s^2]
  double K_JL = 0.0;                                 ///< [1/s^2]
  double joint_limit_zone = 0.3;                     ///< [rad]
  PostureProjection posture_projection = PostureProjection::kDynamic;
  double max_force_speed = 0.1;                      ///< [m/s]
  /// Contact retention (an extension; 0: off). The force loop backs away from the person no
  /// faster than v_r = |F_hat| / (K_r (1/k_df + 1/K_I)), K_I the observer rate, the speed it can
  /// stop from before the force it holds runs out on a hand of stiffness K_r: y_f'' is the larger
  /// of (19)'s k_df (sat(...) - y_f') and the brake k_r (-v_r - y_f'). With k_r >= k_df the brake
  /// never wins while y_f' >= -v_r and (19) asks for no more than v_r; from rest it leaves (19)'s
  /// full drive alone while k_r v_r >= k_df max_force_speed, i.e. |F_hat| >= 2.28 N at K_r = 5000
  /// N/m and the other defaults (docs/method.md#retention).
  double retention_stiffness = 0.0;                  ///< [N/m]
  double retention_gain = 300.0;                     ///< [1/s]
  double integral_limit = 0.05;                      ///< [m]
  /// Integral gain of the force loop (an extension; 0: the paper's (19)). Scaled with k_f by the
  /// stiffness schedule. The integral of e_f is frozen while |e_f| > stiffness.max_force_error
  /// (engagement, pushes, releases), while the speed target saturates or the torque was
  /// clipped, and bounded so that its own speed target stays within max_force_speed. Linear
  /// loop against a hand (K, D) with the residual's lag (rate K_I):
  /// s^4/K_I + (1 + k_df/K_I) s^3 + (k_df + c k_f D) s^2 + c (k_f K + k_if D) s + c k_if K,
  /// c the schedule's scale (docs/method.md#force-integral).
  double k_if = 10.0;                                ///< [m/(s^3 N)]
  double min_inverse_inertia = 1e-4;                 ///< [1/kg]
  /// Stiffness-aware force gain (an extension): k_f is scaled down when the estimated contact
  /// stiffness exceeds the design value (contact_stiffness.hpp, docs/method.md#stiffness).
  ContactStiffnessParams stiffness;

  template <class V>
  static void describe(V& v) {
    using P = HybridControllerParams;
    v(&P::k_f, {"k_f", "m/(s^2 N)", above(0, 1e3), "force error gain k_f, eq. (19)"});
    v(&P::k_df, {"k_df", "1/s", above(0, 1e4), "damping k_df along the force, eq. (19)"});
    v(&P::K_nu, {"K_nu", "1/s", above(0, 1e4), "velocity gains K_nu, eq. (20)"});
    v(&P::K_nu_i, {"K_nu_i", "1/s^2", above(0, 1e6), "velocity integral gains K_i of eq. (20)"});
    v(&P::K_N, {"K_N", "1/s", above(0, 1e4), "null-space damping, q0'' = -K_N dq", 15.0});
    v(&P::K_PN, {"K_PN", "1/s^2", within(0, 1e4), "null-space posture gains toward q at engagement, q0'' += K_PN (q_N - q) (extension; 0: the paper's law)", 0.0});
    v(&P::K_JL, {"K_JL", "1/s^2", within(0, 1e4), "null-space joint-limit gain: q0'' += K_JL (z - d) away from a limit a joint is within d < z of (extension; 0: the paper's law)"});
    v(&P::joint_limit_zone, {"joint_limit_zone", "rad", above(0, 10), "the distance z from a joint limit within which K_JL pushes the joint back"});
    v(&P::posture_projection, {"posture_projection", "", {}, "the null-space projector of the K_PN and K_JL terms: dynamic, P_c = I - J^# J (inertia-weighted, as the damping), or kinematic, I - J^+ J (keeps a push on a light joint)"},
      std::span<const Choice<PostureProjection>>(kPostureProjectionChoices));
    v(&P::max_force_speed, {"max_force_speed", "m/s", above(0, 10), "bound on the force loop's speed target |k_f e_f / k_df| along the force"});
    v(&P::retention_stiffness, {"retention_stiffness", "N/m", within(0, 1e6), "contact retention (extension; 0: off): the force loop backs away no faster than |F_hat| / (K_r (1/k_df + 1/K_I)), the speed it can stop from before the force runs out on a hand of stiffness K_r"});
    v(&P::retention_gain, {"retention_gain", "1/s", above(0, 1e4), "gain k_r of the retention brake k_r (-v_r - y_f'), at least k_df; from rest it leaves (19)'s drive alone while |F_hat| >= K_r (1/k_df + 1/K_I) k_df max_force_speed / k_r"});
    v(&P::integral_limit, {"integral_limit", "m", above(0, 10), "anti-windup clamp of each entry of int(nu_d - nu)"});
    v(&P::k_if, {"k_if", "m/(s^3 N)", within(0, 1e4), "integral gain of the force loop (extension; 0: the paper's (19)), scaled with k_f by the stiffness schedule"});
    v(&P::min_inverse_inertia, {"min_inverse_inertia", "1/kg", above(0, 1e3), "the law refuses a contact whose smallest eigenvalue of J_c M^-1 J_c^T is below this (singular)"});
    v.group(&P::stiffness, "stiffness");
    v.rule("retention_gain", [](const P& p, const std::string& at) -> std::string {
      if (p.retention_stiffness == 0.0 || p.retention_gain >= p.k_df) return "";
      return "must be at least " + at + "k_df while " + at + "retention_stiffness > 0, else the brake overrides (19) "
             "even where (19) asks for less than the retention speed (got " + detail::str(p.retention_gain) + " < " + detail::str(p.k_df) + " 1/s)";
    });
  }
  void validate(int n) const { validateParams(*this, "control.", n); }
};

/// Reference for one cycle. F_d [N] > 0, nu_d [m/s] and nud' [m/s^2] in the (u, v) plane.
struct ControlReference {
  double F_d = 15.0;
  Eigen::Vector2d nu_d = Eigen::Vector2d::Zero();
  Eigen::Vector2d dnu_d = Eigen::Vector2d::Zero();
};

struct HybridControllerState {
  Eigen::Vector2d e_nu = Eigen::Vector2d::Zero();   ///< int (nud - nu) dt [m]
  double e_f_int = 0.0;                             ///< int e_f dt of the force loop [N s]
  Eigen::VectorXd q_N;       ///< n null-space posture reference [rad] (sized by reset())
  ContactStiffnessState stiffness;  ///< the online stiffness estimate (reset by reset())
};

/// What the law computed this cycle (for logs and tests).
struct HybridControllerDiagnostics {
  Eigen::Vector3d a_c = Eigen::Vector3d::Zero();     ///< task-frame acceleration command [m/s^2]
  Eigen::Vector3d tx_dot = Eigen::Vector3d::Zero();  ///< contact velocity in the task frame [m/s]
  Eigen::Vector2d nu = Eigen::Vector2d::Zero();      ///< (u, v) velocity [m/s]
  double e_f = 0.0;                                  ///< F_d - |F_hat| [N]
  double lambda_min = 0.0;   ///< smallest eigenvalue of J_c M^-1 J_c^T [1/kg]
  bool windup = false;       ///< the integral hit its clamp this cycle
  bool force_speed_limited = false;  ///< the force loop's speed target was saturated, or the retention brake acted
  double K_hat = 0.0;        ///< estimated contact stiffness along w [N/m]
  double k_f_scale = 1.0;    ///< k_f used = k_f * k_f_scale, in (0, 1]
};

class HybridController {
 public:
  /// Validates; allocates workspace. dt: the control period [s], [1e-5, 0.1]. observer_rate
  /// [1/s]: the rate at which |F_hat| lags the contact force, the residual observer's gain K_I
  /// (its smallest); the stiffness fit lags y_f' alike. include_gravity: add g(q) to tau (false:
  /// the robot compensates gravity itself, as the LWR4 and the Franka arms do).
  /// q_lower, q_upper [rad] (size n, lower < upper): the joint limits K_JL keeps off; required
  /// when K_JL > 0, else ignored (not checked).
  HybridController(int n, HybridControllerParams params, double dt, double observer_rate, bool include_gravity = false,
                   const Eigen::VectorXd& q_lower = {}, const Eigen::VectorXd& q_upper = {});
  int n() const { return n_; }
  double dt() const { return dt_; }
  bool includesGravity() const { return include_gravity_; }
  const ContactStiffnessFilter& stiffnessFilter() const { return stiffness_filter_; }

  /// Clears the velocity and force integrals and sets the posture reference q_N to `q` (size n,
  /// [rad]). Sizes q_N on its first call only: later calls do not allocate.
  void reset(HybridControllerState& s, const Eigen::Ref<const Eigen::VectorXd>& q) const;

  /// One cycle. `data` holds computeDynamics + computeContactKinematics at (q [rad], dq [rad/s]);
  /// R is the task frame (world <- task), F_hat the estimated force [N, world]. hold_integral:
  /// anti-windup by conditional integration; the caller sets it when it clipped the previous
  /// cycle's torque at the actuator limits, and then neither integral advances this cycle.
  /// Writes tau (size n) [N m]. Returns false (tau untouched) if the contact is singular, if an
  /// input (q, dq, R, F_hat, the reference, data's M, J_c, xdot_c, J_c' dq) has a wrong size or a
  /// non-finite entry, or if the torque would not be finite; in the last case the integral and
  /// the stiffness fit restart, so nothing non-finite is carried to the next cycle.
  /// Precondition: reset(s, ...) was called once. No allocation.
  bool compute(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
               const Eigen::Ref<const Eigen::VectorXd>& dq, const Eigen::Matrix3d& R,
               const Eigen::Vector3d& F_hat, const ControlReference& ref, bool hold_integral,
               HybridControllerState& s, Eigen::Ref<Eigen::VectorXd> tau, HybridControllerDiagnostics& diag);

  const HybridControllerParams& params() const { return params_; }

 private:
  bool inputsUsable(const RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                    const Eigen::Ref<const Eigen::VectorXd>& dq, const Eigen::Matrix3d& R, const Eigen::Vector3d& F_hat,
                    const ControlReference& ref, const HybridControllerState& s,
                    const Eigen::Ref<Eigen::VectorXd>& tau) const;
  bool contactPseudoInverse(const RobotData& data, HybridControllerDiagnostics& diag);  ///< J^#, M_d
  Eigen::Vector2d velocityLoop(const ControlReference& ref, bool hold_integral, HybridControllerState& s,
                               HybridControllerDiagnostics& diag) const;  ///< (20): nu'
  double forceLoop(double f, bool hold_integral, HybridControllerState& s,
                   HybridControllerDiagnostics& diag) const;  ///< (19): y_f''

  int n_;
  double dt_;
  bool include_gravity_;
  HybridControllerParams params_;
  ContactStiffnessFilter stiffness_filter_;
  Eigen::Matrix<double, Eigen::Dynamic, 3> X_;      ///< M^-1 J_c^T
  Eigen::Matrix<double, Eigen::Dynamic, 3> Jpinv_;  ///< J_c^# (inertia-weighted)
  Eigen::VectorXd q_lower_, q_upper_;               ///< the joint limits K_JL keeps off [rad]
  Eigen::VectorXd q0_, a_, tau_;
  Eigen::VectorXd posture_;                         ///< K_PN (q_N - q) + K_JL phi [rad/s^2]
  bool has_posture_ = false;                        ///< K_PN or K_JL is non-zero
  bool kinematic_posture_ = false;                  ///< has_posture_ and the kinematic projector
  double retention_time_ = 0.0;                     ///< 1/k_df + 1/K_I [s]: how long a back-off takes to stop
  Eigen::LLT<Eigen::Matrix3d> lambda_llt_;
  Eigen::LLT<Eigen::Matrix3d> jjt_llt_;             ///< J_c J_c^T (kinematic projection)
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig_;
};

}  // namespace hfvc
