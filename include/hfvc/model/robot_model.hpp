// hfvc — model stage: the robot's rigid-body model, wrapping Pinocchio.
//
// Model/data split (as in Pinocchio): `RobotModel` is constant after construction and may be
// shared; `RobotData` holds every buffer one control cycle writes, sized once at construction.
// The compute functions below never allocate.
//
// Conventions (docs/conventions.md):
//   * n revolute joints, q [rad], dq [rad/s], torques [N m].
//   * Link k (k = 1..n) is the body moved by joints 1..k. Its frame is joint k's frame.
//   * World frame = the robot base frame (z up, gravity -9.81 m/s^2 along z).
//   * Dynamics: M(q) ddq + C(q,dq) dq + g(q) = tau + J_c^T F_c   (paper eq. (5)),
//     with C the Christoffel-consistent factorization (M' - 2C skew-symmetric).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace hfvc {

/// A point fixed on a link of the robot.
struct ContactPoint {
  int link = 0;                                          ///< link index k, 1..n
  Eigen::Vector3d p_link = Eigen::Vector3d::Zero();      ///< position in link k's frame [m]
};

/// A capped cylinder of a link's collision geometry, axis along its own local z.
struct LinkCylinder {
  Eigen::Isometry3d pose_in_link = Eigen::Isometry3d::Identity();  ///< cylinder frame in link frame
  double radius = 0.0;                                             ///< [m]
  double length = 0.0;                                             ///< total length along z [m]

  /// Signed distance [m] from a point given in the cylinder's own frame to its surface
  /// (negative inside).
  double signedDistanceLocal(const Eigen::Vector3d& p) const {
    const double dr = std::hypot(p.x(), p.y()) - radius, dz = std::abs(p.z()) - 0.5 * length;
    return std::hypot(std::max(dr, 0.0), std::max(dz, 0.0)) + std::min(std::max(dr, dz), 0.0);
  }
  /// The same for a point given in the link's frame.
  double signedDistance(const Eigen::Vector3d& p_link) const { return signedDistanceLocal(pose_in_link.inverse() * p_link); }
};

/// The robot's constant description: kinematics, inertia, limits and collision geometry.
class RobotModel {
 public:
  /// Loads a fixed-base serial chain of 1-DoF revolute joints from a URDF file.
  /// Collision cylinders are read from the URDF's <collision> elements (other shapes ignored).
  /// Throws std::invalid_argument naming the file and the problem.
  /// `armature` (size n, or empty for none) is each joint's reflected rotor inertia
  /// [kg m^2], added to the diagonal of M (URDF has no field for it).
  static RobotModel fromUrdf(const std::string& urdf_path, const Eigen::VectorXd& armature = Eigen::VectorXd());
  /// The same robot with the joints' reflected rotor inertia set to `armature` (size n) [kg m^2];
  /// no file is read again.
  RobotModel withArmature(const Eigen::VectorXd& armature) const;

  /// Wraps an existing Pinocchio model (must be a serial chain of n 1-DoF joints, joint k's
  /// parent is joint k-1). `geometry[k-1]` are link k's cylinders; may be empty.
  explicit RobotModel(pinocchio::Model model, std::vector<std::vector<LinkCylinder>> geometry = {});

  int n() const { return static_cast<int>(model_.nv); }
  const pinocchio::Model& pinocchio() const { return model_; }
  /// The same model with zero gravity (for C dq by RNEA); shares RobotData's Pinocchio data.
  const pinocchio::Model& pinocchioNoGravity() const { return model_no_gravity_; }

  const Eigen::VectorXd& positionLower() const { return q_min_; }   ///< [rad]
  const Eigen::VectorXd& positionUpper() const { return q_max_; }   ///< [rad]
  const Eigen::VectorXd& velocityLimit() const { return dq_max_; }  ///< [rad/s]
  const Eigen::VectorXd& torqueLimit() const { return tau_max_; }   ///< [N m]

  /// Name of link k (1..n) as in the URDF.
  const std::string& linkName(int k) const;
  /// Collision cylinders of link k (1..n), in link k's frame.
  const std::vector<LinkCylinder>& linkGeometry(int k) const;

  /// Signed distance [m] from a point given in link k's frame to the surface of link k's
  /// collision geometry (negative inside). +infinity when link k has no geometry.
  double distanceToLinkSurface(int k, const Eigen::Vector3d& p_link) const;

  /// Throws std::invalid_argument if `c.link` is outside 1..n, `c.p_link` is not finite, or the
  /// point lies farther than `max_distance` [m] from link k's collision surface (when known).
  void validateContact(const ContactPoint& c, double max_distance = 0.05) const;

 private:
  void checkPhysics() const;  ///< throws std::invalid_argument naming the link and the value
  pinocchio::Model model_;
  pinocchio::Model model_no_gravity_;
  std::vector<std::vector<LinkCylinder>> geometry_;
  std::vector<std::string> link_names_;
  Eigen::VectorXd q_min_, q_max_, dq_max_, tau_max_;
};

/// Mutable per-cycle buffers, grouped by the function that fills them. Sized at construction.
struct RobotData {
  explicit RobotData(const RobotModel& model);

  /// The model this data was made for (a data of another model, even of the same size, must not
  /// be passed with this one: Pinocchio's joint types would not match).
  const RobotModel* model = nullptr;
  pinocchio::Data pin;  ///< Pinocchio's own workspace

