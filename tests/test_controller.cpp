// Controller stage: the corrected hybrid law gives decoupled double integrators in the task
// frame (NOTES 3), the printed form does not, and the force-loop sign is the stable one.
#include "hfvc/controller/hybrid_controller.hpp"
#include "hfvc/frame/task_frame.hpp"
#include "support/ideal_plant.hpp"

#include <Eigen/QR>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <random>
#include <sstream>

using namespace hfvc;

namespace {

struct ControllerTest : ::testing::Test {
  RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData data{model};
  test::IdealPlant plant{model};
  std::mt19937 rng{19};
  TaskFrame frame;

  HybridControllerParams params(bool gravity = true) {
    HybridControllerParams p;
    p.K_N = Eigen::VectorXd::Constant(7, 15.0);
    p.K_PN = Eigen::VectorXd::Constant(7, 10.0);  // the posture term must not disturb the task
    gravity_ = gravity;
    return p;
  }
  bool gravity_ = true;
  // no observer here: F_hat is exact; the stiffness fit gets the experiments' lag rate, 50/s
  HybridController make(const HybridControllerParams& p) { return HybridController(7, p, 1e-3, 50.0, gravity_); }
  Eigen::VectorXd randomQ() {
    std::uniform_real_distribution<double> u(-0.8, 0.8);
    Eigen::VectorXd q(7);
    for (int i = 0; i < 7; ++i) q[i] = u(rng) * model.positionUpper()[i];
    return q;
  }
  Eigen::VectorXd randomV() {
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    Eigen::VectorXd v(7);
    for (int i = 0; i < 7; ++i) v[i] = u(rng);
    return v;
  }
  ContactPoint randomContact(int k) {
    const LinkCylinder& c = model.linkGeometry(k).front();
    std::uniform_real_distribution<double> ang(-M_PI, M_PI), z(-0.5, 0.5);
    const double a = ang(rng);
    return {k, c.pose_in_link * Eigen::Vector3d(c.radius * std::cos(a), c.radius * std::sin(a), z(rng) * c.length)};
  }
  // phi(q), the joint-limit spring's push (docs/method.md#null-space-joint-limits), zone z.
  Eigen::VectorXd limitPush(const Eigen::VectorXd& q, double z) const {
    const Eigen::VectorXd &lo = model.positionLower(), &hi = model.positionUpper();
    Eigen::VectorXd phi(q.size());
    for (int i = 0; i < q.size(); ++i) phi[i] = std::max(0.0, z - (q[i] - lo[i])) - std::max(0.0, z - (hi[i] - q[i]));
    return phi;
  }
  // One state, two laws: a random contact on link k, the frame of a fixed F, then c0 and c1 reset
  // to q_N. dtau = tau1 - tau0, and dddq = M^-1 dtau is the change in the joint acceleration on the
  // exact plant (ddq = a). False if c0 refuses the contact; c1 refusing it alone is a failure.
  bool lawDifference(HybridController& c0, HybridController& c1, const Eigen::VectorXd& q, const Eigen::VectorXd& dq,
                     const Eigen::VectorXd& q_N, int k, Eigen::VectorXd& dtau, Eigen::VectorXd& dddq) {
    computeDynamics(model, data, q, dq);
    computeContactKinematics(model, data, randomContact(k));
    const Eigen::Vector3d F(3.0, 12.0, -2.0);
    Eigen::Matrix3d R;
    TaskFrameState fs;
    frame.update(fs, F, R);
    HybridControllerState s0, s1;
    c0.reset(s0, q_N);
    c1.reset(s1, q_N);
    HybridControllerDiagnostics d0, d1;
    Eigen::VectorXd tau0(7), tau1(7);
    const ControlReference ref;
    if (!c0.compute(data, q, dq, R, F, ref, false, s0, tau0, d0)) return false;
    if (!c1.compute(data, q, dq, R, F, ref, false, s1, tau1, d1)) {
      ADD_FAILURE() << "c1 refused a contact that c0 accepted";
      return false;
    }
    dtau = tau1 - tau0;
    dddq = data.M_llt.solve(dtau);
    return true;
  }
  // Task-frame acceleration of the contact point that the plant produces for tau, with the
  // true force F applied at the contact.
  Eigen::Vector3d taskAcceleration(const Eigen::VectorXd& q, const Eigen::VectorXd& dq, const Eigen::VectorXd& tau,
                                   const Eigen::Vector3d& F, const Eigen::Matrix3d& R) {
    const Eigen::VectorXd ddq = pinocchio::aba(model.pinocchio(), plant.data_, q, dq,
                                               Eigen::VectorXd(tau + data.J_c.transpose() * F));
    return R.transpose() * (data.J_c * ddq + data.dJc_dq);
  }
};

TEST_F(ControllerTest, TaskFrameAccelerationEqualsTheCommandOnLinksFourToSeven) {
  HybridController ctrl = make(params());
  std::normal_distribution<double> n(0.0, 1.0);
  int checked = 0;
  double worst = 0.0;
  for (int k = 4; k <= 7; ++k) {
    for (int trial = 0; trial < 100; ++trial) {
      const Eigen::VectorXd q = randomQ(), dq = randomV();
      const ContactPoint c = randomContact(k);
      computeDynamics(model, data, q, dq);
      computeContactKinematics(model, data, c);
      const Eigen::Vector3d F = Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized() * (5.0 + 20.0 * std::abs(n(rng)));
      Eigen::Matrix3d R;
      TaskFrameState fs;
      ASSERT_NE(frame.update(fs, F, R), FrameStatus::kNoFrame);
      ControlReference ref;
      ref.F_d = 15.0;
      ref.nu_d << 0.1 * n(rng), 0.1 * n(rng);
      ref.dnu_d << n(rng), n(rng);
      HybridControllerState s;
      ctrl.reset(s, q + 0.3 * randomV());  // a posture reference away from q: K_PN acts
      s.e_nu << 0.01 * n(rng), 0.01 * n(rng);
      HybridControllerDiagnostics diag;
      Eigen::VectorXd tau(7);
      if (!ctrl.compute(data, q, dq, R, F, ref, false, s, tau, diag)) continue;  // near-singular contact: refused
      const Eigen::Vector3d acc = taskAcceleration(q, dq, tau, F, R);
      const double err = (acc - diag.a_c).norm() / diag.a_c.norm();
      worst = std::max(worst, err);
      EXPECT_LT(err, 1e-8) << "link " << k << " a_c = " << diag.a_c.transpose() << " got " << acc.transpose();
      ++checked;
    }
  }
  EXPECT_GT(checked, 380);
  RecordProperty("worst_relative_error", std::to_string(worst));
}

// The printed (16): a = J^# M_d^-1 (R a_c + ...) gives x'' = M_d^-1 R a_c: a unit command on
// one task axis leaks into the others through the contact inertia.
TEST_F(ControllerTest, ThePrintedFormCouplesTheTaskAxes) {
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.3, 0.7, -0.2, -1.1, 0.5, 0.9, 0.2).finished();
  const Eigen::VectorXd dq = Eigen::VectorXd::Zero(7);
  computeDynamics(model, data, q, dq);
  computeContactKinematics(model, data, {6, Eigen::Vector3d(0.0, -0.065, 0.04)});
  const Eigen::MatrixXd X = data.M_llt.solve(Eigen::MatrixXd(data.J_c.transpose()));
  const Eigen::Matrix3d lambda_inv = data.J_c * X;
  const Eigen::Matrix3d Md = lambda_inv.inverse();
  const Eigen::MatrixXd Jpinv = X * Md;
  const Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d a_c(1.0, 0.0, 0.0);
  const Eigen::VectorXd a_printed = Jpinv * (lambda_inv * (R * a_c) - data.dJc_dq);  // J^# M_d^-1 R a_c
  const Eigen::Vector3d acc = R.transpose() * (data.J_c * a_printed + data.dJc_dq);
  EXPECT_GT((acc - a_c).norm(), 0.05) << "printed form: " << acc.transpose();
  std::ostringstream os;
  os << acc.transpose();
  RecordProperty("printed_form_task_acceleration_for_unit_u", os.str());
}

