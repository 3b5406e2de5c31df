#include "hfvc/model/robot_model.hpp"

#include "hfvc/common/validation.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/parsers/urdf.hpp>
#include <console_bridge/console.h>
#include <urdf_parser/urdf_parser.h>

#include <atomic>
#include <cassert>
#include <cmath>
#include <fstream>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>

namespace hfvc {
namespace {

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("robot model: cannot open URDF file '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

Eigen::Isometry3d toIsometry(const urdf::Pose& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  T.linear() = Eigen::Quaterniond(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z).toRotationMatrix();
  return T;
}

// urdfdom reports a value it cannot read (mass="nan", "abc", "1e400") through console_bridge and
// goes on with the element's defaults: such a link loads with zero mass and inertia, and the
// model computes the wrong gravity without a word. While a URDF is parsed, console_bridge's
// errors are collected here instead of printed, and any error refuses the file
// (docs/model.md#urdf-errors).
//
// The handler is never destroyed: console_bridge keeps a pointer to the handler it replaced
// (restorePreviousOutputHandler() swaps the two), so after a parse it points here. Outside a
// parse it prints as console_bridge's default handler does. console_bridge calls log() under
// its own lock.
class UrdfErrorHandler final : public console_bridge::OutputHandler {
 public:
  static UrdfErrorHandler& instance() {
    static auto* handler = new UrdfErrorHandler;  // (never deleted: see above)
    return *handler;
  }
  void log(const std::string& text, console_bridge::LogLevel level, const char* filename, int line) override {
    if (!collecting_.load()) {
      fallback_.log(text, level, filename, line);
      return;
    }
    if (level < console_bridge::CONSOLE_BRIDGE_LOG_ERROR) {  // warnings go where they went before the parse
      if (caller_) caller_->log(text, level, filename, line);
      return;
    }
    const std::lock_guard<std::mutex> lock(text_mutex_);
    if (text_.find(text) == std::string::npos) text_ += (text_.empty() ? "" : "; ") + text;  // (each parser reports it: once is enough)
  }
  /// Collects from now on; `caller` (the handler in place, or null: none) gets the warnings
  /// meanwhile (this handler itself: they are printed, as outside a parse).
  void start(console_bridge::OutputHandler* caller) {
    const std::lock_guard<std::mutex> lock(text_mutex_);
    text_.clear();
    caller_ = caller == this ? &fallback_ : caller;
    collecting_.store(true);
  }
  void pause() noexcept { collecting_.store(false); }
  /// The errors collected by the last start().
  std::string stop() {
    pause();
    const std::lock_guard<std::mutex> lock(text_mutex_);
    return text_;
  }

 private:
  std::atomic<bool> collecting_{false};
  console_bridge::OutputHandler* caller_ = nullptr;
  std::mutex text_mutex_;
  std::string text_;
  console_bridge::OutputHandlerSTD fallback_;
};

// Collects console_bridge's errors from construction to finish(), one parse at a time (the
// handler is process-wide); the caller's handler and log level are put back in finish() or, if
// the parse throws, in the destructor.
class UrdfErrors {
 public:
  UrdfErrors() : lock_(mutex()), previous_(console_bridge::getOutputHandler()), level_(console_bridge::getLogLevel()) {
    UrdfErrorHandler& h = UrdfErrorHandler::instance();
    h.start(previous_);  // warnings to the caller's handler; none if it had none (noOutputHandler)
    console_bridge::useOutputHandler(&h);  // (then the level: no other thread's error reaches the caller's handler)
    if (level_ > console_bridge::CONSOLE_BRIDGE_LOG_ERROR) console_bridge::setLogLevel(console_bridge::CONSOLE_BRIDGE_LOG_ERROR);
  }
  ~UrdfErrors() { restore(); }
  UrdfErrors(const UrdfErrors&) = delete;
  UrdfErrors& operator=(const UrdfErrors&) = delete;
  /// Puts the caller's handler and level back; the errors logged since construction ("" if
  /// none), "; "-separated.
  std::string finish() {
    restore();
    return UrdfErrorHandler::instance().stop();
  }

 private:
  void restore() noexcept {
    if (restored_) return;
    restored_ = true;
    console_bridge::setLogLevel(level_);  // (the level first: see the constructor)
    console_bridge::useOutputHandler(previous_);
    UrdfErrorHandler::instance().pause();
  }
  static std::mutex& mutex() {
    static std::mutex m;
    return m;
  }
  std::lock_guard<std::mutex> lock_;
  console_bridge::OutputHandler* previous_;
  console_bridge::LogLevel level_;
  bool restored_ = false;
};

}  // namespace

RobotModel RobotModel::fromUrdf(const std::string& urdf_path, const Eigen::VectorXd& armature) {
  const std::string xml = readFile(urdf_path);
  // urdfdom's reports: a fatal error's reason (Pinocchio's exception does not say it), or the
  // values urdfdom could not read and replaced by defaults
  const std::string refused = " (hfvc refuses a URDF that urdfdom reports an error in: urdfdom would go on with defaults,"
                              " such as a zero mass)";
  pinocchio::Model model;
  urdf::ModelInterfaceSharedPtr urdf_model;
  std::string fatal, reported;
  bool threw = false;
  {
    UrdfErrors errors;
    try {
      pinocchio::urdf::buildModelFromXML(xml, model);
    } catch (const std::exception& e) {
      threw = true;
      fatal = e.what();
    }
    if (!threw) urdf_model = urdf::parseURDF(xml);
    reported = errors.finish();
  }
  if (threw)
    throw std::invalid_argument("robot model: cannot parse URDF '" + urdf_path + "': " + fatal +
                                (reported.empty() ? std::string() : " (urdfdom: " + reported + ")"));
  if (!reported.empty()) throw std::invalid_argument("robot model: URDF '" + urdf_path + "': " + reported + refused);
  if (!urdf_model) throw std::invalid_argument("robot model: urdfdom cannot parse '" + urdf_path + "'");

  std::vector<std::vector<LinkCylinder>> geometry(static_cast<size_t>(model.nv));
  for (std::size_t f = 0; f < model.frames.size(); ++f) {
    const auto& frame = model.frames[f];
    if (frame.type != pinocchio::BODY) continue;
    const auto joint = static_cast<int>(frame.parentJoint);
    if (joint < 1 || joint > model.nv) continue;
    const urdf::LinkConstSharedPtr link = urdf_model->getLink(frame.name);
    if (!link) continue;
    Eigen::Isometry3d body_in_joint = Eigen::Isometry3d::Identity();
    body_in_joint.translation() = frame.placement.translation();
    body_in_joint.linear() = frame.placement.rotation();
    for (const auto& col : link->collision_array) {
      if (!col || !col->geometry || col->geometry->type != urdf::Geometry::CYLINDER) continue;
      const auto* cyl = static_cast<const urdf::Cylinder*>(col->geometry.get());
      LinkCylinder c;
      c.pose_in_link = body_in_joint * toIsometry(col->origin);
      c.radius = cyl->radius;
      c.length = cyl->length;
      geometry[static_cast<size_t>(joint - 1)].push_back(c);
    }
  }
  RobotModel parsed(std::move(model), std::move(geometry));
  return armature.size() != 0 ? parsed.withArmature(armature) : parsed;
}

RobotModel RobotModel::withArmature(const Eigen::VectorXd& armature) const {
  if (armature.size() != model_.nv)
    throw std::invalid_argument("robot.armature: must have " + std::to_string(model_.nv) + " entries (got " +
                                std::to_string(armature.size()) + ")");
  for (Eigen::Index i = 0; i < armature.size(); ++i)
    if (!(armature[i] >= 0.0) || !std::isfinite(armature[i]))
      throw std::invalid_argument("robot.armature[" + std::to_string(i) + "]: must be finite and >= 0 kg m^2");
  pinocchio::Model model = model_;
  model.armature = armature;
  return RobotModel(std::move(model), geometry_);
}

// The chain's physical parameters, as the URDF gives them: a NaN, a negative mass, an inertia
// that is not positive semi-definite, limits out of order or not positive would give a model
// that loads and then computes nonsense (found in review: mass="-2.7" gave g ~ 1e30).
void RobotModel::checkPhysics() const {
  const int n = static_cast<int>(model_.nv);
  auto where = [&](int k) {
    return "robot model: link " + std::to_string(k) + " (joint " + model_.names[static_cast<size_t>(k)] + "): ";
  };
  for (int k = 1; k <= n; ++k) {
    const auto& I = model_.inertias[static_cast<size_t>(k)];
    if (!std::isfinite(I.mass()) || I.mass() < 0.0)
      throw std::invalid_argument(where(k) + "mass must be finite and >= 0 kg (got " + detail::str(I.mass()) + ")");
    if (!I.lever().allFinite()) throw std::invalid_argument(where(k) + "centre of mass must be finite");
    const Eigen::Matrix3d J = I.inertia().matrix();
    if (!J.allFinite()) throw std::invalid_argument(where(k) + "inertia must be finite");
    const double smallest = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(J, Eigen::EigenvaluesOnly).eigenvalues()[0];
    if (smallest < -1e-9 * std::max(1.0, J.norm()))
      throw std::invalid_argument(where(k) + "inertia must be positive semi-definite (smallest eigenvalue " + detail::str(smallest) +
                                  " kg m^2)");
    const auto i = static_cast<Eigen::Index>(k - 1);
    const double lo = model_.lowerPositionLimit[i], hi = model_.upperPositionLimit[i];
    if (std::isnan(lo) || std::isnan(hi) || !(lo < hi))
      throw std::invalid_argument(where(k) + "lower position limit must be below the upper (got [" + detail::str(lo) + ", " + detail::str(hi) + "])");
    // velocity 0: not given (no speed cap, no plausibility bound; supervisor and InputBounds);
    // effort 0 would clip every command to zero torque, so it must be given
    if (!(model_.velocityLimit[i] >= 0.0))
      throw std::invalid_argument(where(k) + "velocity limit must be >= 0 (0: not given) (got " + detail::str(model_.velocityLimit[i]) + ")");
    if (!(model_.effortLimit[i] > 0.0))
      throw std::invalid_argument(where(k) + "effort limit must be > 0 (got " + detail::str(model_.effortLimit[i]) + ")");
  }
  // and the chain as a whole: a positive-definite mass matrix, here at q = 0 clamped into the limits
  pinocchio::Data data(model_);
  const Eigen::VectorXd q = Eigen::VectorXd::Zero(n).cwiseMax(model_.lowerPositionLimit).cwiseMin(model_.upperPositionLimit);
  pinocchio::crba(model_, data, q);
  data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
  Eigen::LLT<Eigen::MatrixXd> llt(data.M);
  if (!data.M.allFinite() || llt.info() != Eigen::Success)
    throw std::invalid_argument("robot model: the URDF's inertias give a mass matrix that is not positive definite "
                                "(a link without mass or inertia beyond a joint, or a zero joint axis)");
}

RobotModel::RobotModel(pinocchio::Model model, std::vector<std::vector<LinkCylinder>> geometry)
    : model_(std::move(model)), geometry_(std::move(geometry)) {
  const int n = static_cast<int>(model_.nv);
  if (n < 1) throw std::invalid_argument("robot model: needs at least 1 joint (got 0)");
  if (model_.nq != model_.nv)
    throw std::invalid_argument("robot model: only 1-DoF revolute/prismatic joints are supported (nq = " +
                                std::to_string(model_.nq) + ", nv = " + std::to_string(model_.nv) + ")");
  if (static_cast<int>(model_.njoints) != n + 1)
    throw std::invalid_argument("robot model: expected one joint per DoF (njoints = " +
                                std::to_string(model_.njoints) + ", nv = " + std::to_string(n) + ")");
  for (int k = 1; k <= n; ++k) {
    if (static_cast<int>(model_.parents[static_cast<size_t>(k)]) != k - 1)
      throw std::invalid_argument("robot model: joint " + std::to_string(k) + " (" + model_.names[static_cast<size_t>(k)] +
                                  ") is not a child of joint " + std::to_string(k - 1) +
                                  ": only serial chains are supported");
    if (model_.joints[static_cast<size_t>(k)].nv() != 1)
      throw std::invalid_argument("robot model: joint " + std::to_string(k) + " is not 1-DoF");
  }
  if (geometry_.empty()) geometry_.resize(static_cast<size_t>(n));
  if (static_cast<int>(geometry_.size()) != n)
    throw std::invalid_argument("robot model: geometry has " + std::to_string(geometry_.size()) +
                                " links, expected " + std::to_string(n));

  link_names_.assign(static_cast<size_t>(n), std::string());
  for (const auto& frame : model_.frames) {
    const auto j = static_cast<int>(frame.parentJoint);
    if (frame.type == pinocchio::BODY && j >= 1 && j <= n && link_names_[static_cast<size_t>(j - 1)].empty())
      link_names_[static_cast<size_t>(j - 1)] = frame.name;
  }
  for (int k = 1; k <= n; ++k)
    if (link_names_[static_cast<size_t>(k - 1)].empty()) link_names_[static_cast<size_t>(k - 1)] = "link" + std::to_string(k);

  checkPhysics();
  model_no_gravity_ = model_;
  model_no_gravity_.gravity.setZero();
  q_min_ = model_.lowerPositionLimit;
  q_max_ = model_.upperPositionLimit;
  dq_max_ = model_.velocityLimit;
  tau_max_ = model_.effortLimit;
}

const std::string& RobotModel::linkName(int k) const {
  if (k < 1 || k > n())
    throw std::out_of_range("robot model: link index " + std::to_string(k) + " outside 1.." + std::to_string(n()));
  return link_names_[static_cast<size_t>(k - 1)];
}

const std::vector<LinkCylinder>& RobotModel::linkGeometry(int k) const {
  if (k < 1 || k > n())
    throw std::out_of_range("robot model: link index " + std::to_string(k) + " outside 1.." + std::to_string(n()));
  return geometry_[static_cast<size_t>(k - 1)];
}

double RobotModel::distanceToLinkSurface(int k, const Eigen::Vector3d& p_link) const {
  double best = std::numeric_limits<double>::infinity();
  for (const LinkCylinder& c : linkGeometry(k)) {
    const double d = c.signedDistance(p_link);
    if (std::abs(d) < std::abs(best)) best = d;
  }
  return best;
}

void RobotModel::validateContact(const ContactPoint& c, double max_distance) const {
  if (c.link < 1 || c.link > n())
    throw std::invalid_argument("contact.link: must be in [1, " + std::to_string(n()) + "] (got " +
                                std::to_string(c.link) + ")");
  if (!c.p_link.allFinite()) throw std::invalid_argument("contact.p_link: must be finite (got NaN or Inf)");
  const double d = distanceToLinkSurface(c.link, c.p_link);
  if (std::isfinite(d) && std::abs(d) > max_distance) {
    std::ostringstream os;
    os << "contact.p_link: point [" << c.p_link.transpose() << "] m is " << std::abs(d) << " m from the surface of link "
       << c.link << " (" << linkName(c.link) << "); allowed at most " << max_distance << " m";
    throw std::invalid_argument(os.str());
  }
}

RobotData::RobotData(const RobotModel& model)
    : model(&model),
      pin(model.pinocchio()),
      M(Eigen::MatrixXd::Zero(model.n(), model.n())),
      M_llt(model.n()),
      Cdq(Eigen::VectorXd::Zero(model.n())),
      p(Eigen::VectorXd::Zero(model.n())),
      C(Eigen::MatrixXd::Zero(model.n(), model.n())),
      CTdq(Eigen::VectorXd::Zero(model.n())),
      g(Eigen::VectorXd::Zero(model.n())),
      J_c(Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, model.n())),
      Y_load(Eigen::Matrix<double, Eigen::Dynamic, 4>::Zero(model.n(), 4)),
      pin_regressor(model.pinocchio()),
      J6_work(Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, model.n())),
      zero_n(Eigen::VectorXd::Zero(model.n())) {
  M_llt.compute(Eigen::MatrixXd::Identity(model.n(), model.n()));
}