  // ---- filled by computeDynamics(q, dq, request) ----
  Eigen::MatrixXd M;                   ///< n x n inertia matrix, symmetric [kg m^2]
  Eigen::LLT<Eigen::MatrixXd> M_llt;   ///< Cholesky factorization of M
  Eigen::VectorXd Cdq;                 ///< C dq [N m]
  Eigen::VectorXd p;                   ///< generalized momentum M dq [N m s]
  Eigen::MatrixXd C;                   ///< n x n Christoffel-consistent Coriolis matrix [kg m^2/s]
                                       ///< (request.coriolis_matrix; also computeCoriolis)
  Eigen::VectorXd CTdq;                ///< C^T dq [N m], for the residual on the measured dq (as C)
  Eigen::VectorXd g;                   ///< n gravity torques [N m] (request.gravity)
  /// Pinocchio's kinematics block holds the state of the last computeDynamics call, which
  /// computeContactKinematics reads (computeCoriolis and computeCoriolisProduct clear it: they
  /// leave another state).
  bool kinematics_ready = false;

  // ---- filled by computeContactKinematics(contact), after computeDynamics ----
  Eigen::Vector3d x_c = Eigen::Vector3d::Zero();       ///< contact point, world [m]
  Eigen::Vector3d xdot_c = Eigen::Vector3d::Zero();    ///< J_c dq, world [m/s]
  Eigen::Matrix<double, 3, Eigen::Dynamic> J_c;        ///< 3 x n contact Jacobian, world [m/rad]
  Eigen::Vector3d dJc_dq = Eigen::Vector3d::Zero();    ///< J_c' dq, world [m/s^2]

  // ---- filled by computeLoadGravityRegressor(q) ----
  /// n x 4: the gravity torque of a load on the last link is Y_load [m, m c] (m [kg], c [m] in
  /// the last link's frame) [N m/kg, N m/(kg m)]
  Eigen::Matrix<double, Eigen::Dynamic, 4> Y_load;
  pinocchio::Data pin_regressor;  ///< Pinocchio's workspace for the regressor (keeps `pin` intact)

  Eigen::Matrix<double, 6, Eigen::Dynamic> J6_work;    ///< workspace (6 x n)
  Eigen::VectorXd zero_n;                              ///< n zeros (ddq = 0 for J' dq)
};

/// Which of the optional terms computeDynamics computes. M, its Cholesky, C dq, p and the
/// kinematics are always filled; skipped terms keep their previous values.
struct DynamicsRequest {
  /// C and C^T dq (Pinocchio's computeCoriolisMatrix). When false, C dq comes from RNEA on the
  /// gravity-free model, which is cheaper, and C, C^T dq are not touched.
  bool coriolis_matrix = true;
  bool gravity = true;  ///< g (skip it when the robot reports and compensates gravity)
};

/// Fills RobotData's dynamics block at the state (q [rad], dq [rad/s]), both of size n:
/// M (and its Cholesky), C dq, p = M dq and, as requested, C, C^T dq and g. Also leaves
/// Pinocchio's kinematics (placements, velocities, zero-ddq accelerations, joint Jacobians)
/// ready for computeContactKinematics. Does not allocate. Sizes must match (checked in debug
/// builds). tests/test_model.cpp checks that every request gives the same shared terms.
void computeDynamics(const RobotModel& model, RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                     const Eigen::Ref<const Eigen::VectorXd>& dq, const DynamicsRequest& request = {});

/// Fills only C, C dq and C^T dq at (q [rad], dq [rad/s]), one Pinocchio pass; M, p and g are
/// left as they were. Its pass rewrites Pinocchio's kinematics at (q, dq), so it clears
/// kinematics_ready (computeDynamics sets it again). For the velocity-dependent terms at a second
/// velocity where M(q) is already known. computeDynamics calls it. Does not allocate.
void computeCoriolis(const RobotModel& model, RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                     const Eigen::Ref<const Eigen::VectorXd>& dq);

/// C dq alone at (q [rad], dq [rad/s]) into Cdq [N m]: RNEA on the gravity-free model with
/// ddq = 0, about half the cost of computeCoriolis' matrix. Leaves RobotData's other fields alone
/// but overwrites Pinocchio's kinematics workspace (and clears kinematics_ready), so call it
/// before the cycle's computeDynamics
/// (the central-difference residual's C dq at sample k-1). Does not allocate.
void computeCoriolisProduct(const RobotModel& model, RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                            const Eigen::Ref<const Eigen::VectorXd>& dq, Eigen::Ref<Eigen::VectorXd> Cdq);

/// Fills Y_load at q [rad]: the columns of Pinocchio's joint-torque regressor, at zero velocity
/// and acceleration, for the mass and the first mass moment of the last link's body. Uses its own
/// Pinocchio workspace, so the state of the last computeDynamics call stays. Does not allocate.
/// tests/test_model.cpp checks it against computeDynamics' g(q) on a model with the load added.
void computeLoadGravityRegressor(const RobotModel& model, RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q);

/// Fills x_c, xdot_c, J_c and J_c' dq for the point `c`, at the state of the last
/// computeDynamics call. The last n-k columns of J_c are zero. Does not allocate.
/// Preconditions: 1 <= c.link <= n (checked by RobotModel::validateContact at the boundary) and
/// data.kinematics_ready (checked in debug builds, and by the Python binding).
void computeContactKinematics(const RobotModel& model, RobotData& data, const ContactPoint& c);

}  // namespace hfvc
