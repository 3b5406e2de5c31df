// The MuJoCo plant: consistency with Pinocchio, the mismatch it is asked for, and the torque
// interface (gravity compensation added by the robot, link-side torque sensors).
#include "hfvc/observer/residual_observer.hpp"
#include "hfvc/estimator/force_estimator.hpp"
#include "hfvc/plant/mujoco_plant.hpp"
#include "support/ideal_plant.hpp"

#include <gtest/gtest.h>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <random>

using namespace hfvc;
using hfvc::sim::MujocoPlant;
using hfvc::sim::PlantParams;

namespace {

struct PlantTest : ::testing::Test {
  RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData data{model};
  std::mt19937 rng{23};
  Eigen::VectorXd randomState(double scale) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    Eigen::VectorXd v(7);
    for (int i = 0; i < 7; ++i) v[i] = scale * u(rng);
    return v;
  }
};

TEST_F(PlantTest, MujocoMatchesPinocchioWithoutMismatch) {
  MujocoPlant plant(test::lwr4Urdf(), model, PlantParams{}, 1e-3);
  EXPECT_NEAR(plant.movingMass(), 14.4, 1e-12);
  double worst_M = 0, worst_b = 0;
  for (int trial = 0; trial < 100; ++trial) {
    const Eigen::VectorXd q = randomState(2.0), dq = randomState(2.0);
    Eigen::MatrixXd M;
    Eigen::VectorXd bias;
    plant.dynamicsAt(q, dq, M, bias);
    computeDynamics(model, data, q, dq);
    worst_M = std::max(worst_M, (M - data.M).cwiseAbs().maxCoeff());
    worst_b = std::max(worst_b, (bias - data.Cdq - data.g).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst_M, 1e-8);
  EXPECT_LT(worst_b, 1e-8);
  RecordProperty("max_abs_M_difference", std::to_string(worst_M));
  RecordProperty("max_abs_bias_difference", std::to_string(worst_b));
}

TEST_F(PlantTest, PayloadAndMassErrorAreWhatWasAskedFor) {
  PlantParams p;
  p.payload_mass = 1.0;
  p.payload_com = Eigen::Vector3d(0.01, 0.0, 0.06);
  p.mass_error = 0.3;
  p.mass_error_links = {5, 6, 7};
  MujocoPlant plant(test::lwr4Urdf(), model, p, 1e-3);
  EXPECT_NEAR(plant.movingMass(), 14.4 + 0.3 * (1.7 + 1.6 + 0.3) + 1.0, 1e-12);
  // The same mismatch applied to a Pinocchio copy gives the same M and g.
  pinocchio::Model pm = model.pinocchio();
  for (int k : {5, 6, 7}) {
    const auto& I = pm.inertias[static_cast<size_t>(k)];
    pm.inertias[static_cast<size_t>(k)] = pinocchio::Inertia(I.mass() * 1.3, I.lever(), I.inertia().matrix() * 1.3);
  }
  pm.inertias[7] += pinocchio::Inertia(1.0, p.payload_com, Eigen::Matrix3d::Zero());
  pinocchio::Data pd(pm);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd q = randomState(2.0), dq = randomState(1.0);
    Eigen::MatrixXd M;
    Eigen::VectorXd bias;
    plant.dynamicsAt(q, dq, M, bias);
    pinocchio::crba(pm, pd, q, pinocchio::Convention::WORLD);
    pd.M.triangularView<Eigen::StrictlyLower>() = pd.M.transpose().triangularView<Eigen::StrictlyLower>();
    EXPECT_LT((M - pd.M).cwiseAbs().maxCoeff(), 1e-8);
    EXPECT_LT((bias - pinocchio::rnea(pm, pd, q, dq, Eigen::VectorXd::Zero(7))).cwiseAbs().maxCoeff(), 1e-8);
  }
}

