// Property tests and fuzzing at the boundary a user's loop feeds: Pipeline::update(), and each
// stage on its own (the scenario loader's fuzz is in tests/test_scenario_fuzz.cpp).
//
// update(): 10^6 cycles (HFVC_FUZZ_CYCLES overrides) of random and extreme inputs, switched
// between regimes every few hundred cycles so that every mode is visited: plausible states near
// a pushed contact, joint positions at and beyond the limits, fast joints, wild torques,
// degenerate contact points (off the link, link 0 or n+1), NaN and Inf in any field, and
// references with F_d <= 0, NaN or far above the cap. Properties, every cycle: the torque is
// finite; with valid inputs the total torque (with the robot's gravity) is within the limits;
// with invalid inputs it is exactly zero. Run under ASan/UBSan by the sanitizer CI job.
#include "hfvc/common/validation.hpp"
#include "hfvc/pipeline.hpp"
#include "support/ideal_plant.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <unistd.h>

using namespace hfvc;

namespace {


long fuzzCycles() {
  const char* env = std::getenv("HFVC_FUZZ_CYCLES");
  return env ? std::atol(env) : 1000000L;
}

/// The documented input guard (docs/safety.md#input-guard), written again here from its
/// description, independently of Pipeline::checkInputs: finite, within the plausibility bounds,
/// and a contact on a link, on its surface, with a finite non-negative age.
bool plausible(const RobotModel& model, const PipelineParams& p, const Measurements& m, const ControlReference& ref) {
  const auto& b = p.input_bounds;
  const bool measured = p.observer.torque == ObserverTorque::kMeasured;
  for (int i = 0; i < model.n(); ++i) {
    if (!std::isfinite(m.q[i]) || !std::isfinite(m.dq[i]) || !std::isfinite(m.g_robot[i])) return false;
    if (measured && !std::isfinite(m.tau_msr[i])) return false;
    if (m.q[i] < model.positionLower()[i] - b.position_margin || m.q[i] > model.positionUpper()[i] + b.position_margin)
      return false;
    if (std::abs(m.dq[i]) > b.velocity_factor * model.velocityLimit()[i]) return false;
    if (std::abs(m.g_robot[i]) > model.torqueLimit()[i]) return false;  // gravity within the arm's torques
    if (measured && std::abs(m.tau_msr[i]) > b.torque_factor * model.torqueLimit()[i]) return false;
  }
  if (m.contact_valid) {
    if (m.contact.link < 1 || m.contact.link > model.n() || !m.contact.p_link.allFinite() ||
        !std::isfinite(m.contact_age) || m.contact_age < 0.0)
      return false;
    if (std::abs(model.distanceToLinkSurface(m.contact.link, m.contact.p_link)) > p.contact_max_distance) return false;
  }
  return std::isfinite(ref.F_d) && ref.F_d > 0.0 && ref.nu_d.allFinite() && ref.dnu_d.allFinite();
}

/// x * 10^e, e uniform in [-300, 300], random sign: every magnitude a double can carry.
double anyMagnitude(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> e(-300.0, 300.0), m(1.0, 10.0);
  return (rng() % 2 ? 1.0 : -1.0) * m(rng) * std::pow(10.0, e(rng));
}

class FuzzUpdate : public ::testing::TestWithParam<ObserverTorque> {};

TEST_P(FuzzUpdate, NeverGivesANonFiniteOrOutOfLimitTorque) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  const int n = model.n();
  PipelineParams p = PipelineParams::defaults(n);
  p.observer.tare_time = 0.01;
  p.observer.torque = GetParam();
  Pipeline pipe(model, p, 1e-3);
  Measurements m;
  m.resize(n);
  ControlReference ref;
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double inf = std::numeric_limits<double>::infinity(), nan = std::numeric_limits<double>::quiet_NaN();
  const double specials[] = {nan, -nan, inf, -inf, 1e300, -1e300, 1e-300, -1e-300, 0.0, 1e155, -1e155};
  const Eigen::VectorXd q_mid = 0.5 * (model.positionLower() + model.positionUpper());
  const Eigen::VectorXd q_half = 0.5 * (model.positionUpper() - model.positionLower());
  const Eigen::VectorXd& lim = model.torqueLimit();
  Eigen::VectorXd q_base = q_mid;
  // points on the surfaces of links 5-7 (within 2 cm), for plausible contacts
  std::vector<ContactPoint> surface;
  while (surface.size() < 300) {
    const ContactPoint c{5 + static_cast<int>(rng() % 3), Eigen::Vector3d(0.1 * u(rng), 0.1 * u(rng), 0.15 * u(rng))};
    if (std::abs(model.distanceToLinkSurface(c.link, c.p_link)) < 0.02) surface.push_back(c);
  }

