// The whole chain in closed loop on the ideal plant, against a compliant, unilateral hand
// (500 N/m, 10 N s/m) pressing along a fixed direction at a point of link 6.
#include "support/rig.hpp"

#include <pinocchio/algorithm/rnea.hpp>

#include <gtest/gtest.h>

#include <random>

#include <cmath>
#include <memory>

using namespace hfvc;

namespace {

const Eigen::VectorXd kQ0 = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
const ContactPoint kContact{6, Eigen::Vector3d(0.0, -0.065, 0.04)};
// For the closed loop: the law moves the contact mostly by turning joint 6 (the point is 0.065 m
// from its axis, and the M-weighted inverse favours the light wrist), 1.2-1.6 rad in 2.5 s.
// From kQ0's 0.8 rad that came within 0.05 rad of the 2.09 rad limit after 2.2-2.5 s engaged,
// and the joint-limit guard (supervisor.min_joint_margin) stopped the arm. From -0.4 the margin
// lasts 2.9-3.3 s; the test runs 2.8 s engaged.
const Eigen::VectorXd kQ0Loop = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, -0.4, 0.0).finished();

// Smooth 0 -> 1 ramp over T (and its derivative), for a velocity reference started at rest.
double ramp(double t, double T) { return t <= 0 ? 0 : t >= T ? 1 : 0.5 * (1 - std::cos(M_PI * t / T)); }
double rampRate(double t, double T) { return t <= 0 || t >= T ? 0 : 0.5 * M_PI / T * std::sin(M_PI * t / T); }

struct ClosedLoop : ::testing::TestWithParam<std::tuple<double, ObserverVelocity>> {
  RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
};

// Starting from F0 = 8 N and from 25 N: the force settles at F_d = 15 N (within 0.05 N from 2 s
// to 2.8 s engaged) while the contact point tracks nu_d = [0.015, 0.03] m/s (error < 0.1 mm/s
// after 1 s).
TEST_P(ClosedLoop, RegulatesTheForceAndTracksTheVelocity) {
  const double F0 = std::get<0>(GetParam());
  PipelineParams p = PipelineParams::defaults(7);
  p.observer.velocity = std::get<1>(GetParam());
  // The ideal plant gives exact velocities, so the residual can be fast (docs/method.md: with
  // K_I = 100/s the velocity error after 1 s is 0.11 mm/s, at 200/s 0.06 mm/s).
  p.observer.gain.setConstant(200.0);
  // The one-sample-late central-difference residual adds a 1 ms delay to F_hat: at 200/s the
  // loop is unstable (docs/method.md), so that variant runs at the library default, 50/s.
  if (p.observer.velocity == ObserverVelocity::kCentralDifference) p.observer.gain.setConstant(50.0);
  test::Rig rig(model, p, kQ0Loop);

  // The hand: normal mostly along +y (it pushes the robot along +y), tilted a little.
  const Eigen::Vector3d n = Eigen::Vector3d(0.1, 1.0, 0.05).normalized();
  Eigen::Vector3d x0, v0;
  rig.plant.pointState(kQ0Loop, Eigen::VectorXd::Zero(7), kContact, x0, v0);
  test::CompliantWall hand{n, x0 + (F0 / 500.0) * n, 500.0, 10.0};
  rig.plant.contact = kContact;
  rig.meas.contact = kContact;  // an ideal camera: the true contact point

  const Eigen::Vector2d nu_final(0.015, 0.03);
  ControlReference ref;
  ref.F_d = 15.0;
  double t_engaged = -1.0;
  double max_f_err = 0.0, max_v_err = 0.0;
  int engaged_cycles_checked = 0;
  for (int k = 0; k < 5000; ++k) {
    if (k == 300) {  // the hand arrives as the tare completes (0.1 s to settle, then 0.2 s)
      rig.plant.force_law = hand;
      rig.meas.contact_valid = true;
    }
    if (t_engaged >= 0) {
      const double te = rig.t - t_engaged;
      ref.nu_d = nu_final * ramp(te, 0.5);
      ref.dnu_d = nu_final * rampRate(te, 0.5);
    }
    const PipelineOutput& out = rig.step(ref);
    if (out.mode == Mode::kEngaged && t_engaged < 0) t_engaged = rig.t;
    if (t_engaged < 0) continue;
    ASSERT_EQ(out.mode, Mode::kEngaged) << "t = " << rig.t << ", |F_hat| = " << out.force.norm() << ", stop: "
                                        << toString(out.stop_reason) << ", joint margin " << out.joint_margin << ", q " << rig.plant.q.transpose();
    const double te = rig.t - t_engaged;
    if (te > 2.8) break;
    if (te > 2.0) max_f_err = std::max(max_f_err, std::abs(rig.plant.last_force.norm() - 15.0));
    if (te > 1.0) {
      max_v_err = std::max(max_v_err, (out.control.nu - ref.nu_d).norm());
      ++engaged_cycles_checked;
    }
  }
  ASSERT_GT(t_engaged, 0.3);
  EXPECT_LT(t_engaged, 0.33) << "engagement should follow the hand's arrival within ~tens of ms";
  EXPECT_GT(engaged_cycles_checked, 1700);
  EXPECT_LT(max_f_err, 0.05) << "max | |F| - F_d | after 2 s [N]";
  // At 50/s (central-difference variant) the lag of F_hat couples the force transient into the
  // plane more (docs/method.md, K_I table: 0.22 mm/s at 50/s), so that variant gets 0.3 mm/s.
  const bool central = p.observer.velocity == ObserverVelocity::kCentralDifference;
  EXPECT_LT(max_v_err, central ? 3e-4 : 1e-4) << "max |nu - nu_d| after 1 s [m/s]";
  RecordProperty("max_force_error_N", std::to_string(max_f_err));
  RecordProperty("max_velocity_error_mps", std::to_string(max_v_err));
}