TEST_F(ControllerTest, ForceLoopPushesTowardTheHumanWhenTheForceIsTooLow) {
  for (double v_max : {10.0, 0.1}) {  // unsaturated: the printed law; saturated: the speed bound
  HybridControllerParams p = params();
  p.max_force_speed = v_max;
  HybridController ctrl = make(p);
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
  const Eigen::VectorXd dq = Eigen::VectorXd::Zero(7);
  computeDynamics(model, data, q, dq);
  computeContactKinematics(model, data, {6, Eigen::Vector3d(0.0, -0.065, 0.04)});
  const Eigen::Vector3d w = Eigen::Vector3d::UnitY();  // the human pushes the robot along +y
  Eigen::Matrix3d R;
  TaskFrameState fs;
  for (double f : {8.0, 25.0}) {
    frame.update(fs, f * w, R);
    HybridControllerState s;
    ctrl.reset(s, q);
    HybridControllerDiagnostics diag;
    Eigen::VectorXd tau(7);
    ControlReference ref;
    ref.F_d = 15.0;
    ASSERT_TRUE(ctrl.compute(data, q, dq, R, f * w, ref, false, s, tau, diag));
    const Eigen::Vector3d acc = taskAcceleration(q, dq, tau, f * w, R);
    // too little force: accelerate along -w, into the hand; too much: along +w, away from it.
    // At rest, y_f'' = k_df sat(k_f e_f / k_df) = k_f e_f when unsaturated.
    const double target = std::clamp(5.3 * (15.0 - f) / 18.5, -v_max, v_max);
    EXPECT_NEAR(acc.z(), -18.5 * target, 1e-9) << "|F| = " << f << ", v_max = " << v_max;
    EXPECT_EQ(diag.force_speed_limited, v_max < 1.0);
  }
  }
}