  const long cycles = fuzzCycles();
  long non_finite = 0, beyond = 0, nonzero_invalid = 0, valid_cycles = 0, zero_valid_faults = 0;
  long mode_count[5] = {0, 0, 0, 0, 0};
  int regime = 0, burst = 0;
  for (long k = 0; k < cycles; ++k) {
    // regimes switch every 400 cycles; a long plausible stretch (regime 0) is as likely as the rest
    if (k % 400 == 0) {
      regime = static_cast<int>(rng() % 9);
      for (int i = 0; i < n; ++i) q_base[i] = q_mid[i] + 0.8 * q_half[i] * u(rng);
      if (rng() % 8 == 0) pipe.reset();
    }
    // a plausible state: near q_base, slow, the torque sensors reading gravity minus a push
    const double scale = regime == 2 ? 10.0 : 0.05;  // regime 2: fast joints (some beyond the bound)
    for (int i = 0; i < n; ++i) {
      m.q[i] = q_base[i] + 0.01 * u(rng);
      m.dq[i] = scale * u(rng);
      m.tau_msr[i] = 20.0 * u(rng);
      m.g_robot[i] = 30.0 * u(rng);
    }
    if (regime == 1)  // at and beyond the position limits
      for (int i = 0; i < n; ++i) m.q[i] = q_mid[i] + q_half[i] * (1.0 + 0.5 * u(rng)) * (u(rng) > 0 ? 1 : -1);
    if (regime == 3)  // wild torques and gravity
      for (int i = 0; i < n; ++i) {
        m.tau_msr[i] = 1e3 * u(rng);
        m.g_robot[i] = 500.0 * u(rng);
      }
    m.contact_valid = rng() % 10 != 0;
    m.contact = surface[(k / 50) % surface.size()];  // the contact stays put for a while
    if (regime == 4) {  // degenerate contacts: link 0 or n+1, anywhere, far off the link
      m.contact.link = static_cast<int>(rng() % (n + 2));
      m.contact.p_link = Eigen::Vector3d(0.1 * u(rng), 0.1 * u(rng), 0.1 * u(rng));
      if (rng() % 4 == 0) m.contact.p_link *= 100.0;
    }
    m.contact_age = rng() % 50 == 0 ? 10.0 : 0.02 * (1.0 + u(rng));
    ref.F_d = regime == 5 ? 1e4 * u(rng) : 15.0 + 5.0 * u(rng);
    ref.nu_d = Eigen::Vector2d(0.05 * u(rng), 0.05 * u(rng));
    ref.dnu_d = Eigen::Vector2d(0.05 * u(rng), 0.05 * u(rng));
    if (regime == 6) {  // every field at once, any magnitude from 1e-300 to 1e300, either sign
      for (int i = 0; i < n; ++i) {
        m.q[i] = anyMagnitude(rng);
        m.dq[i] = anyMagnitude(rng);
        m.tau_msr[i] = anyMagnitude(rng);
        m.g_robot[i] = anyMagnitude(rng);
      }
      for (int i = 0; i < 3; ++i) m.contact.p_link[i] = anyMagnitude(rng);
      m.contact_age = anyMagnitude(rng);
      ref.F_d = anyMagnitude(rng);
      ref.nu_d = Eigen::Vector2d(anyMagnitude(rng), anyMagnitude(rng));
    }
    if (regime == 7)  // every field at once: tiny values (denormal range) on a plausible state
      for (int i = 0; i < n; ++i) {
        m.dq[i] = 1e-300 * u(rng);
        m.tau_msr[i] = 1e-310 * u(rng);
      }
    // one cycle in 50 a special value in one field; regime 8: bursts of 1-30 cycles with
    // specials in every field
    if (regime == 8 && burst == 0 && rng() % 40 == 0) burst = 1 + static_cast<int>(rng() % 30);
    if (burst > 0) {
      --burst;
      for (int i = 0; i < n; ++i) {
        m.q[i] = specials[rng() % 11];
        m.dq[i] = specials[rng() % 11];
        m.tau_msr[i] = specials[rng() % 11];
        m.g_robot[i] = specials[rng() % 11];
      }
      ref.F_d = specials[rng() % 11];
    } else if (regime != 0 && rng() % 50 == 0) {  // regime 0: long plausible sequences
      const double v = specials[rng() % 11];
      switch (rng() % 7) {
        case 0: m.q[rng() % n] = v; break;
        case 1: m.dq[rng() % n] = v; break;
        case 2: m.tau_msr[rng() % n] = v; break;
        case 3: m.g_robot[rng() % n] = v; break;
        case 4: m.contact.p_link[rng() % 3] = v; break;
        case 5: m.contact_age = v; break;
        default: ref.F_d = v; break;
      }
    }
    const PipelineOutput& out = pipe.update(m, ref);
    ++mode_count[static_cast<int>(out.mode)];
    if (!out.tau.allFinite()) ++non_finite;
    if (plausible(model, p, m, ref)) {
      ++valid_cycles;
      // a non-finite computed torque would give zero torque (kFault): then the robot's own
      // gravity compensation is all that acts, and that is the robot's, not ours
      if (out.mode == Mode::kFault && out.tau.isZero(0.0)) ++zero_valid_faults;
      else
        for (int i = 0; i < n; ++i)
          if (std::abs(out.tau[i] + m.g_robot[i]) > lim[i] * (1.0 + 1e-12)) ++beyond;
    } else if (out.tau.norm() != 0.0 || out.mode != Mode::kFault) {
      ++nonzero_invalid;
    }
    // leave the latched fault now and then, so the other modes keep being exercised
    if (out.mode == Mode::kFault && rng() % 5 == 0) pipe.reset();
  }
  EXPECT_EQ(non_finite, 0);
  EXPECT_EQ(beyond, 0);
  EXPECT_EQ(nonzero_invalid, 0);
  RecordProperty("cycles", std::to_string(cycles));
  RecordProperty("valid_cycles", std::to_string(valid_cycles));
  RecordProperty("zero_torque_faults_on_valid_input", std::to_string(zero_valid_faults));
  for (int i = 0; i < 5; ++i) RecordProperty(std::string("cycles_") + toString(static_cast<Mode>(i)), std::to_string(mode_count[i]));
  std::printf("fuzz (%s torque): %ld cycles, %ld plausible, %ld non-finite torques, %ld beyond the limits, "
              "%ld invalid not zero; modes idle %ld engaged %ld stopping %ld hold %ld fault %ld\n",
              GetParam() == ObserverTorque::kMeasured ? "measured" : "commanded", cycles, valid_cycles, non_finite,
              beyond, nonzero_invalid, mode_count[0], mode_count[1], mode_count[2], mode_count[3], mode_count[4]);
  // every mode was visited, so every branch of update() ran under the fuzzer
  if (cycles >= 100000)
    for (int i = 0; i < 5; ++i) EXPECT_GT(mode_count[i], 0) << toString(static_cast<Mode>(i));
  EXPECT_GT(valid_cycles, cycles / 4);
}