INSTANTIATE_TEST_SUITE_P(FromBelowAndAbove, ClosedLoop,
                         ::testing::Combine(::testing::Values(8.0, 25.0),
                                            ::testing::Values(ObserverVelocity::kMeasured,
                                                              ObserverVelocity::kCentralDifference)));

// The person lets go: the estimate falls below 50 % of F_d, the robot brakes to rest and holds.
TEST(Pipeline, StopsAndHoldsWhenThePersonLetsGo) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  test::Rig rig(model, PipelineParams::defaults(7), kQ0);
  const Eigen::Vector3d n = Eigen::Vector3d(0.0, 1.0, 0.0);
  Eigen::Vector3d x0, v0;
  rig.plant.pointState(kQ0, Eigen::VectorXd::Zero(7), kContact, x0, v0);
  rig.plant.contact = kContact;
  rig.meas.contact = kContact;
  ControlReference ref;
  ref.F_d = 15.0;
  ref.nu_d << 0.015, 0.03;
  double t_release = -1, t_stop = -1, t_hold = -1;
  Eigen::Vector3d x_at_hold = Eigen::Vector3d::Zero();
  for (int k = 0; k < 4000; ++k) {
    if (k == 300) {
      rig.plant.force_law = test::CompliantWall{n, x0 + 0.02 * n, 500.0, 10.0};
      rig.meas.contact_valid = true;
    }
    if (k == 2000) {
      rig.plant.force_law = nullptr;  // sudden release
      t_release = rig.t;
    }
    const PipelineOutput& out = rig.step(ref);
    if (out.mode == Mode::kStopping && t_stop < 0) t_stop = rig.t;
    if (out.mode == Mode::kHold && t_hold < 0) {
      t_hold = rig.t;
      x_at_hold = out.x_c;
    }
    if (k < 2000 && k > 400) ASSERT_EQ(out.mode, Mode::kEngaged) << "t = " << rig.t;
    if (t_stop > 0 && rig.t > t_stop + 0.5) EXPECT_LT(out.xdot_c.norm(), 5e-3) << "t = " << rig.t;
  }
  ASSERT_GT(t_stop, 0);
  EXPECT_LT(t_stop - t_release, 0.05) << "stop must follow the release within a few ms";
  ASSERT_GT(t_hold, 0);
  EXPECT_LT(t_hold - t_stop, 0.5);
  EXPECT_LT((rig.pipe.output().x_c - x_at_hold).norm(), 2e-3) << "hold keeps the posture";
}