// Contact retention: y_f'' = max((19)'s k_df (sat(.) - y_f'), k_r (-v_r - y_f')), with
// v_r = |F_hat| / (K_r (1/k_df + 1/K_I)). From rest (19) keeps its full drive, both ways, while
// k_r v_r >= k_df max_force_speed: |F_hat| >= 2.28 N here, pinned by the cases at 2.0 and 2.5 N.
// A point backing away at 80 mm/s, faster than v_r in every case here, is braked harder than (19)
// would brake it; at 6, 17 and 25 N (19) alone would still speed it up.
TEST_F(ControllerTest, RetentionBrakesAFastBackOffAndLeavesTheDriveFromRestAlone) {
  HybridControllerParams p = params();
  p.retention_stiffness = 5000.0;  // retention_gain: the default, 300/s
  HybridController ctrl = make(p);  // K_I = 50/s
  const double T = 1.0 / 18.5 + 1.0 / 50.0, k_r = 300.0;
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
  const ContactPoint contact{6, Eigen::Vector3d(0.0, -0.065, 0.04)};
  const Eigen::Vector3d w = Eigen::Vector3d::UnitY();
  computeDynamics(model, data, q, Eigen::VectorXd::Zero(7));
  computeContactKinematics(model, data, contact);
  const Eigen::MatrixXd J = data.J_c;
  // (F_d, |F_hat|): pushing in (15, 8 and 5, 3); backing off (5, 6; 15, 17 and 15, 25: v_r = 16.2,
  // 45.9 and 67.5 mm/s); within the linear range of (19) (15, 15.2); and backing off on either
  // side of the 2.28 N level below which the brake wins even from rest (1.5, 2.0 and 2.0, 2.5)
  const std::pair<double, double> cases[] = {{15.0, 8.0}, {5.0, 3.0},   {5.0, 6.0},  {15.0, 17.0},
                                             {15.0, 25.0}, {15.0, 15.2}, {1.5, 2.0}, {2.0, 2.5}};
  for (double speed : {0.0, 0.08}) {  // the point at rest, and backing away (along +w) at 80 mm/s
    const Eigen::VectorXd dq = J.transpose() * (J * J.transpose()).ldlt().solve(speed * w);
    computeDynamics(model, data, q, dq);
    computeContactKinematics(model, data, contact);
    Eigen::Matrix3d R;
    TaskFrameState fs;
    for (const auto& [F_d, f] : cases) {
      frame.update(fs, f * w, R);
      HybridControllerState s;
      ctrl.reset(s, q);
      HybridControllerDiagnostics diag;
      Eigen::VectorXd tau(7);
      ControlReference ref;
      ref.F_d = F_d;
      ASSERT_TRUE(ctrl.compute(data, q, dq, R, f * w, ref, false, s, tau, diag));
      const double yf_acc = -taskAcceleration(q, dq, tau, f * w, R).z();
      const double yf_dot = -speed;
      const double v19 = 5.3 * (F_d - f) / 18.5;
      const double law19 = 18.5 * (std::clamp(v19, -0.1, 0.1) - yf_dot);
      const double v_r = f / (5000.0 * T);
      const std::string at = "F_d " + std::to_string(F_d) + ", |F| " + std::to_string(f) + ", speed " + std::to_string(speed);
      if (speed == 0.0 && f < 2.28) {  // below the level: the brake cuts the drive from rest
        const double brake = k_r * (-v_r - yf_dot);
        EXPECT_GT(brake, law19) << at;
        EXPECT_NEAR(yf_acc, brake, 1e-9) << at;
      } else if (speed == 0.0) {
        EXPECT_NEAR(yf_acc, law19, 1e-9) << at;
        EXPECT_EQ(diag.force_speed_limited, std::abs(v19) > 0.1) << at;
        if (f == 15.2) EXPECT_DOUBLE_EQ(s.e_f_int, 1e-3 * (F_d - f)) << "the integral runs without the brake: " << at;
      } else {
        const double brake = k_r * (-v_r - yf_dot);
        EXPECT_GT(brake, law19) << at;
        EXPECT_NEAR(yf_acc, brake, 1e-9) << at;
        EXPECT_GT(yf_acc, 0.0) << "braked: " << at;
        if (f - F_d > 1.0) EXPECT_LT(law19, 0.0) << "(19) alone still backs away faster: " << at;
        EXPECT_TRUE(diag.force_speed_limited) << at;
        // 15.2 N is within (19)'s linear range (0.2 N of error): only the brake froze the integral
        if (f == 15.2) EXPECT_EQ(s.e_f_int, 0.0) << at;
      }
    }
  }
}

