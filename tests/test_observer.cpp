// Observer stage: the residual (7) against an ideal plant (Pinocchio forward dynamics of the
// same model, RK4), with a known external force at a known point.
#include "hfvc/observer/residual_observer.hpp"
#include "support/ideal_plant.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

using namespace hfvc;

namespace {

constexpr double kDt = 1e-3;

// The observer alone, with no start-up tare (the tests that tare call startTare themselves).
ResidualObserverParams gains(Eigen::VectorXd K, BetaQuadrature quadrature = BetaQuadrature::kTrapezoid) {
  ResidualObserverParams p = defaultsFor<ResidualObserverParams>(static_cast<int>(K.size()));
  p.gain = std::move(K);
  p.quadrature = quadrature;
  p.tare_time = 0.0;
  return p;
}

struct ObserverTest : ::testing::Test {
  RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData data{model};
  test::IdealPlant plant{model};
  Eigen::VectorXd q0 = (Eigen::VectorXd(7) << 0.2, 0.6, -0.3, -1.2, 0.4, 0.8, 0.1).finished();
  // A torque-sensor offset the model does not know, for the tare tests: the measured torque is off by it.
  const Eigen::VectorXd offset = (Eigen::VectorXd(7) << 0.8, -1.1, 0.3, 0.5, -0.2, 0.15, 0.05).finished();

  ResidualObserver makeObserver(double K) { return ResidualObserver(7, gains(Eigen::VectorXd::Constant(7, K)), kDt); }

  // One observer sample at the plant's current state, with the torque that acted over the
  // last period.
  void observe(const ResidualObserver& obs, ResidualObserverState& s, const Eigen::VectorXd& tau_applied) {
    computeDynamics(model, data, plant.q, plant.dq);
    obs.update(s, data.p, tau_applied, data.CTdq - data.g);
  }

  // Computed-torque tracking of q_d(t) = q0 + A_i (1 - cos w_i t): joint speeds up to
  // ~2 rad/s and accelerations up to ~18 rad/s^2 (the torque the motors apply, gravity included).
  Eigen::VectorXd trackingTorque(double t) {
    Eigen::VectorXd qd(7), dqd(7), ddqd(7);
    for (int i = 0; i < 7; ++i) {
      const double w = 2 * M_PI * (0.3 + 0.17 * i), A = 0.5 - 0.04 * i;
      qd[i] = q0[i] + A * (1.0 - std::cos(w * t));
      dqd[i] = A * w * std::sin(w * t);
      ddqd[i] = A * w * w * std::cos(w * t);
    }
    computeDynamics(model, data, plant.q, plant.dq);
    const Eigen::VectorXd a = ddqd + 400.0 * (qd - plant.q) + 40.0 * (dqd - plant.dq);
    return data.M * a + data.Cdq + data.g;
  }