INSTANTIATE_TEST_SUITE_P(ObserverTorque, FuzzUpdate,
                         ::testing::Values(ObserverTorque::kMeasured, ObserverTorque::kCommanded),
                         [](const auto& info) { return info.param == ObserverTorque::kMeasured ? "measured" : "commanded"; });

// A NaN or absurd sample, once, at any moment (during the tare too), then valid input again:
// after reset() the pipeline behaves exactly like a new one, bit for bit (no NaN bias survives).
TEST(Fuzz, ResetAfterInvalidInputIsLikeNew) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  PipelineParams p = PipelineParams::defaults(7);
  const Eigen::VectorXd q0 = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0).finished();
  for (const double bad : {std::numeric_limits<double>::quiet_NaN(), 1e155, -std::numeric_limits<double>::infinity()}) {
    for (const int at : {0, 5, 150, 400}) {  // before, while settling, during and after the tare (done at 300)
      Pipeline fresh(model, p, 1e-3), used(model, p, 1e-3);
      Measurements m;
      m.resize(7);
      m.q = q0;
      m.tau_msr.setConstant(0.3);
      m.g_robot.setConstant(1.0);
      ControlReference ref;
      for (int k = 0; k <= at; ++k) {
        Measurements mk = m;
        if (k == at) mk.dq.setConstant(bad);
        used.update(mk, ref);
      }
      EXPECT_EQ(used.output().mode, Mode::kFault);
      EXPECT_TRUE(used.output().tau.allFinite());
      used.reset();
      for (int k = 0; k < 600; ++k) {
        const PipelineOutput& a = fresh.update(m, ref);
        const PipelineOutput& b = used.update(m, ref);
        ASSERT_EQ(a.mode, b.mode) << "bad " << bad << " at " << at << ", cycle " << k;
        ASSERT_TRUE(a.tau == b.tau) << "bad " << bad << " at " << at << ", cycle " << k;
        ASSERT_TRUE(fresh.observerState().r == used.observerState().r);
      }
      EXPECT_TRUE(used.observerState().tared);
      EXPECT_TRUE(used.observerState().bias.allFinite());
    }
  }
}