// A NaN for one cycle: zero torque in that cycle (nothing can be computed from it), kFault, and
// from the next valid cycle a finite hold torque that pulls back to the posture found there
// (the PD of HoldParams), until reset().
TEST(Pipeline, AfterANonFiniteCycleTheFaultHoldsThePosture) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  Pipeline pipe(model, PipelineParams::defaults(7), 1e-3);
  Measurements m;
  m.resize(7);
  m.q = kQ0;
  ControlReference ref;
  pipe.update(m, ref);
  m.dq[0] = NAN;
  EXPECT_EQ(pipe.update(m, ref).tau.norm(), 0.0);
  m.dq[0] = 0.0;
  const Eigen::VectorXd q_fault = m.q;
  pipe.update(m, ref);  // captures the hold posture
  m.q[1] += 0.01;       // displaced by 10 mrad: the hold pushes back
  const PipelineOutput& out = pipe.update(m, ref);
  EXPECT_EQ(out.mode, Mode::kFault);
  EXPECT_EQ(out.stop_reason, StopReason::kNonFinite);
  ASSERT_TRUE(out.tau.allFinite());
  // tau = M (-K_p (q - q_hold) - K_d dq) + C dq, with dq = 0: M times -2500 * 0.01 on joint 2
  RobotData d(model);
  computeDynamics(model, d, m.q, m.dq);
  const Eigen::VectorXd expected = d.M * (-2500.0 * (m.q - q_fault));
  EXPECT_LT((out.tau - expected).norm(), 1e-9 * expected.norm());
  pipe.reset();
  EXPECT_EQ(pipe.update(m, ref).mode, Mode::kIdle);
}

// Camera dropout while engaged: the latched point is kept (the law keeps working) until
// supervisor.camera_timeout without a fix, then the arm stops with kCameraTimeout. Before
// engagement, a fix older than the timeout, or an ill-conditioned estimator, blocks engagement
// with its reason.
TEST(Pipeline, CameraDropoutKeepsThePointThenStopsAndStaleOrIllConditionedCannotEngage) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  const Eigen::Vector3d n(0.0, 1.0, 0.0);
  ControlReference ref;
  ref.F_d = 15.0;
  // 0.3 s at rest (the residual's taring), then the hand presses 0.02 m into link 6
  auto engaged_rig = [&](PipelineParams p) {
    auto rig = std::make_unique<test::Rig>(model, p, kQ0);
    Eigen::Vector3d x0, v0;
    rig->plant.pointState(kQ0, Eigen::VectorXd::Zero(7), kContact, x0, v0);
    rig->plant.contact = kContact;
    rig->meas.contact = kContact;
    for (int k = 0; k < 300; ++k) rig->step(ref);
    rig->plant.force_law = test::CompliantWall{n, x0 + 0.02 * n, 500.0, 10.0};
    rig->meas.contact_valid = true;
    return rig;
  };
  {
    PipelineParams p = PipelineParams::defaults(7);
    p.supervisor.camera_timeout = 0.5;
    auto rig = engaged_rig(p);
    for (int k = 0; k < 500; ++k) rig->step(ref);
    ASSERT_EQ(rig->pipe.output().mode, Mode::kEngaged);
    rig->meas.contact_valid = false;  // the camera stops delivering
    double t_drop = rig->t, t_stop = -1;
    for (int k = 0; k < 1000 && t_stop < 0; ++k) {
      const PipelineOutput& out = rig->step(ref);
      if (out.mode == Mode::kStopping) t_stop = rig->t;
      else EXPECT_EQ(out.mode, Mode::kEngaged) << "t = " << rig->t;
    }
    ASSERT_GT(t_stop, 0);
    EXPECT_NEAR(t_stop - t_drop, 0.5, 0.0025);
    EXPECT_EQ(rig->pipe.output().stop_reason, StopReason::kCameraTimeout);
  }
  {
    auto rig = engaged_rig(PipelineParams::defaults(7));
    rig->meas.contact_age = 3.0;  // older than the default 2 s
    for (int k = 0; k < 500; ++k) EXPECT_NE(rig->step(ref).mode, Mode::kEngaged);
    EXPECT_EQ(rig->pipe.output().engage_blocker, EngageBlocker::kContactStale);
    rig->meas.contact_age = 0.0;
    for (int k = 0; k < 50; ++k) rig->step(ref);
    EXPECT_EQ(rig->pipe.output().mode, Mode::kEngaged);
  }
  {
    PipelineParams p = PipelineParams::defaults(7);
    p.supervisor.min_engage_sigma = 0.9;  // [m]: more than this contact's J_c offers
    auto rig = engaged_rig(p);
    for (int k = 0; k < 500; ++k) EXPECT_NE(rig->step(ref).mode, Mode::kEngaged);
    EXPECT_EQ(rig->pipe.output().engage_blocker, EngageBlocker::kIllConditioned);
    EXPECT_LT(rig->pipe.output().force.sigma_min(), 0.9);
    EXPECT_GT(rig->pipe.output().force.norm(), 5.0) << "it is pushed, and still refuses";
  }
}