  // Runs 10 s of excited motion without contact; returns max_k max_i |r_i|.
  double excitedMotionResidual(double dt, int substeps, BetaQuadrature quad, double* max_speed = nullptr) {
    const ResidualObserver obs(7, gains(Eigen::VectorXd::Constant(7, 50.0), quad), dt);
    auto s = obs.makeState();
    plant.q = q0;
    plant.dq.setZero();
    Eigen::VectorXd tau = Eigen::VectorXd::Zero(7);
    observe(obs, s, tau);
    double worst = 0.0, speed = 0.0;
    const int steps = static_cast<int>(std::lround(10.0 / dt));
    for (int k = 1; k <= steps; ++k) {
      tau = trackingTorque((k - 1) * dt);
      plant.step(tau, dt, substeps);
      observe(obs, s, tau);
      worst = std::max(worst, s.r.cwiseAbs().maxCoeff());
      speed = std::max(speed, plant.dq.cwiseAbs().maxCoeff());
    }
    if (max_speed) *max_speed = speed;
    return worst;
  }
};

// The discrete residual is exact for the zero-order-held torque; the only error left without
// contact is the quadrature of beta = C^T dq - g over a sample, ~ dt^2/12 |beta''| in r
// (second order). At 10 kHz this is below 1e-6 N m for this motion.
TEST_F(ObserverTest, StaysAtZeroWithoutContactDuringExcitedMotion) {
  double speed = 0.0;
  const double worst = excitedMotionResidual(1e-4, 1, BetaQuadrature::kTrapezoid, &speed);
  EXPECT_GT(speed, 1.0) << "the motion is not excited enough to test anything";
  EXPECT_LT(worst, 1e-6) << "max |r_i| over 10 s at 10 kHz [N m]";
  RecordProperty("max_abs_residual_10kHz_Nm", std::to_string(worst));
}

// At the 1 kHz control rate the same motion leaves a quadrature error of a few 1e-5 N m,
// shrinking as dt^2: this pins the documented discretization down.
TEST_F(ObserverTest, QuadratureErrorWithoutContactIsSecondOrderInTheSamplePeriod) {
  const double e1 = excitedMotionResidual(1e-3, 4, BetaQuadrature::kTrapezoid);
  const double e2 = excitedMotionResidual(2e-3, 4, BetaQuadrature::kTrapezoid);
  EXPECT_LT(e1, 1e-4) << "1 kHz, [N m]";
  EXPECT_NEAR(e2 / e1, 4.0, 0.8) << "e(2 ms) = " << e2 << ", e(1 ms) = " << e1;
  const double am3 = excitedMotionResidual(1e-3, 4, BetaQuadrature::kAdamsMoulton3);
  EXPECT_LT(am3, 1e-4) << "Adams-Moulton variant, 1 kHz [N m]";
  RecordProperty("max_abs_residual_1kHz_Nm", std::to_string(e1));
}

TEST_F(ObserverTest, ConvergesToTheContactTorqueWithinOnePercentAfterFiveTimeConstants) {
  const double K = 100.0;
  const ResidualObserver obs = makeObserver(K);
  auto s = obs.makeState();
  plant.q = q0;
  plant.dq.setZero();
  const ContactPoint c{6, Eigen::Vector3d(0.065, 0.0, 0.04)};
  const Eigen::Vector3d F(3.0, 14.0, -5.0);
  plant.contact = c;

  Eigen::VectorXd tau = Eigen::VectorXd::Zero(7);
  observe(obs, s, tau);
  const int step_at = 200, settle = static_cast<int>(std::lround(5.0 / K / kDt));
  for (int k = 1; k <= step_at + settle; ++k) {
    if (k == step_at + 1) plant.force_law = [F](const Eigen::Vector3d&, const Eigen::Vector3d&) { return F; };
    // joint PD hold (stiff), gravity compensated: the arm deflects a little under the force
    computeDynamics(model, data, plant.q, plant.dq);
    tau = data.M * (-(900.0 * (plant.q - q0)) - 60.0 * plant.dq) + data.Cdq + data.g;
    plant.step(tau, kDt);
    observe(obs, s, tau);
    if (k == step_at) EXPECT_LT(s.r.norm(), 1e-8);
  }
  Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, 7);
  Eigen::Vector3d x, xd;
  plant.pointState(plant.q, plant.dq, c, x, xd, &J);
  const Eigen::VectorXd tau_c = J.transpose() * F;
  EXPECT_LT((s.r - tau_c).norm(), 0.01 * tau_c.norm()) << "r = " << s.r.transpose() << "\ntau_c = " << tau_c.transpose();
}

TEST_F(ObserverTest, FollowsTheFirstOrderLawExactlyForAStaticContactTorque) {
  // The arm is held exactly still by cancelling the (known) contact torque: tau_c is then
  // constant and r_k must equal (1 - exp(-K t_k)) tau_c to round-off.
  const double K = 30.0;
  const ResidualObserver obs = makeObserver(K);
  auto s = obs.makeState();
  plant.q = q0;
  plant.dq.setZero();
  const ContactPoint c{7, Eigen::Vector3d(0.045, 0.0, 0.02)};
  const Eigen::Vector3d F(-12.0, 2.0, 4.0);
  Eigen::Matrix<double, 3, Eigen::Dynamic> J(3, 7);
  Eigen::Vector3d x, xd;
  plant.pointState(plant.q, plant.dq, c, x, xd, &J);
  const Eigen::VectorXd tau_c = J.transpose() * F;
  plant.contact = c;
  plant.force_law = [F](const Eigen::Vector3d&, const Eigen::Vector3d&) { return F; };
  computeDynamics(model, data, plant.q, plant.dq);
  const Eigen::VectorXd tau = data.g - tau_c;
  observe(obs, s, tau);
  for (int k = 1; k <= 300; ++k) {
    plant.step(tau, kDt);
    observe(obs, s, tau);
    const Eigen::VectorXd expected = (1.0 - std::exp(-K * k * kDt)) * tau_c;
    ASSERT_LT((s.r - expected).norm(), 1e-9 * tau_c.norm()) << "sample " << k;
  }
}