void computeDynamics(const RobotModel& model, RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                     const Eigen::Ref<const Eigen::VectorXd>& dq, const DynamicsRequest& request) {
  const pinocchio::Model& pm = model.pinocchio();
  pinocchio::Data& pd = data.pin;
  assert(q.size() == pm.nq && dq.size() == pm.nv);

  // crba (WORLD) also fills the joint placements oMi and the world joint Jacobians data.J,
  // the same columns oMi.act(S) that computeJointJacobians writes.
  pinocchio::crba(pm, pd, q, pinocchio::Convention::WORLD);
  pd.M.triangularView<Eigen::StrictlyLower>() = pd.M.transpose().triangularView<Eigen::StrictlyLower>();
  data.M = pd.M;
  data.M_llt.compute(data.M);
  data.p.noalias() = data.M * dq;

  if (request.coriolis_matrix) {
    computeCoriolis(model, data, q, dq);
    // Only the velocities and the accelerations with ddq = 0 are missing for the contact
    // kinematics: with them the classical acceleration of a point is J' dq.
    pinocchio::forwardKinematics(pm, pd, q, dq, data.zero_n);
  } else {
    // C dq = RNEA(q, dq, ddq = 0) without gravity. Its forward pass leaves the velocities v, and
    // in a_gf the spatial accelerations with ddq = 0 plus gravity's; with zero gravity that is
    // exactly what forwardKinematics(q, dq, 0) writes into a, so it is copied instead of a pass.
    data.Cdq = pinocchio::rnea(model.pinocchioNoGravity(), pd, q, dq, data.zero_n);
    for (std::size_t i = 1; i < pd.a.size(); ++i) pd.a[i] = pd.a_gf[i];
  }
  // (after the copy: the gravity pass overwrites a_gf)
  if (request.gravity) data.g = pinocchio::computeGeneralizedGravity(pm, pd, q);
  data.kinematics_ready = true;
}