// The brake must not override (19) where (19) asks for less than v_r: its gain is at least k_df.
// A rule across two keys, so `hfvc validate` and the sweep's check refuse it before any run.
TEST_F(ControllerTest, RetentionGainBelowTheForceDampingIsRefused) {
  HybridControllerParams p = params();
  p.retention_stiffness = 5000.0;
  p.retention_gain = 18.5;  // = k_df: accepted
  EXPECT_NO_THROW(p.validate(7));
  p.retention_gain = 10.0;
  try {
    p.validate(7);
    FAIL() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("control.retention_gain"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("control.k_df"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("10 < 18.5"), std::string::npos) << e.what();
  }
  p.retention_stiffness = 0.0;  // retention off: the gain does not matter
  EXPECT_NO_THROW(p.validate(7));
}

TEST_F(ControllerTest, VelocityIntegralIsClampedAgainstWindup) {
  HybridControllerParams p = params();
  p.integral_limit = 0.01;
  HybridController ctrl = make(p);
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
  computeDynamics(model, data, q, Eigen::VectorXd::Zero(7));
  computeContactKinematics(model, data, {6, Eigen::Vector3d(0.0, -0.065, 0.04)});
  Eigen::Matrix3d R;
  TaskFrameState fs;
  frame.update(fs, Eigen::Vector3d(0, 15, 0), R);
  HybridControllerState s;
  ctrl.reset(s, q);
  HybridControllerDiagnostics diag;
  Eigen::VectorXd tau(7);
  ControlReference ref;
  ref.nu_d << 1.0, -1.0;  // unreachable from rest within the window: the integral saturates
  for (int k = 0; k < 100; ++k) ctrl.compute(data, q, Eigen::VectorXd::Zero(7), R, Eigen::Vector3d(0, 15, 0), ref, false, s, tau, diag);
  EXPECT_TRUE(diag.windup);
  EXPECT_DOUBLE_EQ(s.e_nu[0], 0.01);
  EXPECT_DOUBLE_EQ(s.e_nu[1], -0.01);
}

// The posture term lives in the null space: it changes no task acceleration (J dddq = 0), and
// it moves the joints toward q_N in the metric of M (e^T M dddq = k e^T M P_c e >= 0, since
// M P_c is the M-orthogonal projector onto the null space, scaled by M).
TEST_F(ControllerTest, PostureTermActsOnlyInTheNullSpaceTowardThePosture) {
  HybridControllerParams p0 = params(), p1 = params();
  p0.K_PN.setZero();
  p1.K_PN.setConstant(10.0);
  HybridController c0 = make(p0), c1 = make(p1);
  double worst_task = 0.0;
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd q = randomQ(), dq = randomV(), q_N = q + 0.3 * randomV();
    Eigen::VectorXd dtau, dddq;
    if (!lawDifference(c0, c1, q, dq, q_N, 4 + trial % 4, dtau, dddq)) continue;
    const Eigen::VectorXd e = q_N - q;
    worst_task = std::max(worst_task, (data.J_c * dddq).norm() / dddq.norm());
    EXPECT_GE(e.dot(data.M * dddq), -1e-9 * e.norm() * (data.M * dddq).norm());
    EXPECT_GT(dddq.norm(), 1e-3);
  }
  EXPECT_LT(worst_task, 1e-9);
  RecordProperty("worst_task_leak_relative", std::to_string(worst_task));
}