TEST_F(ObserverTest, TaringRemovesAConstantBiasMeasuredAtRest) {
  const ResidualObserver obs = makeObserver(100.0);
  auto s = obs.makeState();
  plant.q = q0;
  plant.dq.setZero();
  computeDynamics(model, data, plant.q, plant.dq);
  const Eigen::VectorXd tau = data.g;
  observe(obs, s, tau + offset);
  for (int k = 1; k <= 500; ++k) {  // let the residual settle on the bias
    plant.step(tau, kDt);
    observe(obs, s, tau + offset);
  }
  EXPECT_GT(s.r.norm(), 0.9 * offset.norm());  // untared: the bias shows up in r
  obs.startTare(s, 200);
  for (int k = 0; k < 200; ++k) {
    plant.step(tau, kDt);
    observe(obs, s, tau + offset);
  }
  ASSERT_TRUE(s.tared);
  EXPECT_LT((s.bias + offset).norm(), 1e-3 * offset.norm());  // r_raw -> -offset (sign of (7))
  EXPECT_LT(s.r.norm(), 1e-3 * offset.norm());
}

// The start-up tare: r starts at 0 and reaches a constant bias as 1 - exp(-K_I t). Averaged from
// the first sample, 0.2 s at 50/s kept 1 - 1/(K_I tare_time) = 90 % of it, and r carried the
// other 10 % from then on (0.5 N m on the realistic experiment 1's joint 2). It now waits
// 5 / K_I before averaging: what is left is e^-5 (1 - e^-10) / 10 = 0.07 % of the bias.
TEST_F(ObserverTest, TheStartUpTareWaitsForTheResidualToSettle) {
  ResidualObserverParams p = gains(Eigen::VectorXd::Constant(7, 50.0));
  p.tare_time = 0.2;
  const ResidualObserver obs(7, p, kDt);
  EXPECT_EQ(obs.tareSamples(), 100 + 200);
  auto s = obs.makeState();
  plant.q = q0;
  plant.dq.setZero();
  computeDynamics(model, data, plant.q, plant.dq);
  const Eigen::VectorXd tau = data.g;
  for (int k = 0; k < obs.tareSamples(); ++k) {
    ASSERT_FALSE(obs.ready(s)) << "sample " << k;
    observe(obs, s, tau + offset);
    plant.step(tau, kDt);
  }
  ASSERT_TRUE(obs.ready(s));
  EXPECT_LT((s.bias + offset).norm(), 1e-3 * offset.norm());
  EXPECT_LT(s.r.norm(), 1e-3 * offset.norm());
}

// The gravity fit on its own (docs/method.md#gravity-fit), at experiment 2's initial pose. A load
// is found: its gravity at the pose is the bias's, to 1e-3. A torque-sensor offset is not taken
// for one: 1 N m on joint 6 fits as 0.5 kg at 2.4 m, outside max_com, so the load fit is refused
// (and, with the scale, dropped for the scale alone); the tare alone removes an offset everywhere.
TEST_F(ObserverTest, TheGravityFitFindsALoadAndTakesNoSensorOffsetForOne) {
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, -0.4, 0.0, 1.7, 0.0, -1.0, 0.0).finished();
  computeDynamics(model, data, q, Eigen::VectorXd::Zero(7));
  computeLoadGravityRegressor(model, data, q);
  GravityFitParams load_only;
  load_only.load = true;
  GravityFitParams both = load_only;
  both.scale = true;
  const GravityFit fit_load(7, load_only), fit_both(7, both);
  auto s = fit_load.makeState();
  // a 0.8 kg load at (0.02, -0.01, 0.06) m: b0 = -(its gravity)
  const Eigen::Vector4d theta(0.8, 0.8 * 0.02, -0.8 * 0.01, 0.8 * 0.06);
  const Eigen::VectorXd load = data.Y_load * theta;
  fit_load.fit(s, -load, data.g, data.Y_load);
  ASSERT_TRUE(s.fitted);
  EXPECT_LT((s.dg0 - load).norm(), 1e-3 * load.norm());
  EXPECT_NEAR(s.mass, 0.8, 0.05);
  // the offset
  Eigen::VectorXd joint6_offset = Eigen::VectorXd::Zero(7);
  joint6_offset[5] = 1.0;
  fit_load.fit(s, joint6_offset, data.g, data.Y_load);
  EXPECT_FALSE(s.fitted);
  EXPECT_TRUE(s.rejected);
  EXPECT_EQ(s.dg0.norm(), 0.0);
  fit_both.fit(s, joint6_offset, data.g, data.Y_load);
  if (s.fitted) {
    EXPECT_EQ(s.mass, 0.0);
    EXPECT_LT(std::abs(s.scale), 0.05);
  }
  // a mass error common to every link, with the load's columns in the fit too
  fit_both.fit(s, -0.05 * data.g, data.g, data.Y_load);
  ASSERT_TRUE(s.fitted);
  EXPECT_LT((s.dg0 - 0.05 * data.g).norm(), 1e-2 * 0.05 * data.g.norm());
}