void computeCoriolis(const RobotModel& model, RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                     const Eigen::Ref<const Eigen::VectorXd>& dq) {
  pinocchio::computeCoriolisMatrix(model.pinocchio(), data.pin, q, dq);
  data.kinematics_ready = false;  // its forward pass rewrote the placements and velocities at (q, dq)
  data.C = data.pin.C;
  data.Cdq.noalias() = data.C * dq;
  data.CTdq.noalias() = data.C.transpose() * dq;
}

void computeCoriolisProduct(const RobotModel& model, RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q,
                            const Eigen::Ref<const Eigen::VectorXd>& dq, Eigen::Ref<Eigen::VectorXd> Cdq) {
  assert(q.size() == model.n() && dq.size() == model.n() && Cdq.size() == model.n());
  Cdq = pinocchio::rnea(model.pinocchioNoGravity(), data.pin, q, dq, data.zero_n);
  data.kinematics_ready = false;
}

void computeLoadGravityRegressor(const RobotModel& model, RobotData& data, const Eigen::Ref<const Eigen::VectorXd>& q) {
  const pinocchio::Model& pm = model.pinocchio();
  assert(q.size() == pm.nq);
  // tau = Y pi with pi_i = (m, m c, I) per body (Pinocchio's order); at dq = ddq = 0, tau = g(q)
  pinocchio::computeJointTorqueRegressor(pm, data.pin_regressor, q, data.zero_n, data.zero_n);
  data.Y_load = data.pin_regressor.jointTorqueRegressor.middleCols<4>(10 * (model.n() - 1));
}

void computeContactKinematics(const RobotModel& model, RobotData& data, const ContactPoint& c) {
  const pinocchio::Model& pm = model.pinocchio();
  pinocchio::Data& pd = data.pin;
  const auto joint = static_cast<pinocchio::JointIndex>(c.link);
  const pinocchio::SE3 placement(Eigen::Matrix3d::Identity(), c.p_link);
  assert(data.kinematics_ready && "computeContactKinematics needs computeDynamics first");

  data.x_c = pd.oMi[joint].act(c.p_link);
  data.J6_work.setZero();
  pinocchio::getFrameJacobian(pm, pd, joint, placement, pinocchio::LOCAL_WORLD_ALIGNED, data.J6_work);
  data.J_c = data.J6_work.topRows<3>();
  data.xdot_c = pinocchio::getFrameVelocity(pm, pd, joint, placement, pinocchio::LOCAL_WORLD_ALIGNED).linear();
  data.dJc_dq =
      pinocchio::getFrameClassicalAcceleration(pm, pd, joint, placement, pinocchio::LOCAL_WORLD_ALIGNED).linear();
}

}  // namespace hfvc