// The joint-limit term lives in the null space too: it changes no task acceleration, it is zero
// while every joint is farther than joint_limit_zone from its limits, and near a limit it moves
// the joints away from it in the metric of M (phi^T M dddq = K_JL phi^T M P_c phi >= 0).
TEST_F(ControllerTest, JointLimitTermActsOnlyInTheNullSpaceAwayFromTheLimits) {
  HybridControllerParams p0 = params(), p1 = params();
  p1.K_JL = 50.0;
  p1.joint_limit_zone = 0.3;
  const Eigen::VectorXd &lo = model.positionLower(), &hi = model.positionUpper();
  HybridController c0 = make(p0), c1(7, p1, 1e-3, 50.0, gravity_, lo, hi);
  double worst_task = 0.0;
  int near = 0, far = 0;
  for (int trial = 0; trial < 60; ++trial) {
    Eigen::VectorXd q = randomQ();
    if (trial % 3 != 0) {  // two of three postures: a few joints 0-0.25 rad from a limit
      std::uniform_real_distribution<double> d(0.0, 0.25);
      for (int i = trial % 2; i < 7; i += 3) q[i] = (trial + i) % 2 ? hi[i] - d(rng) : lo[i] + d(rng);
    }
    const Eigen::VectorXd dq = randomV();
    const Eigen::VectorXd phi = limitPush(q, 0.3);
    Eigen::VectorXd dtau, dddq;
    if (!lawDifference(c0, c1, q, dq, q, 4 + trial % 4, dtau, dddq)) continue;
    if (phi.isZero()) {
      EXPECT_TRUE((dtau.array() == 0.0).all()) << "no joint within the zone: the law is unchanged";
      ++far;
      continue;
    }
    ++near;
    worst_task = std::max(worst_task, (data.J_c * dddq).norm() / dddq.norm());
    EXPECT_GE(phi.dot(data.M * dddq), -1e-9 * phi.norm() * (data.M * dddq).norm());
    EXPECT_GT(dddq.norm(), 1e-3);
  }
  EXPECT_GT(near, 30);
  EXPECT_GT(far, 5);
  EXPECT_LT(worst_task, 1e-9);
  RecordProperty("worst_task_leak_relative", std::to_string(worst_task));
}