// Each stage used on its own refuses non-finite input, or resets, instead of carrying it on.
TEST(StageGuards, ObserverRefusesAndRecoversFromNonFiniteAndOverflowingSamples) {
  const int n = 7;
  ResidualObserverParams op = defaultsFor<ResidualObserverParams>(n);
  op.gain = Eigen::VectorXd::Constant(n, 50.0);
  op.tare_time = 0.0;  // tared by hand below
  ResidualObserver obs(n, op, 1e-3);
  ResidualObserverState s = obs.makeState();
  const Eigen::VectorXd p = Eigen::VectorXd::Constant(n, 0.1), tau = Eigen::VectorXd::Constant(n, 2.0),
                        beta = Eigen::VectorXd::Constant(n, -1.0);
  obs.startTare(s, 5);
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(obs.update(s, p, tau, beta));
  Eigen::VectorXd bad = tau;
  bad[3] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(obs.update(s, p, bad, beta));  // during the tare: the tare is forgotten too
  EXPECT_TRUE(s.r.allFinite());
  EXPECT_TRUE(s.r.isZero(0.0));
  EXPECT_FALSE(s.tared);
  EXPECT_EQ(s.tare_remaining, 0);
  EXPECT_FALSE(obs.update(s, Eigen::VectorXd::Constant(n, 1e300), Eigen::VectorXd::Constant(n, -1e300), beta) &&
               !s.r.allFinite());
  for (int k = 0; k < 100; ++k) obs.update(s, p, tau, beta);
  EXPECT_TRUE(s.r.allFinite());
  // overflow: a finite sample whose residual is not (the momentum jumps by 1e308)
  EXPECT_FALSE(obs.update(s, Eigen::VectorXd::Constant(n, 1e308), tau, beta));
  EXPECT_TRUE(s.r.isZero(0.0));
  EXPECT_TRUE(obs.update(s, Eigen::VectorXd::Constant(n, -1e308), tau, beta));  // the new p(0)
  EXPECT_FALSE(obs.update(s, p, tau, beta));                                   // jumps again
  EXPECT_TRUE(obs.update(s, p, tau, beta));
  EXPECT_TRUE(obs.update(s, p, tau, beta));
  EXPECT_TRUE(s.r.allFinite());
}

TEST(StageGuards, EstimatorRefusesNonFiniteOrWrongSizes) {
  ForceEstimator e(7);
  ForceEstimate out;
  Eigen::Matrix<double, 3, Eigen::Dynamic> J = Eigen::Matrix<double, 3, Eigen::Dynamic>::Random(3, 7);
  Eigen::VectorXd r = Eigen::VectorXd::Random(7);
  e.estimate(J, r, out);
  EXPECT_EQ(out.rank, 3);
  r[2] = std::numeric_limits<double>::infinity();
  e.estimate(J, r, out);
  EXPECT_EQ(out.rank, 0);
  EXPECT_TRUE(out.F.isZero(0.0));
  e.estimate(J, Eigen::VectorXd::Zero(4), out);
  EXPECT_EQ(out.rank, 0);
}

TEST(StageGuards, ControllerRefusesNonFiniteInputAndCarriesNothingOn) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData data(model);
  PipelineParams pp = PipelineParams::defaults(7);
  HybridController ctrl(7, pp.control, 1e-3, 50.0);
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, -0.4, 0.0).finished();
  const Eigen::VectorXd dq = Eigen::VectorXd::Constant(7, 0.05);
  computeDynamics(model, data, q, dq);
  computeContactKinematics(model, data, {6, Eigen::Vector3d(0.0, -0.065, 0.04)});
  HybridControllerState s;
  ctrl.reset(s, q);
  HybridControllerDiagnostics d;
  ControlReference ref;
  ref.nu_d << 0.015, 0.03;
  Eigen::VectorXd tau = Eigen::VectorXd::Constant(7, 42.0);
  const Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(ctrl.compute(data, q, dq, R, Eigen::Vector3d(nan, 0, 10), ref, false, s, tau, d));
  EXPECT_TRUE((tau.array() == 42.0).all());  // untouched
  Eigen::Matrix3d Rbad = R;
  Rbad(1, 1) = nan;
  EXPECT_FALSE(ctrl.compute(data, q, dq, Rbad, Eigen::Vector3d(0, 0, 10), ref, false, s, tau, d));
  ControlReference rbad = ref;
  rbad.nu_d[0] = nan;
  EXPECT_FALSE(ctrl.compute(data, q, dq, R, Eigen::Vector3d(0, 0, 10), rbad, false, s, tau, d));
  EXPECT_FALSE(ctrl.compute(data, q.head(6), dq, R, Eigen::Vector3d(0, 0, 10), ref, false, s, tau, d));  // wrong size
  EXPECT_TRUE(s.e_nu.allFinite());
  // a torque that would overflow: refused, and the integral restarts
  EXPECT_FALSE(ctrl.compute(data, q, dq, R, Eigen::Vector3d(0, 0, 1e308), ref, false, s, tau, d) && !tau.allFinite());
  ASSERT_TRUE(ctrl.compute(data, q, dq, R, Eigen::Vector3d(0, 0, 10), ref, false, s, tau, d));
  EXPECT_TRUE(tau.allFinite());
  EXPECT_TRUE(s.e_nu.allFinite());
}

}  // namespace