// Desired-force cap: a reference above max_desired_force is replaced by the cap, and said so.
TEST(Pipeline, DesiredForceIsCappedAndFlagged) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  PipelineParams p = PipelineParams::defaults(7);
  p.max_desired_force = 30.0;
  Pipeline pipe(model, p, 1e-3);
  Measurements m;
  m.resize(7);
  m.q = kQ0;
  ControlReference ref;
  ref.F_d = 100.0;
  const PipelineOutput& out = pipe.update(m, ref);
  EXPECT_EQ(out.F_d, 30.0);
  EXPECT_TRUE(out.F_d_capped);
  ref.F_d = 20.0;
  pipe.update(m, ref);
  EXPECT_EQ(out.F_d, 20.0);
  EXPECT_FALSE(out.F_d_capped);
}

TEST(Pipeline, NonFiniteMeasurementGivesFaultAndZeroTorque) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  Pipeline pipe(model, PipelineParams::defaults(7), 1e-3);
  Measurements m;
  m.resize(7);
  m.q = kQ0;
  ControlReference ref;
  pipe.update(m, ref);
  m.dq[3] = NAN;
  const PipelineOutput& out = pipe.update(m, ref);
  EXPECT_EQ(out.mode, Mode::kFault);
  EXPECT_TRUE(out.tau.allFinite());
  EXPECT_EQ(out.tau.norm(), 0.0);
  m.dq[3] = 0.0;
  m.q.resize(6);  // wrong size: fault too, no crash
  EXPECT_EQ(pipe.update(m, ref).mode, Mode::kFault);
}

}  // namespace

