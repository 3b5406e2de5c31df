// hfvc — the plant: a MuJoCo simulation of the arm behind an LWR4-like torque interface.
//
// The controller never sees this class's ground truth: it only gets RobotReadings, what a
// real LWR4 reports through FRI in torque mode.
//
// Integration (PlantParams::integrator): RK4 at `substeps` per period (the reference), or
// MuJoCo's semi-implicit Euler (implicit in the joint damping) with the mj_step1/mj_step2 split,
// which evaluates the model once per physics step, about 5x cheaper. docs/simulation.md compares
// the two on the experiments; tests/test_plant.cpp checks Euler's first-order convergence to RK4.
//
// Per control period (ZOH): the motors apply tau_m = clip(tau_cmd + g_robot(q_msr), +-tau_max),
// where g_robot is the robot's OWN gravity model (the nominal URDF, computed with Pinocchio
// from the measured q), as the LWR4 adds its gravity compensation. The true dynamics are
// MuJoCo's, with the configured mass errors, payload and joint friction (viscous: MuJoCo
// dof_damping; Coulomb: dof_frictionloss). The human's force acts at a point of a link and is
// re-evaluated at every physics step.
#pragma once

#include "hfvc/model/robot_model.hpp"

#include <Eigen/Core>

#include <functional>
#include <memory>
#include <random>
#include <string>

struct mjModel_;
struct mjData_;

namespace hfvc::sim {

enum class Integrator { kRK4, kEuler };

struct PlantParams {
  int substeps = 4;               ///< physics steps per control period (physics dt = dt/substeps), [1, 100]
  Integrator integrator = Integrator::kRK4;  ///< RK4, or semi-implicit Euler (implicit damping)
  Eigen::VectorXd viscous;        ///< n joint viscous friction [N m s/rad], >= 0 (empty: 0)
  Eigen::VectorXd coulomb;        ///< n joint Coulomb friction [N m], >= 0 (empty: 0)
  double encoder_resolution = 0;  ///< [rad] quantization step of the encoders, >= 0 (0: none)
  double encoder_noise = 0;       ///< [rad] std of the position noise, >= 0
  bool true_velocity = false;     ///< report the true dq (ideal); else filtered differences
  double velocity_cutoff = 100;   ///< [Hz] first-order filter on position differences, > 0
  double torque_noise = 0;        ///< [N m] std of the joint torque sensor noise, >= 0
  double mass_error = 0;          ///< fraction by which the plant's link masses and inertias exceed
                                  ///< the nominal ones, on mass_error_links, (-0.9, 10)
  std::vector<int> mass_error_links;  ///< links (1..n) that carry mass_error
  double payload_mass = 0;        ///< [kg] unknown point payload on the last link, >= 0
  Eigen::Vector3d payload_com = Eigen::Vector3d(0, 0, 0.05);  ///< [m] in the last link's frame
  unsigned seed = 1;              ///< noise seed
  void validate(int n) const;     ///< throws ConfigError
};

/// What the robot reports each period (LWR4 FRI names in brackets).
struct RobotReadings {
  Eigen::VectorXd q;        ///< measured joint positions [rad]          (msrJntPos)
  Eigen::VectorXd dq;       ///< joint velocities [rad/s]: filtered differences of q
  Eigen::VectorXd tau_msr;  ///< link-side joint torques over the period [N m] (msrJntTrq)
  Eigen::VectorXd g_robot;  ///< the robot's own gravity vector at q [N m] (gravity)
};

/// Ground truth, for logs and metrics only.
struct PlantTruth {
  double t = 0;
  Eigen::VectorXd q, dq;
  Eigen::VectorXd tau_motor;                       ///< torque the motors applied [N m]
  Eigen::Vector3d contact_force = Eigen::Vector3d::Zero();     ///< on the robot, world [N]
  Eigen::Vector3d contact_point = Eigen::Vector3d::Zero();     ///< world [m]
  Eigen::Vector3d contact_velocity = Eigen::Vector3d::Zero();  ///< world [m/s]
  /// A second contact (setSecondContact; a fault: two hands at once), zero without one.
  Eigen::Vector3d second_force = Eigen::Vector3d::Zero();  ///< on the robot, world [N]
  Eigen::Vector3d second_point = Eigen::Vector3d::Zero();  ///< world [m]
  Eigen::Vector3d second_velocity = Eigen::Vector3d::Zero();  ///< world [m/s]
  bool torque_clipped = false;  ///< tau_cmd + g_robot exceeded a torque limit this period
};

/// The human's force [N, world] on the robot at time t, given the contact point's world
/// position x and velocity xd.
using ContactForceLaw = std::function<Eigen::Vector3d(double t, const Eigen::Vector3d& x, const Eigen::Vector3d& xd)>;

class MujocoPlant {
 public:
  /// Loads `urdf_path` into MuJoCo, applies the mismatch and friction. `nominal` is the robot's
  /// own model (for g_robot): normally the same URDF loaded by hfvc. Throws ConfigError or
  /// std::runtime_error naming the problem.
  MujocoPlant(const std::string& urdf_path, const RobotModel& nominal, PlantParams params, double dt);
  ~MujocoPlant();
  MujocoPlant(const MujocoPlant&) = delete;
  MujocoPlant& operator=(const MujocoPlant&) = delete;

