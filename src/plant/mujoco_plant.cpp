#include "hfvc/plant/mujoco_plant.hpp"

#include "hfvc/common/validation.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <mujoco/mujoco.h>
#include <pinocchio/algorithm/rnea.hpp>

#include <cmath>
#include <stdexcept>

namespace hfvc::sim {

void PlantParams::validate(int n) const {
  if (substeps < 1 || substeps > 100)
    throw ConfigError("plant.substeps: must be an integer in [1, 100] (got " + std::to_string(substeps) + ")");
  if (viscous.size() != 0) {
    requireSize("plant.viscous", viscous.size(), n);
    for (Eigen::Index i = 0; i < n; ++i) requireRange("plant.viscous[" + std::to_string(i) + "]", viscous[i], 0.0, 1e3, false, "N m s/rad");
  }
  if (coulomb.size() != 0) {
    requireSize("plant.coulomb", coulomb.size(), n);
    for (Eigen::Index i = 0; i < n; ++i) requireRange("plant.coulomb[" + std::to_string(i) + "]", coulomb[i], 0.0, 1e3, false, "N m");
  }
  requireRange("plant.encoder_resolution", encoder_resolution, 0.0, 0.1, false, "rad");
  requireRange("plant.encoder_noise", encoder_noise, 0.0, 0.1, false, "rad");
  requireRange("plant.velocity_cutoff", velocity_cutoff, 0.0, 1e5, true, "Hz");
  requireRange("plant.torque_noise", torque_noise, 0.0, 100.0, false, "N m");
  requireRange("plant.mass_error", mass_error, -0.9, 10.0, false);
  for (int k : mass_error_links)
    if (k < 1 || k > n)
      throw ConfigError("plant.mass_error_links: each link must be in [1, " + std::to_string(n) + "] (got " +
                        std::to_string(k) + ")");
  requireRange("plant.payload_mass", payload_mass, 0.0, 100.0, false, "kg");
  if (!payload_com.allFinite()) throw ConfigError("plant.payload_com: must be finite (got NaN or Inf)");
}

namespace {
// Adds a point mass mp at p (body frame) to a body's mass, COM and inertia ellipsoid.
void addPointMass(mjModel* m, int b, double mp, const Eigen::Vector3d& p) {
  const double m0 = m->body_mass[b];
  const Eigen::Vector3d c0(m->body_ipos + 3 * b);
  const Eigen::Quaterniond q0(m->body_iquat[4 * b], m->body_iquat[4 * b + 1], m->body_iquat[4 * b + 2],
                              m->body_iquat[4 * b + 3]);
  const Eigen::Matrix3d R0 = q0.toRotationMatrix();
  const Eigen::Matrix3d I0 = R0 * Eigen::Vector3d(m->body_inertia + 3 * b).asDiagonal() * R0.transpose();
  const double m1 = m0 + mp;
  const Eigen::Vector3d c1 = (m0 * c0 + mp * p) / m1;
  auto shift = [](double mass, const Eigen::Vector3d& d) {  // parallel-axis term
    return Eigen::Matrix3d(mass * (d.squaredNorm() * Eigen::Matrix3d::Identity() - d * d.transpose()));
  };
  const Eigen::Matrix3d I1 = I0 + shift(m0, c0 - c1) + shift(mp, p - c1);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(I1);
  Eigen::Matrix3d V = eig.eigenvectors();
  if (V.determinant() < 0) V.col(2) *= -1.0;
  const Eigen::Quaterniond q1(V);
  m->body_mass[b] = m1;
  for (int i = 0; i < 3; ++i) {
    m->body_ipos[3 * b + i] = c1[i];
    m->body_inertia[3 * b + i] = eig.eigenvalues()[i];
  }
  m->body_iquat[4 * b] = q1.w();
  m->body_iquat[4 * b + 1] = q1.x();
  m->body_iquat[4 * b + 2] = q1.y();
  m->body_iquat[4 * b + 3] = q1.z();
}
}  // namespace

MujocoPlant::MujocoPlant(const std::string& urdf_path, const RobotModel& nominal, PlantParams params, double dt)
    : n_(nominal.n()), dt_(dt), params_(std::move(params)), nominal_(nominal), nominal_data_(nominal.pinocchio()),
      rng_(params_.seed) {
  requireRange("dt", dt, 1e-5, 0.1, false, "s");
  params_.validate(n_);
  char err[1000] = "";
  m_ = mj_loadXML(urdf_path.c_str(), nullptr, err, sizeof(err));
  if (!m_) throw std::runtime_error("plant: MuJoCo cannot load '" + urdf_path + "': " + err);
  if (m_->nv != n_ || m_->nq != n_) {
    const std::string msg = "plant: MuJoCo model has nv = " + std::to_string(m_->nv) + ", expected " + std::to_string(n_);
    mj_deleteModel(m_);
    throw std::runtime_error(msg);
  }
  m_->opt.timestep = dt_ / params_.substeps;
  m_->opt.integrator = params_.integrator == Integrator::kRK4 ? mjINT_RK4 : mjINT_EULER;
  m_->opt.disableflags |= mjDSBL_CONTACT;  // the human is a force law, not a MuJoCo contact
  // One arm is one constraint island: discovering islands only costs time (the solution is the same).
  m_->opt.disableflags |= mjDSBL_ISLAND;
  for (int i = 0; i < n_; ++i) {
    m_->dof_damping[i] = params_.viscous.size() ? params_.viscous[i] : 0.0;
    m_->dof_frictionloss[i] = params_.coulomb.size() ? params_.coulomb[i] : 0.0;
    m_->dof_armature[i] = nominal.pinocchio().armature[i];  // the same rotor inertia as the robot's model
  }
  // Link k is MuJoCo body k (world is body 0); check by name.
  for (int k = 1; k <= n_; ++k) {
    const int b = mj_name2id(m_, mjOBJ_BODY, nominal.linkName(k).c_str());
    if (b != k) {
      mj_deleteModel(m_);
      throw std::runtime_error("plant: MuJoCo body for link " + std::to_string(k) + " (" + nominal.linkName(k) +
                               ") has id " + std::to_string(b));
    }
  }
  for (int k : params_.mass_error_links) {
    m_->body_mass[k] *= 1.0 + params_.mass_error;
    for (int i = 0; i < 3; ++i) m_->body_inertia[3 * k + i] *= 1.0 + params_.mass_error;
  }
  if (params_.payload_mass > 0.0) addPointMass(m_, n_, params_.payload_mass, params_.payload_com);
  d_ = mj_makeData(m_);

  read_.q = read_.dq = read_.tau_msr = read_.g_robot = Eigen::VectorXd::Zero(n_);
  truth_.q = truth_.dq = truth_.tau_motor = Eigen::VectorXd::Zero(n_);
  q_msr_prev_ = dq_filt_ = tau_sum_ = Eigen::VectorXd::Zero(n_);
  jacp_.setZero(3, n_);
  reset(Eigen::VectorXd::Zero(n_));
}

MujocoPlant::~MujocoPlant() {
  if (d_) mj_deleteData(d_);
  if (m_) mj_deleteModel(m_);
}

void MujocoPlant::reset(const Eigen::VectorXd& q0) {
  mj_resetData(m_, d_);
  for (int i = 0; i < n_; ++i) d_->qpos[i] = q0[i];
  mj_forward(m_, d_);  // also leaves what mj_step1 computes, which stepEuler() relies on
  first_measure_ = true;
  truth_.t = 0.0;
  truth_.contact_force.setZero();
  truth_.second_force.setZero();
  tau_sum_.setZero();
  measure();
}

void MujocoPlant::setContact(const ContactPoint& c, ContactForceLaw law) {
  nominal_.validateContact(c, 1.0);
  contact_ = c;
  law_ = std::move(law);
}

void MujocoPlant::setSecondContact(const ContactPoint& c, ContactForceLaw law) {
  nominal_.validateContact(c, 1.0);
  second_ = c;
  second_law_ = std::move(law);
}

void MujocoPlant::contactKinematics(const ContactPoint& c, Eigen::Vector3d& x, Eigen::Vector3d& xd) {
  const int b = c.link;
  const Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(d_->xmat + 9 * b);
  x = Eigen::Vector3d(d_->xpos + 3 * b) + R * c.p_link;
  mj_jac(m_, d_, jacp_.data(), nullptr, x.data(), b);
  xd = jacp_ * Eigen::Map<const Eigen::VectorXd>(d_->qvel, n_);
}

void MujocoPlant::step(const Eigen::VectorXd& tau_cmd, double period) {
  const double nominal = m_->opt.timestep;
  m_->opt.timestep = period / params_.substeps;
  step(tau_cmd);
  m_->opt.timestep = nominal;
}

void MujocoPlant::step(const Eigen::VectorXd& tau_cmd) {
  // Motor torque for this period: command + the robot's own gravity compensation, clipped.
  truth_.torque_clipped = false;
  const Eigen::VectorXd& lim = nominal_.torqueLimit();
  for (int i = 0; i < n_; ++i) {
    const double t = tau_cmd[i] + read_.g_robot[i];
    const double c = std::min(std::max(t, -lim[i]), lim[i]);
    if (c != t || !std::isfinite(t)) truth_.torque_clipped = true;
    truth_.tau_motor[i] = std::isfinite(c) ? c : 0.0;
  }
  tau_sum_.setZero();
  if (params_.integrator == Integrator::kRK4)
    stepRK4();
  else
    stepEuler();
  measure();
}

void MujocoPlant::stepRK4() {
  for (int s = 0; s < params_.substeps; ++s) {
    if (law_ || second_law_) {  // mj_step's own evaluation comes after the forces are set
      mj_kinematics(m_, d_);
      mj_comPos(m_, d_);
    }
    applyForces();
    mj_step(m_, d_);
    truth_.t += m_->opt.timestep;
    accumulateLinkTorque();
  }
  mj_forward(m_, d_);
}

void MujocoPlant::applyForces() {
  for (int i = 0; i < n_; ++i) d_->qfrc_applied[i] = truth_.tau_motor[i];
  truth_.contact_force.setZero();
  truth_.second_force.setZero();
  const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
  Eigen::Vector3d x, xd;
  if (law_) {
    contactKinematics(contact_, x, xd);
    truth_.contact_force = law_(truth_.t, x, xd);
    mj_applyFT(m_, d_, truth_.contact_force.data(), zero.data(), x.data(), contact_.link, d_->qfrc_applied);
  }
  if (second_law_) {
    contactKinematics(second_, x, xd);
    truth_.second_force = second_law_(truth_.t, x, xd);
    mj_applyFT(m_, d_, truth_.second_force.data(), zero.data(), x.data(), second_.link, d_->qfrc_applied);
  }
}

void MujocoPlant::accumulateLinkTorque() {
  // link-side torque = motor torque minus joint friction (passive: viscous, at the start of the
  // step; constraint: friction loss as solved for the step)
  for (int i = 0; i < n_; ++i) tau_sum_[i] += truth_.tau_motor[i] + d_->qfrc_passive[i] + d_->qfrc_constraint[i];
}

// Invariant: on entry d_ holds mj_step1's results (kinematics, passive and bias forces) for the
// current state (reset() and the previous step leave them), so the contact force is computed from
// them and each physics step costs one model evaluation: mj_step2 integrates, mj_step1 evaluates
// the new state.
void MujocoPlant::stepEuler() {
  for (int s = 0; s < params_.substeps; ++s) {
    applyForces();
    mj_step2(m_, d_);
    truth_.t += m_->opt.timestep;
    accumulateLinkTorque();
    mj_step1(m_, d_);
  }
}

void MujocoPlant::measure() {
  for (int i = 0; i < n_; ++i) {
    truth_.q[i] = d_->qpos[i];
    truth_.dq[i] = d_->qvel[i];
  }
  if (law_ || contact_.link >= 1) {
    Eigen::Vector3d x, xd;
    contactKinematics(contact_, x, xd);
    truth_.contact_point = x;
    truth_.contact_velocity = xd;
  }
  if (second_law_) {
    Eigen::Vector3d x, xd;
    contactKinematics(second_, x, xd);
    truth_.second_point = x;
    truth_.second_velocity = xd;
  }
  // encoders
  for (int i = 0; i < n_; ++i) {
    double q = truth_.q[i] + params_.encoder_noise * normal_(rng_);
    if (params_.encoder_resolution > 0) q = params_.encoder_resolution * std::round(q / params_.encoder_resolution);
    read_.q[i] = q;
  }
  const double dt = dt_;
  if (params_.true_velocity) {
    read_.dq = truth_.dq;
  } else if (first_measure_) {
    dq_filt_.setZero();
    read_.dq = dq_filt_;
  } else {
    const double wc = 2.0 * M_PI * params_.velocity_cutoff * dt;
    const double alpha = wc / (1.0 + wc);
    dq_filt_ += alpha * ((read_.q - q_msr_prev_) / dt - dq_filt_);
    read_.dq = dq_filt_;
  }
  q_msr_prev_ = read_.q;
  // joint torque sensors: mean link-side torque over the period, plus noise
  if (first_measure_) {
    read_.tau_msr = truth_.tau_motor;
  } else {
    read_.tau_msr = tau_sum_ / params_.substeps;
  }
  for (int i = 0; i < n_; ++i) read_.tau_msr[i] += params_.torque_noise * normal_(rng_);
  // the robot's own gravity model, at the measured q
  read_.g_robot = pinocchio::computeGeneralizedGravity(nominal_.pinocchio(), nominal_data_, read_.q);
  first_measure_ = false;
}

void MujocoPlant::dynamicsAt(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, Eigen::MatrixXd& M,
                             Eigen::VectorXd& bias) {
  mjData* d = mj_makeData(m_);
  for (int i = 0; i < n_; ++i) {
    d->qpos[i] = q[i];
    d->qvel[i] = dq[i];
  }
  mj_forward(m_, d);
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> Mr(n_, n_);
  mj_fullM(m_, d, Mr.data());
  M = Mr;
  bias = Eigen::Map<const Eigen::VectorXd>(d->qfrc_bias, n_);
  mj_deleteData(d);
}

double MujocoPlant::movingMass() const {
  double mass = 0;
  for (int b = 1; b < m_->nbody; ++b) mass += m_->body_mass[b];
  return mass;
}

}  // namespace hfvc::sim