// The contact point is the running mean of the camera fixes of one touch, in the link frame, on
// the link most fixes were located on (docs/method.md#contact-point). 300 fixes with 8 mm noise
// (the camera's lateral noise at 3.2 m) and 3 % of them on the neighbouring link: the mean is
// within 4 sigma/sqrt(N) of the true point and on the right link; a gap longer than contact_gap
// starts a new touch; contact_fixes = 0 is the paper's single latest fix.
TEST(Pipeline, ContactPointIsTheMeanOfTheCameraFixesOnTheMajorityLink) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.008);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  ContactPoint other{5, Eigen::Vector3d::Zero()};  // a point on link 5's surface
  while (std::abs(model.distanceToLinkSurface(5, other.p_link)) > 0.005) other.p_link = Eigen::Vector3d(u(rng), u(rng), u(rng));
  for (const int fixes : {300, 0}) {
    PipelineParams p = PipelineParams::defaults(7);
    p.contact_fixes = fixes;
    Pipeline pipe(model, p, 1e-3);
    Measurements m;
    m.resize(7);
    m.q = kQ0;
    m.g_robot.setConstant(2.0);
    m.tau_msr = m.g_robot;  // at rest, untouched: r = 0, the pipeline stays idle
    m.contact_valid = true;
    ControlReference ref;
    auto touch = [&](const ContactPoint& truth, int n_fixes, int wrong_every) {
      ContactPoint last{};
      for (int f = 0; f < n_fixes; ++f) {
        ContactPoint fix = wrong_every > 0 && f % wrong_every == wrong_every - 1 ? other : truth;
        fix.p_link += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
        last = fix;
        for (int c = 0; c < 33; ++c) {  // 30 Hz: the same fix, older each cycle
          m.contact = fix;
          m.contact_age = c * 1e-3;
          const PipelineOutput& out = pipe.update(m, ref);
          if (out.mode != Mode::kIdle) ADD_FAILURE() << "left idle: " << toString(out.mode);
        }
      }
      return last;
    };
    const ContactPoint last = touch(kContact, 300, 33);
    const PipelineOutput& out = pipe.output();
    if (fixes == 0) {  // the paper: the latest fix as it is
      EXPECT_EQ(out.contact.link, last.link);
      EXPECT_TRUE(out.contact.p_link == last.p_link);
      continue;
    }
    EXPECT_EQ(out.contact.link, kContact.link);
    EXPECT_LT((out.contact.p_link - kContact.p_link).norm(), 4 * 0.008 * std::sqrt(3.0 / 290));
    // the hand leaves for 0.5 s (> contact_gap) and touches elsewhere: a new mean
    m.contact_valid = false;
    for (int c = 0; c < 500; ++c) pipe.update(m, ref);
    m.contact_valid = true;
    const ContactPoint elsewhere{6, kContact.p_link + Eigen::Vector3d(0.0, 0.0, 0.03)};
    ASSERT_LT(std::abs(model.distanceToLinkSurface(6, elsewhere.p_link)), 0.02);
    touch(elsewhere, 100, 0);
    EXPECT_LT((pipe.output().contact.p_link - elsewhere.p_link).norm(), 4 * 0.008 * std::sqrt(3.0 / 100));
  }
}

// The force integral (docs/method.md#force-integral): a stiff hand whose surface moves at a
// constant 5 mm/s along its push (the arm must yield at that speed). The printed PD loop can follow it only with a steady force error
// k_df y_f' / (c k_f) (c the stiffness schedule's scale); with the integral it goes to zero. k_if = 0 is the printed loop.
TEST(Pipeline, ForceIntegralRemovesTheSteadyErrorAgainstAMovingStiffHand) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  double mean_error[2] = {0, 0};
  for (const int with_integral : {1, 0}) {
    PipelineParams p = PipelineParams::defaults(7);
    if (!with_integral) p.control.k_if = 0.0;
    test::Rig rig(model, p, kQ0Loop);
    Eigen::Vector3d x0, v0;
    rig.plant.pointState(kQ0Loop, Eigen::VectorXd::Zero(7), kContact, x0, v0);
    rig.plant.contact = kContact;
    rig.meas.contact = kContact;
    const Eigen::Vector3d n(0.0, 1.0, 0.0);
    ControlReference ref;  // F_d = 15 N, no tangential motion
    double sum = 0;
    int count = 0;
    for (int k = 0; k < 6000; ++k) {
      // the hand surface: 3 mm into the arm at first, advancing at 5 mm/s from t = 1.5 s
      const double recede = k >= 1500 ? 0.005 * (k - 1500) * 1e-3 : 0.0;
      if (k >= 300) {
        rig.plant.force_law = test::CompliantWall{n, x0 + (0.003 + recede) * n, 5000.0, 10.0};
        rig.meas.contact_valid = true;
      }
      const PipelineOutput& out = rig.step(ref);
      if (k > 300 + 200) ASSERT_EQ(out.mode, Mode::kEngaged) << "k = " << k;
      if (k >= 4500) {  // the last 1.5 s: steady
        sum += 15.0 - rig.plant.last_force.norm();
        ++count;
      }
    }
    mean_error[with_integral] = sum / count;
  }
  std::printf("steady force error against a hand advancing at 5 mm/s: %.4f N with the integral, %.4f N without\n",
              mean_error[1], mean_error[0]);
  EXPECT_GT(std::abs(mean_error[0]), 0.2) << "without it the force lags by k_df y_f' / (c k_f)";
  EXPECT_LT(std::abs(mean_error[1]), std::abs(mean_error[0]) / 5) << "with the integral";
  RecordProperty("mean_force_error_with_integral", std::to_string(mean_error[1]));
  RecordProperty("mean_force_error_without", std::to_string(mean_error[0]));
}