// With an exact model, zero command: the robot's own gravity compensation holds the arm.
TEST_F(PlantTest, GravityCompensationHoldsTheArmWithZeroCommand) {
  MujocoPlant plant(test::lwr4Urdf(), model, PlantParams{}, 1e-3);
  const Eigen::VectorXd q0 = (Eigen::VectorXd(7) << 0.3, 0.8, -0.2, -1.3, 0.4, 0.9, 0.1).finished();
  plant.reset(q0);
  for (int k = 0; k < 1000; ++k) plant.step(Eigen::VectorXd::Zero(7));
  EXPECT_LT((plant.truth().q - q0).cwiseAbs().maxCoeff(), 1e-3);
  // and with a 1 kg unknown payload it sags
  PlantParams p;
  p.payload_mass = 1.0;
  MujocoPlant heavy(test::lwr4Urdf(), model, p, 1e-3);
  heavy.reset(q0);
  for (int k = 0; k < 1000; ++k) heavy.step(Eigen::VectorXd::Zero(7));
  EXPECT_GT((heavy.truth().q - q0).cwiseAbs().maxCoeff(), 0.05);
}

// The joint torque sensors are link-side: viscous joint friction is excluded from tau_msr,
// so tau_msr = tau_motor - b dq (averaged over the period; dq varies slowly here).
TEST_F(PlantTest, TorqueSensorsExcludeJointFriction) {
  PlantParams p;
  p.viscous = Eigen::VectorXd::Constant(7, 2.0);
  p.true_velocity = true;
  MujocoPlant plant(test::lwr4Urdf(), model, p, 1e-3);
  const Eigen::VectorXd q0 = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
  plant.reset(q0);
  double worst = 0, speed = 0;
  for (int k = 0; k < 2000; ++k) {
    // slow joint-space tracking of q0 + 0.3 sin(2 pi 0.5 t), computed torque on the readings
    const double t = k * 1e-3, w = M_PI;
    const auto& r = plant.readings();
    computeDynamics(model, data, r.q, r.dq);
    const Eigen::VectorXd qd = q0 + Eigen::VectorXd::Constant(7, 0.3 * std::sin(w * t));
    const Eigen::VectorXd dqd = Eigen::VectorXd::Constant(7, 0.3 * w * std::cos(w * t));
    const Eigen::VectorXd tau = data.M * (100.0 * (qd - r.q) + 20.0 * (dqd - r.dq)) + data.Cdq + 2.0 * r.dq;
    const Eigen::VectorXd dq_before = plant.truth().dq;
    plant.step(tau);
    const Eigen::VectorXd dq_mid = 0.5 * (dq_before + plant.truth().dq);
    const Eigen::VectorXd expected = plant.truth().tau_motor - 2.0 * dq_mid;
    if (k > 100) worst = std::max(worst, (plant.readings().tau_msr - expected).cwiseAbs().maxCoeff());
    speed = std::max(speed, plant.truth().dq.cwiseAbs().maxCoeff());
  }
  EXPECT_GT(speed, 0.5);  // it really moved, so friction was 1 N m or more
  // the sensor averages the substeps; the midpoint velocity differs from that average by up to
  // b |ddq| dt / 2 = 2 * 10 * 5e-4 = 1e-2 N m, against a friction torque of about 1 N m
  EXPECT_LT(worst, 1e-2) << "N m";
}

// Cross-engine: Pinocchio's residual and estimator recover a force that MuJoCo applies.
TEST_F(PlantTest, ResidualOnTheMujocoPlantRecoversTheAppliedForce) {
  PlantParams p;
  p.true_velocity = true;
  MujocoPlant plant(test::lwr4Urdf(), model, p, 1e-3);
  const Eigen::VectorXd q0 = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
  plant.reset(q0);
  const ContactPoint c{6, Eigen::Vector3d(0.0, -0.065, 0.04)};
  const Eigen::Vector3d F(2.0, 12.0, -3.0);
  plant.setContact(c, [&](double t, const Eigen::Vector3d&, const Eigen::Vector3d&) {
    return t > 0.1 ? F : Eigen::Vector3d::Zero();
  });
  ResidualObserverParams op = defaultsFor<ResidualObserverParams>(7);
  op.gain = Eigen::VectorXd::Constant(7, 200.0);
  op.tare_time = 0.0;  // the contact starts at 0.1 s: no start-up tare
  ResidualObserver obs(7, op, 1e-3);
  auto s = obs.makeState();
  ForceEstimator est(7);
  ForceEstimate e;
  for (int k = 0; k < 600; ++k) {
    const auto& r = plant.readings();
    computeDynamics(model, data, r.q, r.dq);
    obs.update(s, data.p, r.tau_msr, data.CTdq - r.g_robot);
    computeContactKinematics(model, data, c);
    est.estimate(data.J_c, s.r, e);
    // a joint PD (computed torque) holds the posture against the push
    plant.step(data.M * (-400.0 * (r.q - q0) - 40.0 * r.dq) + data.Cdq);
  }
  EXPECT_LT((e.F - F).norm(), 0.01 * F.norm()) << "F_hat = " << e.F.transpose();
}