// posture_projection = kinematic: the K_PN and K_JL terms go through P_k = I - J^+ J instead of
// P_c. Against an independent projector (Eigen's complete orthogonal decomposition of J_c): the
// change in the joint acceleration is exactly P_k (K_PN (q_N - q) + K_JL phi), so it changes no
// task acceleration and it moves the joints toward q_N and off the limits in the joint metric.
TEST_F(ControllerTest, KinematicProjectionPutsThePostureTermsThroughTheUnweightedProjector) {
  HybridControllerParams p0 = params(), p1 = params();
  p0.K_PN.setZero();
  p1.K_PN.setConstant(10.0);
  p1.K_JL = 50.0;
  p1.posture_projection = PostureProjection::kKinematic;
  const Eigen::VectorXd &lo = model.positionLower(), &hi = model.positionUpper();
  HybridController c0 = make(p0), c1(7, p1, 1e-3, 50.0, gravity_, lo, hi);
  double worst = 0.0, worst_task = 0.0;
  int checked = 0;
  for (int trial = 0; trial < 60; ++trial) {
    Eigen::VectorXd q = randomQ();
    std::uniform_real_distribution<double> d(0.0, 0.25);
    for (int i = trial % 2; i < 7; i += 3) q[i] = (trial + i) % 2 ? hi[i] - d(rng) : lo[i] + d(rng);
    const Eigen::VectorXd dq = randomV(), q_N = q + 0.3 * randomV();
    const Eigen::VectorXd phi = limitPush(q, 0.3);
    Eigen::VectorXd dtau, dddq;
    if (!lawDifference(c0, c1, q, dq, q_N, 4 + trial % 4, dtau, dddq)) continue;
    const Eigen::MatrixXd J = data.J_c;
    const Eigen::MatrixXd P_k = Eigen::MatrixXd::Identity(7, 7) - J.completeOrthogonalDecomposition().pseudoInverse() * J;
    const Eigen::VectorXd posture = 10.0 * (q_N - q) + 50.0 * phi;
    const Eigen::VectorXd expected = P_k * posture;
    worst = std::max(worst, (dddq - expected).norm() / expected.norm());
    worst_task = std::max(worst_task, (data.J_c * dddq).norm() / dddq.norm());
    EXPECT_GE(posture.dot(dddq), -1e-9 * posture.norm() * dddq.norm());  // = |P_k posture|^2
    ++checked;
  }
  EXPECT_GT(checked, 40);
  EXPECT_LT(worst, 1e-10);  // measured 2.3e-13: rounding through the M solve (cond(M) ~ 1e3-1e4)
  EXPECT_LT(worst_task, 1e-9);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3e", worst);
  RecordProperty("worst_relative_to_projector", buf);
  std::snprintf(buf, sizeof buf, "%.3e", worst_task);
  RecordProperty("worst_task_leak_relative", buf);
}