// Anti-windup is the law's input "the last torque was clipped", and the law's own: a hold
// torque clipped in idle must not freeze the integrals of the first engaged cycle. Joint 7's
// torque limit is lowered to 0.01 N m and it turns at 1 rad/s throughout, so the idle hold's
// damping (0.03 N m) is clipped on every cycle before engagement.
TEST(Pipeline, TheLawsIntegralsStartAtEngagementWhateverTheHoldDidBefore) {
  const RobotModel lwr4 = RobotModel::fromUrdf(test::lwr4Urdf());
  pinocchio::Model pm = lwr4.pinocchio();
  pm.effortLimit[6] = 0.01;  // [N m]
  std::vector<std::vector<LinkCylinder>> geometry;
  for (int k = 1; k <= 7; ++k) geometry.push_back(lwr4.linkGeometry(k));
  const RobotModel model(pm, geometry);
  Pipeline pipe(model, PipelineParams::defaults(7), 1e-3);
  RobotData data(model);
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
  const ContactPoint c{6, Eigen::Vector3d(0.0, -0.065, 0.04)};
  computeDynamics(model, data, q, Eigen::VectorXd::Zero(7));
  computeContactKinematics(model, data, c);
  ASSERT_LT(std::abs(data.g[6]), 0.005);  // joint 7 can hold the posture
  Measurements m;
  m.resize(7);
  m.q = q;
  m.dq.setZero();
  m.dq[6] = 1.0;  // joint 7 does not move the link-6 contact
  m.g_robot = data.g;
  m.contact_valid = true;
  m.contact = c;
  ControlReference ref;
  ref.nu_d << 0.015, 0.03;
  const Eigen::Vector3d push(0.0, 12.0, 0.0);
  bool clipped_before = false;
  for (int k = 0; k < 1000; ++k) {
    m.tau_msr = k < 300 ? data.g : Eigen::VectorXd(data.g - data.J_c.transpose() * push);
    const PipelineOutput& out = pipe.update(m, ref);
    if (out.mode == Mode::kEngaged) {
      ASSERT_TRUE(out.mode_changed) << "engaged at cycle " << k;
      EXPECT_TRUE(clipped_before);  // the hold torque was clipped on the cycle before
      // the first engaged cycle integrated nu_d - nu (nu = 0: the contact point is at rest)
      const Eigen::Vector2d e = pipe.controllerState().e_nu;
      EXPECT_NEAR(e.norm(), 1e-3 * ref.nu_d.norm(), 1e-9) << e.transpose();
      return;
    }
    clipped_before = out.torque_saturated;
  }
  FAIL() << "never engaged";
}