// A second hand (setSecondContact, the two-hands fault): the plant applies both forces, so the
// residual converges to J_1^T F_1 + J_2^T F_2, the sum of what each would give alone (Pinocchio's
// Jacobians against MuJoCo's application). The truth reports each force separately.
TEST_F(PlantTest, TwoContactsGiveTheSumOfTheirJointTorques) {
  // the default (RK4 x 4), and the experiments' Euler at 1 ms
  for (const auto integ : {sim::Integrator::kRK4, sim::Integrator::kEuler}) {
    SCOPED_TRACE(integ == sim::Integrator::kRK4 ? "RK4 x 4" : "Euler x 1");
    PlantParams p;
    p.true_velocity = true;
    p.integrator = integ;
    if (integ == sim::Integrator::kEuler) p.substeps = 1;
    MujocoPlant plant(test::lwr4Urdf(), model, p, 1e-3);
    const Eigen::VectorXd q0 = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
    plant.reset(q0);
    const ContactPoint c1{6, Eigen::Vector3d(0.0, -0.065, 0.04)}, c2{4, Eigen::Vector3d(0.0, -0.07, 0.1)};
    const Eigen::Vector3d F1(2.0, 12.0, -3.0), F2(-6.0, 4.0, 5.0);
    plant.setContact(c1, [&](double t, const Eigen::Vector3d&, const Eigen::Vector3d&) {
      return t > 0.1 ? F1 : Eigen::Vector3d::Zero();
    });
    plant.setSecondContact(c2, [&](double t, const Eigen::Vector3d&, const Eigen::Vector3d&) {
      return t > 0.1 ? F2 : Eigen::Vector3d::Zero();
    });
    ResidualObserverParams op = defaultsFor<ResidualObserverParams>(7);
    op.gain = Eigen::VectorXd::Constant(7, 200.0);
    op.tare_time = 0.0;
    ResidualObserver obs(7, op, 1e-3);
    auto s = obs.makeState();
    for (int k = 0; k < 600; ++k) {
      const auto& r = plant.readings();
      computeDynamics(model, data, r.q, r.dq);
      obs.update(s, data.p, r.tau_msr, data.CTdq - r.g_robot);
      plant.step(data.M * (-400.0 * (r.q - q0) - 40.0 * r.dq) + data.Cdq);
    }
    EXPECT_EQ(plant.truth().contact_force, F1);
    EXPECT_EQ(plant.truth().second_force, F2);
    computeDynamics(model, data, plant.truth().q, Eigen::VectorXd::Zero(7));
    computeContactKinematics(model, data, c1);
    Eigen::VectorXd expected = data.J_c.transpose() * F1;
    computeContactKinematics(model, data, c2);
    expected += data.J_c.transpose() * F2;
    EXPECT_GT(expected.tail(3).norm(), 0.1);  // the link-6 push reaches the wrist; the link-4 one does not
    EXPECT_LT((s.r - expected).norm(), 0.01 * expected.norm())
        << "r = " << s.r.transpose() << "\nexpected " << expected.transpose();
    // the point is where the plant says it is (world, Pinocchio's forward kinematics)
    EXPECT_LT((plant.truth().second_point - data.x_c).norm(), 1e-6);
  }
}

