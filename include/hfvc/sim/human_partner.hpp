// hfvc simulation — the human partner: a hand that reaches a point of a link and pushes
// through a compliant, unilateral contact.
//
// The hand is a half-space with outward normal -d (d: push direction = direction of the force
// on the robot). Its surface point h(t) = x0 + depth(t) d(t) + tangential follow. The robot
// point x penetrates by delta = (h - x).d; the normal force is max(0, K delta + D delta'),
// along d. Tangentially the hand follows the contact point with a first-order lag; the lag
// stretches a soft tangential spring (stiffness k_t), capped by a friction cone (mu).
// Timeline: approach (the hand closes the gap) -> push (the hand presses until it feels
// push_force, following the point if the robot yields) -> collaborate (the hand holds its
// position, with tremor and a slowly wandering direction; the robot regulates the force) ->
// sudden extra push (extra_push_depth deeper) -> release (the hand withdraws).
#pragma once

#include <Eigen/Core>

#include <random>
#include <string>

namespace hfvc::sim {

struct HumanParams {
  Eigen::Vector3d direction = Eigen::Vector3d::UnitY();  ///< push direction (world), normalized on use
  double stiffness = 500.0;          ///< [N/m] hand stiffness, [50, 1e4]
  double damping = 10.0;             ///< [N s/m] hand damping, [0, 200]
  double tangential_stiffness = 50;  ///< [N/m] drag from the lagging hand, [0, 1e4]
  double friction = 0.5;             ///< [-] cap of the tangential force / normal force, [0, 2]
  double tangential_lag = 0.1;       ///< [s] time constant of the hand following the point, (0, 10]
  double t_approach = 0.3;           ///< [s] the hand starts moving
  double approach_time = 0.4;        ///< [s] duration of the approach
  double approach_gap = 0.03;        ///< [m] starting distance of the hand from the point, (0, 1]
  double push_force = 10.0;          ///< [N] force the hand presses with at the end of the push, (0, 200]
  double push_time = 0.3;            ///< [s] duration of the push
  double t_extra_push = 10.0;        ///< [s] start of the sudden extra push
  double extra_push_depth = 0.03;    ///< [m] added indentation, [0, 0.2]
  double extra_push_time = 0.15;     ///< [s]
  int extra_pushes = 1;              ///< number of extra pushes, each extra_push_depth deeper, [1, 10]
  double extra_push_interval = 0.5;  ///< [s] between the starts of successive extra pushes, (0, 100]
  double t_release = 11.0;           ///< [s] start of the release (> t_extra_push)
  double release_time = 0.05;        ///< [s] duration of the withdrawal
  double release_distance = 0.1;     ///< [m] how far the hand withdraws past the surface
  double direction_wander = 2.0;     ///< [deg] amplitude of the slow wander of d, [0, 30]
  double wander_frequency = 0.15;    ///< [Hz]
  double tremor_amplitude = 3e-4;    ///< [m] physiological tremor along d, [0, 0.01]
  double tremor_frequency = 9.0;     ///< [Hz]
  unsigned seed = 2;
  /// A hand that arrives on a robot that may be moving (the second hand, Scenario::human2): it
  /// exerts no force before t_approach, is placed relative to where the point is at t_approach
  /// (not at t = 0), and its push ramps from the force it already feels at the end of the
  /// approach. Off for the first hand, which arrives on an arm held at rest.
  bool arrives_late = false;
  /// Throws ConfigError; `prefix` names the keys ("human." or "human2.").
  void validate(const std::string& prefix = "human.") const;
};

class HumanPartner {
 public:
  explicit HumanPartner(HumanParams params);
  /// The hand starts relative to the contact point's position x0 at t = 0.
  void reset(const Eigen::Vector3d& x0);
  /// Force on the robot [N, world] at time t for the point at x [m] moving at xd [m/s].
  /// Call at every physics step, with non-decreasing t.
  Eigen::Vector3d force(double t, const Eigen::Vector3d& x, const Eigen::Vector3d& xd);

  /// Push direction d(t) (unit, world).
  Eigen::Vector3d direction(double t) const;
  /// Offset [m] of the hand along d from its held position: extra push and release only.
  double offset(double t) const;
  const HumanParams& params() const { return p_; }
  /// Hand surface point at the last call [m].
  const Eigen::Vector3d& hand() const { return h_; }

 private:
  HumanParams p_;
  Eigen::Vector3d d0_, e1_, e2_;
  Eigen::Vector3d x0_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d tangential_ = Eigen::Vector3d::Zero();  ///< hand's tangential position (lagging)
  Eigen::Vector3d h_ = Eigen::Vector3d::Zero();
  double t_last_ = 0.0, phase_ = 0.0;
  bool started_ = false;
  bool anchored_ = false;  ///< arrives_late: x0_ was set at t_approach
  double push_start_force_ = 0.0;  ///< arrives_late: the force felt when the push began [N]
  bool pushing_ = false;
  double hand_n_ = 0.0;   ///< hand surface position along d0, relative to x0 [m]
};

}  // namespace hfvc::sim