// The brake holds against a load the model does not know (docs/safety.md#brake). The person lets
// go, and from that moment a constant joint torque acts that the robot's gravity model does not
// have (about a 1 kg payload at the wrist). A pure damper (ddq = -brake_gain dq) would let the
// arm drift at load / brake_gain; the brake's spring stops it within load / stiffness. Measured
// through the rig's ideal plant: the contact point is at rest (< 5 mm/s) within 0.25 s of the
// stop and stays there, and it moves less than 1 cm from the stop to the end.
TEST(Pipeline, BrakeStopsTheArmAgainstAnUnmodelledLoad) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  test::Rig rig(model, PipelineParams::defaults(7), kQ0);
  const Eigen::Vector3d n = Eigen::Vector3d(0.0, 1.0, 0.0);
  Eigen::Vector3d x0, v0;
  rig.plant.pointState(kQ0, Eigen::VectorXd::Zero(7), kContact, x0, v0);
  rig.plant.contact = kContact;
  rig.meas.contact = kContact;
  ControlReference ref;
  ref.F_d = 15.0;
  ref.nu_d << 0.015, 0.03;
  // the unmodelled payload's torque, 1 kg at about 0.5 m from joint 2, 0.3 m from joint 4, 0.1 m from joint 6
  const Eigen::VectorXd load = (Eigen::VectorXd(7) << 0.0, -4.9, 0.0, 2.9, 0.0, -1.0, 0.0).finished();
  double t_stop = -1, worst_late = 0.0;
  Eigen::Vector3d x_stop = Eigen::Vector3d::Zero();
  bool released = false;
  for (int k = 0; k < 3000; ++k) {
    if (k == 300) {
      rig.plant.force_law = test::CompliantWall{n, x0 + 0.02 * n, 500.0, 10.0};
      rig.meas.contact_valid = true;
    }
    if (k == 1500) {
      rig.plant.force_law = nullptr;
      released = true;
    }
    rig.meas.q = rig.plant.q;
    rig.meas.dq = rig.plant.dq;
    rig.meas.tau_msr = rig.tau_applied;
    rig.meas.g_robot = rig.plant.gravity(rig.plant.q);
    const PipelineOutput& out = rig.pipe.update(rig.meas, ref);
    rig.tau_applied = out.tau + rig.meas.g_robot;
    rig.plant.step(released ? Eigen::VectorXd(rig.tau_applied + load) : rig.tau_applied, rig.pipe.dt(), rig.substeps);
    rig.t += rig.pipe.dt();
    if (released && t_stop < 0 && out.mode == Mode::kStopping) {
      t_stop = rig.t;
      x_stop = out.x_c;
    }
    if (t_stop > 0 && rig.t > t_stop + 0.25) worst_late = std::max(worst_late, out.xdot_c.norm());
    if (k < 1500 && k > 400) ASSERT_EQ(out.mode, Mode::kEngaged) << "t = " << rig.t;
  }
  ASSERT_GT(t_stop, 0);
  EXPECT_LT(worst_late, 5e-3) << "contact speed [m/s] later than 0.25 s after the stop";
  EXPECT_LT((rig.pipe.output().x_c - x_stop).norm(), 0.01) << "travel from the stop [m]";
  RecordProperty("worst_speed_after_0_25_s_mps", std::to_string(worst_late));
  RecordProperty("travel_m", std::to_string((rig.pipe.output().x_c - x_stop).norm()));
}