// The shipped experiments integrate with MuJoCo's semi-implicit Euler at the control rate
// (one model evaluation per step) instead of RK4 x 4. Euler is first order: on the same
// closed-loop motion (a joint PD on the readings, plus a spring-damper hand on link 6, so the
// contact path of stepEuler is exercised) the error against a fine RK4 reference must halve
// when the step halves, and be small at the shipped 1 ms.
TEST_F(PlantTest, EulerConvergesToRk4AtFirstOrder) {
  const Eigen::VectorXd q0 = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
  const ContactPoint c{6, Eigen::Vector3d(0.0, -0.065, 0.04)};
  auto run = [&](sim::Integrator integ, int substeps, const Eigen::VectorXd& coulomb) {
    PlantParams p;
    p.integrator = integ;
    p.substeps = substeps;
    p.true_velocity = true;
    p.viscous = Eigen::VectorXd::Constant(7, 0.5);
    p.coulomb = coulomb;
    MujocoPlant plant(test::lwr4Urdf(), model, p, 1e-3);
    plant.reset(q0);
    Eigen::Vector3d anchor = Eigen::Vector3d::Zero();
    bool anchored = false;
    plant.setContact(c, [&](double, const Eigen::Vector3d& x, const Eigen::Vector3d& xd) {
      if (!anchored) {
        anchor = x + Eigen::Vector3d(0.02, 0.0, 0.0);
        anchored = true;
      }
      return Eigen::Vector3d(500.0 * (anchor - x) - 10.0 * xd);
    });
    RobotData d(model);
    Eigen::MatrixXd traj(7, 1000);
    for (int k = 0; k < 1000; ++k) {
      const double t = k * 1e-3;
      const auto& r = plant.readings();
      computeDynamics(model, d, r.q, r.dq);
      const Eigen::VectorXd qd = q0 + Eigen::VectorXd::Constant(7, 0.4 * std::sin(2.0 * M_PI * t));
      plant.step(d.M * (100.0 * (qd - r.q) - 20.0 * r.dq) + d.Cdq);
      traj.col(k) = plant.truth().q;
    }
    return traj;
  };
  const Eigen::VectorXd no_coulomb = Eigen::VectorXd::Zero(7);
  const Eigen::MatrixXd ref = run(sim::Integrator::kRK4, 8, no_coulomb);
  const double e1 = (run(sim::Integrator::kEuler, 1, no_coulomb) - ref).cwiseAbs().maxCoeff();
  const double e2 = (run(sim::Integrator::kEuler, 2, no_coulomb) - ref).cwiseAbs().maxCoeff();
  const double e4 = (run(sim::Integrator::kEuler, 4, no_coulomb) - ref).cwiseAbs().maxCoeff();
  RecordProperty("euler_error_1ms_rad", std::to_string(e1));
  RecordProperty("euler_error_0.5ms_rad", std::to_string(e2));
  RecordProperty("euler_error_0.25ms_rad", std::to_string(e4));
  EXPECT_GT(e1 / e2, 1.6) << e1 << " " << e2;  // first order: 2 (1.6..2.4 allows the O(h^2) remainder)
  EXPECT_LT(e1 / e2, 2.4) << e1 << " " << e2;
  EXPECT_GT(e2 / e4, 1.6) << e2 << " " << e4;
  EXPECT_LT(e2 / e4, 2.4) << e2 << " " << e4;
  // against the 0.4 rad motion: below 1.5 mrad (0.4 %); measured 0.85 mrad
  EXPECT_LT(e1, 1.5e-3) << "rad";
  // with Coulomb friction (frictionloss, non-smooth) the order is not guaranteed, the size is
  const Eigen::VectorXd coulomb = (Eigen::VectorXd(7) << 0.8, 0.8, 0.5, 0.5, 0.3, 0.2, 0.1).finished();
  const double ec = (run(sim::Integrator::kEuler, 1, coulomb) - run(sim::Integrator::kRK4, 8, coulomb)).cwiseAbs().maxCoeff();
  RecordProperty("euler_error_1ms_coulomb_rad", std::to_string(ec));
  EXPECT_LT(ec, 1.5e-3) << "rad";  // measured 0.74 mrad
}

TEST(PlantParamsTest, RejectsBadValues) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  PlantParams p;
  p.substeps = 0;
  EXPECT_THROW(MujocoPlant(test::lwr4Urdf(), model, p, 1e-3), std::invalid_argument);
  p = {};
  p.mass_error_links = {8};
  EXPECT_THROW(MujocoPlant(test::lwr4Urdf(), model, p, 1e-3), std::invalid_argument);
  p = {};
  p.torque_noise = -1;
  EXPECT_THROW(MujocoPlant(test::lwr4Urdf(), model, p, 1e-3), std::invalid_argument);
  EXPECT_THROW(MujocoPlant("/no/such.urdf", model, PlantParams{}, 1e-3), std::runtime_error);
}

}  // namespace