// Why the option exists. P_c is inertia-weighted: J^# makes a contact motion with the light
// joints, so P_c keeps little of a push along a light joint. LWR4 with the experiments' armature,
// a contact on link 6 and joint 6 0.19 rad from its upper limit (sample 5 of robustness_lwr4, as
// it stopped): of K_JL phi_6, P_c keeps 22 % on joint 6 and P_k 71 % (computed with numpy, 0.224
// and 0.706). The bounds below leave a third of either figure as margin.
TEST_F(ControllerTest, OnALightJointTheKinematicProjectionKeepsMostOfTheJointLimitPush) {
  const RobotModel arm = model.withArmature((Eigen::VectorXd(7) << 0.4, 0.4, 0.2, 0.2, 0.1, 0.05, 0.05).finished());
  RobotData ad{arm};
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.4707, -0.7324, 0.1042, -0.9041, 2.2332, 1.9, 1.2412).finished();
  const Eigen::VectorXd dq = Eigen::VectorXd::Zero(7);
  computeDynamics(arm, ad, q, dq);
  computeContactKinematics(arm, ad, {6, Eigen::Vector3d(-0.0611, -0.0222, 0.0743)});
  const Eigen::VectorXd &lo = arm.positionLower(), &hi = arm.positionUpper();
  const double phi6 = -(0.3 - (hi[5] - q[5]));
  for (int i = 0; i < 7; ++i)
    if (i != 5) ASSERT_GT(std::min(q[i] - lo[i], hi[i] - q[i]), 0.3) << "only joint 6 is within the zone";
  ASSERT_LT(phi6, -0.05);
  const Eigen::Vector3d F = 20.0 * Eigen::Vector3d(-0.02, -0.77, 0.64).normalized();
  Eigen::Matrix3d R;
  TaskFrameState fs;
  frame.update(fs, F, R);
  auto kept = [&](PostureProjection projection) {  // dddq_6 / (K_JL phi_6)
    HybridControllerParams p0 = params(false), p1 = params(false);
    p0.K_PN.setZero();
    p1.K_PN.setZero();
    p1.K_JL = 100.0;
    p1.posture_projection = projection;
    HybridController c0(7, p0, 1e-3, 50.0, false), c1(7, p1, 1e-3, 50.0, false, lo, hi);
    HybridControllerState s0, s1;
    c0.reset(s0, q);
    c1.reset(s1, q);
    HybridControllerDiagnostics d0, d1;
    Eigen::VectorXd tau0(7), tau1(7);
    const ControlReference ref;
    EXPECT_TRUE(c0.compute(ad, q, dq, R, F, ref, false, s0, tau0, d0));
    EXPECT_TRUE(c1.compute(ad, q, dq, R, F, ref, false, s1, tau1, d1));
    const Eigen::VectorXd dddq = ad.M_llt.solve(Eigen::VectorXd(tau1 - tau0));
    return dddq[5] / (100.0 * phi6);
  };
  const double dynamic = kept(PostureProjection::kDynamic), kinematic = kept(PostureProjection::kKinematic);
  EXPECT_GT(dynamic, 0.0);
  EXPECT_LT(dynamic, 0.3);
  EXPECT_GT(kinematic, 0.5);
  EXPECT_GT(kinematic, 2.5 * dynamic);
  RecordProperty("kept_dynamic", std::to_string(dynamic));
  RecordProperty("kept_kinematic", std::to_string(kinematic));
}

TEST_F(ControllerTest, JointLimitGainNeedsTheLimits) {
  HybridControllerParams p = params();
  p.K_JL = 10.0;
  try {
    HybridController c(7, p, 1e-3, 50.0, true);
    FAIL() << "K_JL > 0 without limits was accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("control.K_JL"), std::string::npos) << e.what();
  }
  const Eigen::VectorXd lo = Eigen::VectorXd::Constant(7, 1.0), hi = Eigen::VectorXd::Constant(7, -1.0);
  EXPECT_THROW(HybridController(7, p, 1e-3, 50.0, true, lo, hi), ConfigError);  // lower > upper
  EXPECT_THROW(HybridController(7, p, 1e-3, 50.0, true, lo.head(6), hi.head(6)), ConfigError);
}

TEST_F(ControllerTest, RefusesASingularContact) {
  HybridController ctrl = make(params());
  computeDynamics(model, data, Eigen::VectorXd::Zero(7), Eigen::VectorXd::Zero(7));
  computeContactKinematics(model, data, {3, Eigen::Vector3d(0.07, 0.0, 0.1)});  // link 3: rank 2
  HybridControllerState s;
  ctrl.reset(s, Eigen::VectorXd::Zero(7));
  HybridControllerDiagnostics diag;
  Eigen::VectorXd tau = Eigen::VectorXd::Constant(7, 42.0);
  EXPECT_FALSE(ctrl.compute(data, Eigen::VectorXd::Zero(7), Eigen::VectorXd::Zero(7), Eigen::Matrix3d::Identity(), Eigen::Vector3d(0, 0, 10),
                            ControlReference{}, false, s, tau, diag));
  EXPECT_EQ(tau, Eigen::VectorXd::Constant(7, 42.0));
  EXPECT_LT(diag.lambda_min, 1e-4);
}

}  // namespace