// The gravity fit (docs/method.md#gravity-fit). The plant carries gravity the model lacks: every
// link 8 % heavier and a 0.8 kg load at (0.02, -0.01, 0.06) m on link 7 (the truth: a Pinocchio
// copy with that mismatch). The pipeline holds the arm through its tare; then the test's own
// computed-torque loop (with the truth) moves it by 0.3 rad per joint to a second pose and holds
// it there, while the pipeline only observes. Without the fit the residual at the second pose
// carries the change of the missing gravity; with the fit only what one pose cannot identify.
TEST(Pipeline, TheGravityFitRemovesTheMissingGravityAwayFromTheTarePose) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  pinocchio::Model pm = model.pinocchio();
  for (std::size_t k = 1; k < pm.inertias.size(); ++k) {
    const auto& I = pm.inertias[k];
    pm.inertias[k] = pinocchio::Inertia(I.mass() * 1.08, I.lever(), I.inertia().matrix() * 1.08);
  }
  const Eigen::Vector3d com(0.02, -0.01, 0.06);
  pm.inertias[7] += pinocchio::Inertia(0.8, com, Eigen::Matrix3d::Zero());
  pinocchio::Data pd(pm);
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(7);
  const Eigen::VectorXd dq1 = (Eigen::VectorXd(7) << 0.3, -0.3, 0.3, 0.3, 0.3, -0.3, 0.3).finished();
  double r_at_q1[2] = {0, 0}, sag[2] = {0, 0};
  for (int fit = 0; fit < 2; ++fit) {
    PipelineParams p = PipelineParams::defaults(7);
    p.observer.gravity_fit.load = p.observer.gravity_fit.scale = fit == 1;
    test::Rig rig(model, p, kQ0);
    RobotData truth_data(model);
    ControlReference ref;
    auto missing = [&](const Eigen::VectorXd& q) {  // g_true - g_model
      return Eigen::VectorXd(pinocchio::rnea(pm, pd, q, zero, zero) - rig.plant.gravity(q));
    };
    const int T = 3000;  // cycles of the move (3 s)
    for (int k = 0; k < 6000; ++k) {
      rig.meas.q = rig.plant.q;
      rig.meas.dq = rig.plant.dq;
      rig.meas.tau_msr = rig.tau_applied;
      rig.meas.g_robot = rig.plant.gravity(rig.plant.q);
      const PipelineOutput& out = rig.pipe.update(rig.meas, ref);
      ASSERT_NE(out.mode, Mode::kEngaged);
      if (k < 1000) {  // the pipeline holds the arm, and tares (and fits) at rest
        rig.tau_applied = out.tau + rig.meas.g_robot;
        if (k == 999) sag[fit] = (rig.plant.q - kQ0).norm();
      } else {  // the test moves it, knowing the truth, on a smooth path to kQ0 + dq1
        const double s = ramp((k - 1000) * 1e-3, T * 1e-3), ds = rampRate((k - 1000) * 1e-3, T * 1e-3);
        const Eigen::VectorXd q_d = kQ0 + s * dq1, dq_d = ds * dq1;
        computeDynamics(model, truth_data, rig.plant.q, rig.plant.dq);
        const Eigen::VectorXd acc = 100.0 * (q_d - rig.plant.q) + 20.0 * (dq_d - rig.plant.dq);
        rig.tau_applied = truth_data.M * acc + truth_data.Cdq + rig.meas.g_robot + missing(rig.plant.q);
      }
      rig.plant.step(rig.tau_applied - missing(rig.plant.q), rig.pipe.dt(), rig.substeps);
    }
    r_at_q1[fit] = rig.pipe.observerState().r.norm();
    const GravityFitState& f = rig.pipe.gravityFit();
    EXPECT_EQ(f.fitted, fit == 1);
    EXPECT_FALSE(f.rejected);
    if (fit == 1) {
      // one pose separates the two (their torque patterns differ): measured 0.0813 and 0.791 kg
      EXPECT_NEAR(f.scale, 0.08, 0.005);
      EXPECT_NEAR(f.mass, 0.8, 0.03);
      RecordProperty("fitted_scale", std::to_string(f.scale));
      RecordProperty("fitted_mass_kg", std::to_string(f.mass));
      std::printf("fitted scale %.4f mass %.4f moment %.4f %.4f %.4f (true 0.08, 0.8, %.4f %.4f %.4f)\n", f.scale, f.mass,
                  f.moment[0], f.moment[1], f.moment[2], 0.8 * com[0], 0.8 * com[1], 0.8 * com[2]);
    }
  }
  std::printf("|r| at the second pose: %.4f without, %.4f with the fit; sag %.2e, %.2e rad\n", r_at_q1[0], r_at_q1[1],
              sag[0], sag[1]);
  // measured: 1.66 N m without, 0.16 with (the load's offset along gravity at kQ0 is not seen);
  // the hold's sag at the tare pose 0.066 rad without, 0.0022 with
  EXPECT_GT(r_at_q1[0], 1.0);
  EXPECT_LT(r_at_q1[1], 0.15 * r_at_q1[0]);
  EXPECT_LT(sag[1], 0.1 * sag[0]);
  RecordProperty("r_norm_without_fit", std::to_string(r_at_q1[0]));
  RecordProperty("r_norm_with_fit", std::to_string(r_at_q1[1]));
}