// The friction model (docs/method.md#friction): a plant whose joints lose exactly
// tau_f(dq) = c tanh(dq / s) + b dq leaves that torque in the residual of a torque signal taken
// before friction, and the model removes it (what is left: the friction's change within a sample,
// which the zero-order-held plant torque does not follow).
TEST_F(ObserverTest, TheFrictionModelRemovesTheJointFrictionFromTheResidual) {
  ResidualObserverParams with = gains(Eigen::VectorXd::Constant(7, 50.0));
  with.friction.coulomb = (Eigen::VectorXd(7) << 2.0, 2.0, 1.5, 1.5, 0.8, 0.5, 0.3).finished();
  with.friction.viscous = Eigen::VectorXd::Constant(7, 0.3);
  const ResidualObserver obs_with(7, with, kDt), obs_without(7, gains(Eigen::VectorXd::Constant(7, 50.0)), kDt);
  ASSERT_TRUE(obs_with.hasFriction());
  ASSERT_FALSE(obs_without.hasFriction());
  auto sw = obs_with.makeState(), so = obs_without.makeState();
  plant.q = q0;
  plant.dq.setZero();
  Eigen::VectorXd tau = Eigen::VectorXd::Zero(7), tau_f(7), beta(7);
  auto sample = [&] {
    computeDynamics(model, data, plant.q, plant.dq);
    beta = data.CTdq - data.g;
    obs_without.update(so, data.p, tau, beta);
    obs_with.subtractFriction(plant.dq, beta);
    obs_with.update(sw, data.p, tau, beta);
  };
  sample();
  double worst_with = 0.0, worst_without = 0.0, worst_friction = 0.0;
  for (int k = 1; k <= 5000; ++k) {
    tau = trackingTorque((k - 1) * kDt);  // the command, before friction
    for (int i = 0; i < 7; ++i)
      tau_f[i] = with.friction.coulomb[i] * std::tanh(plant.dq[i] / with.friction.smoothing) +
                 with.friction.viscous[i] * plant.dq[i];
    plant.step(tau - tau_f, kDt, 4);
    sample();
    if (k > 500) {  // after the residual's 10 time constants
      worst_with = std::max(worst_with, sw.r.cwiseAbs().maxCoeff());
      worst_without = std::max(worst_without, so.r.cwiseAbs().maxCoeff());
      worst_friction = std::max(worst_friction, tau_f.cwiseAbs().maxCoeff());
    }
  }
  EXPECT_GT(worst_without, 0.8 * 2.0);          // the 2 N m Coulomb friction of joints 1-2 is in r
  EXPECT_LT(worst_with, 0.05 * worst_friction) << worst_with << " of " << worst_friction;
}

// The central-difference residual (docs/method.md#residual) takes C^T dq_c from the
// Christoffel identity M' = C + C^T, with M' = (M(q_k) - M(q_{k-2})) / 2dt and C dq_c by RNEA
// (computeCoriolisProduct), instead of Pinocchio's Coriolis matrix. Along the excited motion
// (joint speeds up to ~2 rad/s) the two agree to second order in dt, and the residual without
// contact stays at the quadrature error's level.
struct CentralRun {
  double worst_identity = 0.0;  ///< max_k |observer's C^T dq_c - the matrix's C^T dq_c|_inf [N m]
  double scale = 0.0;           ///< max_k |C^T dq_c (matrix)|_inf [N m]
  double worst_r = 0.0;         ///< max_k |r|_inf, no contact [N m] (after a refusal: from 3 samples on)
  int refused = 0;              ///< samples the observer refused
};