  int n() const { return n_; }
  /// Sets the true state (at rest) and resets the sensors.
  void reset(const Eigen::VectorXd& q0);
  /// Where the human acts: a point of link k. The law may be empty (no contact).
  void setContact(const ContactPoint& c, ContactForceLaw law);
  /// Moves the contact point on its link (link frame [m]); the law stays. No validation, no allocation.
  void moveContact(const Eigen::Vector3d& p_link) { contact_.p_link = p_link; }
  /// A second point where another hand acts, at the same time as the first (a fault: the
  /// localization assumes one contact). Its force is in truth().second_force. Call it before
  /// reset(), which sets truth().second_point.
  void setSecondContact(const ContactPoint& c, ContactForceLaw law);
  /// Applies tau_cmd [N m] (without gravity: the plant adds g_robot) for one control period.
  void step(const Eigen::VectorXd& tau_cmd);
  /// The same over an actual period [s] that differs from dt (jitter injection): the
  /// physics runs for `period`, the sensors still assume dt, as the robot would.
  void step(const Eigen::VectorXd& tau_cmd, double period);

  const RobotReadings& readings() const { return read_; }
  const PlantTruth& truth() const { return truth_; }

  /// MuJoCo's joint-space inertia matrix and bias forces (C dq + g) at (q, dq), for tests.
  void dynamicsAt(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, Eigen::MatrixXd& M, Eigen::VectorXd& bias);
  /// MuJoCo's total mass of the moving links [kg].
  double movingMass() const;

 private:
  void measure();
  void stepRK4();
  void stepEuler();
  /// qfrc_applied = motor torque + the human's force at the contact (and the second hand's),
  /// from d_'s kinematics.
  void applyForces();
  /// Adds this physics step's link-side joint torque to tau_sum_.
  void accumulateLinkTorque();
  void contactKinematics(const ContactPoint& c, Eigen::Vector3d& x, Eigen::Vector3d& xd);

  int n_;
  double dt_;  ///< control period [s]
  PlantParams params_;
  const RobotModel& nominal_;
  pinocchio::Data nominal_data_;  ///< for g_robot only
  mjModel_* m_ = nullptr;
  mjData_* d_ = nullptr;
  ContactPoint contact_;
  ContactForceLaw law_;
  ContactPoint second_;
  ContactForceLaw second_law_;
  RobotReadings read_;
  PlantTruth truth_;
  Eigen::VectorXd q_msr_prev_, dq_filt_, tau_sum_;
  Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor> jacp_;  ///< contact Jacobian (MuJoCo layout)
  std::mt19937 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  bool first_measure_ = true;
};

}  // namespace hfvc::sim