// 10 s of the excited motion through the central-difference observer. The observer's own
// beta = C^T dq_c - g(q_{k-1}) (its friction model is zero) is compared with Pinocchio's Coriolis
// matrix at the same point. nan_at >= 0: that sample's torque is NaN (the observer refuses it,
// clears, and restarts).
CentralRun runCentral(ObserverTest& f, double dt, int nan_at = -1) {
  ResidualObserverParams p = gains(Eigen::VectorXd::Constant(7, 50.0));
  p.velocity = ObserverVelocity::kCentralDifference;
  const ResidualObserver obs(7, p, dt);
  auto s = obs.makeState();
  RobotData side(f.model);  // the matrix reference, in its own workspace
  Eigen::VectorXd cdq(7), g_prev = Eigen::VectorXd::Zero(7), tau_in(7);
  f.plant.q = f.q0;
  f.plant.dq.setZero();
  Eigen::VectorXd tau = Eigen::VectorXd::Zero(7);
  CentralRun out;
  int since_refusal = 1000;
  const int steps = static_cast<int>(std::lround(10.0 / dt));
  for (int k = 0; k <= steps; ++k) {
    if (k > 0) {
      tau = f.trackingTorque((k - 1) * dt);
      f.plant.step(tau, dt, 4);
    }
    const bool delayed = obs.delayedPoint(s, f.plant.q);
    if (delayed) {
      computeCoriolisProduct(f.model, f.data, s.delayed.q1, s.delayed.dq_c, cdq);
      computeCoriolis(f.model, side, s.delayed.q1, s.delayed.dq_c);
    }
    computeDynamics(f.model, f.data, f.plant.q, f.plant.dq);
    tau_in = tau;  // tau over (t_{k-1}, t_k]; gravity at q_k
    if (k == nan_at) tau_in[2] = NAN;
    if (!obs.updateCentral(s, f.plant.q, f.data.M, tau_in, f.data.g, cdq)) {
      ++out.refused;
      since_refusal = 0;
    } else if (delayed && since_refusal > 2) {  // the update ran at k-1 with the observer's beta
      out.worst_identity = std::max(out.worst_identity, (s.delayed.beta + g_prev - side.CTdq).cwiseAbs().maxCoeff());
      out.scale = std::max(out.scale, side.CTdq.cwiseAbs().maxCoeff());
    }
    ++since_refusal;
    g_prev = f.data.g;
    if (k > 2 && since_refusal > 3) out.worst_r = std::max(out.worst_r, s.r.cwiseAbs().maxCoeff());
  }
  return out;
}

TEST_F(ObserverTest, TheCentralDifferenceResidualsCoriolisTermIsSecondOrderAndMatchesTheMatrix) {
  const CentralRun r1 = runCentral(*this, 1e-3), r2 = runCentral(*this, 2e-3);
  EXPECT_EQ(r1.refused, 0);
  EXPECT_GT(r1.scale, 1.0) << "the motion is not excited enough to test anything";
  // measured 2.5e-5 N m of 3.3 N m (8e-6 relative); the bound leaves 13x for other machines' rounding
  EXPECT_LT(r1.worst_identity, 1e-4 * r1.scale) << "1 kHz: " << r1.worst_identity << " of " << r1.scale << " N m";
  EXPECT_NEAR(r2.worst_identity / r1.worst_identity, 4.0, 0.8)
      << "e(2 ms) = " << r2.worst_identity << ", e(1 ms) = " << r1.worst_identity;
  // measured 1.35e-4 N m (the quadrature's and the central difference's O(dt^2))
  EXPECT_LT(r1.worst_r, 5e-4) << "max |r_i| over 10 s at 1 kHz, no contact [N m]";
  RecordProperty("central_identity_error_1kHz_Nm", std::to_string(r1.worst_identity));
  RecordProperty("central_identity_scale_Nm", std::to_string(r1.scale));
  RecordProperty("central_residual_1kHz_Nm", std::to_string(r1.worst_r));
}

// A refused sample (a NaN torque at 5 s, mid-motion) clears the central-difference history; the
// residual restarts from the next samples and stays at the quadrature level, as before it.
TEST_F(ObserverTest, TheCentralDifferenceResidualRestartsCleanlyAfterARefusedSample) {
  const CentralRun clean = runCentral(*this, 1e-3), broken = runCentral(*this, 1e-3, 5000);
  EXPECT_EQ(broken.refused, 1);
  EXPECT_LT(broken.worst_identity, 1e-4 * broken.scale);
  EXPECT_LT(broken.worst_r, 5e-4) << "clean run: " << clean.worst_r << " N m";
}

TEST(ObserverParams, RejectsBadGainsAndPeriods) {
  EXPECT_THROW(ResidualObserver(7, gains(Eigen::VectorXd::Constant(7, -1.0)), 1e-3), std::invalid_argument);
  EXPECT_THROW(ResidualObserver(7, gains(Eigen::VectorXd::Constant(6, 10.0)), 1e-3), std::invalid_argument);
  EXPECT_THROW(ResidualObserver(7, gains(Eigen::VectorXd::Constant(7, 10.0)), 0.0), std::invalid_argument);
  EXPECT_THROW(ResidualObserver(7, gains(Eigen::VectorXd::Constant(7, NAN)), 1e-3), std::invalid_argument);
}

}  // namespace
