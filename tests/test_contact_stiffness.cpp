// Controller stage, stiffness-aware force gain (contact_stiffness.hpp, docs/method.md#stiffness):
// the estimate recovers a known stiffness through the observer's lag and despite a ramp the force
// does not see, holds without excitation, and the schedule keeps the linear force loop stable
// where the fixed gain is not.
#include "hfvc/controller/contact_stiffness.hpp"
#include "hfvc/controller/hybrid_controller.hpp"
#include "hfvc/common/validation.hpp"
#include "hfvc/pipeline.hpp"
#include "support/ideal_plant.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <cmath>
#include <random>

using namespace hfvc;

namespace {

constexpr double kDt = 1e-3;

// Drives the estimator with y_f(t) = A sin(2 pi f t) + ramp t, and |F_hat| = F0 + K (y_f - ramp t)
// passed through the residual's first-order lag (rate K_I), plus white noise: the spring sees
// the oscillation but not the ramp (the point sliding along a tilted hand surface).
struct Drive {
  double K = 3000, A = 1e-3, freq = 3.0, ramp = 0.0, noise = 0.0, K_I = 50.0;
  double e_f_offset = 0.0;  // added to F_d - |F_hat| (F_d = 15 N)
  double run(const ContactStiffnessParams& p, ContactStiffnessState& s, double T, unsigned seed = 4) const {
    const ContactStiffnessFilter c = ContactStiffnessFilter::make(p, kDt, K_I);
    std::mt19937 rng(seed);
    std::normal_distribution<double> n01;
    const double a = std::exp(-K_I * kDt);
    double f_lag = 0.0, scale = 1.0;
    for (int k = 0; k < std::lround(T / kDt); ++k) {
      const double t = k * kDt;
      const double w = 2 * M_PI * freq;
      const double yd = A * w * std::cos(w * t) + ramp;
      f_lag = a * f_lag + (1 - a) * K * A * std::sin(w * t);
      const double f = 15.0 + f_lag + noise * n01(rng);
      scale = updateContactStiffness(p, c, s, yd, f, e_f_offset + 15.0 - f);
    }
    return scale;
  }
};

ContactStiffnessParams defaults() { return ContactStiffnessParams{}; }

// the filters for the Drive's period and lag rate (50/s, the experiments' residual gain)
ContactStiffnessFilter filter(const ContactStiffnessParams& p) { return ContactStiffnessFilter::make(p, kDt, 50.0); }

ContactStiffnessState fresh(const ContactStiffnessParams& p) {
  ContactStiffnessState s;
  resetContactStiffness(p, s);
  return s;
}

}  // namespace

TEST(ContactStiffness, RecoversAKnownStiffnessThroughTheObserverLag) {
  for (double K : {200.0, 1000.0, 5000.0}) {
    for (double freq : {1.5, 4.0, 9.0}) {
      const auto p = defaults();
      ContactStiffnessState s = fresh(p);
      Drive d;
      d.K = K;
      d.freq = freq;
      d.noise = 0.05;  // N, white, as the residual's noise on a still arm
      d.run(p, s, 3.0);
      // without noise the error is 0.04 %; with it, over 40 seeds, the spread at the worst case
      // (K = 200: 0.2 N of signal against 0.05 N of noise, at 9 Hz) is 1.7 % (1 sigma): 6 % is
      // 3.5 sigma there and much more elsewhere
      EXPECT_NEAR(s.K_fit, K, 0.06 * K) << "K " << K << " f " << freq;
      // the gain's estimate: the fit, within attack_time, for a stiff hand; decaying from K_d
      // for a soft one (it also holds the decayed peak of the first window's fit: 10 % covers
      // that)
      const double expected = std::max(s.K_fit, p.design_stiffness * std::exp(-3.0 / p.release_time));
      EXPECT_NEAR(s.K_hat, expected, 0.1 * expected) << K;
    }
  }
}

// The ramp is the reason for the second high-pass (header): a single one turns it into a
// constant offset of y_hp with no force change, which biased K_hat low by 2.5-3x in closed loop.
TEST(ContactStiffness, ARampTheForceDoesNotSeeDoesNotBiasTheEstimate) {
  const auto p = defaults();
  ContactStiffnessState s = fresh(p);
  Drive d;
  d.K = 5000;
  d.ramp = 5e-3;  // m/s along w: a 0.1 m/s slide along a hand surface tilted by 3 deg
  d.run(p, s, 3.0);
  EXPECT_NEAR(s.K_hat, 5000, 0.05 * 5000);
}

TEST(ContactStiffness, HoldsWithoutExcitationAndStartsAtTheDesignValue) {
  auto p = defaults();
  ContactStiffnessState s = fresh(p);
  EXPECT_EQ(s.K_hat, p.design_stiffness);
  Drive d;
  d.A = 0.2 * p.min_excitation;  // far below the excitation gate, with noise on the force
  d.K = 5000;
  d.noise = 0.5;
  EXPECT_EQ(d.run(p, s, 2.0), 1.0);
  EXPECT_EQ(s.K_fit, p.design_stiffness);  // never updated

  // estimate, then let the motion stop: while the window still holds the motion K_hat barely
  // moves, and once its RMS is below the gate K_hat is frozen
  d.A = 1e-3;
  d.noise = 0.0;
  d.run(p, s, 2.0);
  const double K_learned = s.K_hat;
  EXPECT_NEAR(K_learned, 5000, 150);
  for (int k = 0; k < 5000; ++k) updateContactStiffness(p, filter(p), s, 0.0, 15.0, 0.0);
  EXPECT_NEAR(s.K_fit, K_learned, 0.01 * K_learned);
  EXPECT_LT(std::sqrt((1 - std::exp(-kDt / p.window)) * s.S_yy), p.min_excitation);
  const double K_frozen = s.K_fit;
  for (int k = 0; k < 5000; ++k) updateContactStiffness(p, filter(p), s, 0.0, 15.0, 0.0);
  EXPECT_EQ(s.K_fit, K_frozen);
}

// Engagement, a push and a release are large-signal events: while |e_f| > max_force_error the
// sums are frozen, so they never enter the fit.
TEST(ContactStiffness, TheFitIsFrozenWhileTheForceErrorIsLarge) {
  const auto p = defaults();
  ContactStiffnessState s = fresh(p);
  Drive d;
  d.K = 5000;
  d.A = 0.5e-3;  // +-2.5 N about F_d
  d.e_f_offset = p.max_force_error + 3.0;
  EXPECT_EQ(d.run(p, s, 2.0), 1.0);
  EXPECT_EQ(s.S_yy, 0.0);
  EXPECT_EQ(s.K_fit, p.design_stiffness);
  d.e_f_offset = 0.0;
  d.run(p, s, 2.0);
  EXPECT_NEAR(s.K_fit, 5000, 150);
}

TEST(ContactStiffness, ScheduleIsOneUpToTheDesignStiffnessThenFallsAsItsInverseSquare) {
  auto p = defaults();
  EXPECT_EQ(forceGainScale(p, 0.0), 1.0);
  EXPECT_EQ(forceGainScale(p, p.design_stiffness), 1.0);
  EXPECT_DOUBLE_EQ(forceGainScale(p, 2 * p.design_stiffness), 0.25);
  EXPECT_DOUBLE_EQ(forceGainScale(p, 10 * p.design_stiffness), 0.01);
  p.enabled = false;
  EXPECT_EQ(forceGainScale(p, 10 * p.design_stiffness), 1.0);
  ContactStiffnessState s = fresh(p);
  Drive d;
  d.K = 5000;
  EXPECT_EQ(d.run(p, s, 2.0), 1.0);
}

// A person pushing while the robot backs away correlates force up with y_f down: the fit is
// clamped at 0, and the estimate the gain uses falls back only at release_time.
TEST(ContactStiffness, ANegativeFitIsClampedAndReleasedSlowly) {
  const auto p = defaults();
  ContactStiffnessState s = fresh(p);
  Drive d;
  d.K = 5000;
  d.run(p, s, 2.0);
  const double K_stiff = s.K_hat;
  EXPECT_NEAR(K_stiff, 5000, 150);
  d.K = -2000;
  d.run(p, s, 1.0);
  EXPECT_EQ(s.K_fit, 0.0);
  // the fit hit 0 within the first window; since then K_hat only decays: after 1 s it is at
  // least exp(-1 s / release_time) of its value
  EXPECT_GE(s.K_hat, K_stiff * std::exp(-1.0 / p.release_time) * 0.999);
  EXPECT_LE(s.K_hat, K_stiff);
  EXPECT_LT(forceGainScale(p, s.K_hat), 0.02);  // the gain stays low
  // with nothing stiff in sight it does fall back to the design value
  for (int k = 0; k < 60000; ++k) updateContactStiffness(p, filter(p), s, 0.0, 15.0, 0.0);
  EXPECT_LT(s.K_hat, p.design_stiffness);
}

TEST(ContactStiffness, NegativeCorrelationFromTheStartLeavesTheGainAndNonFiniteInputIsIgnored) {
  const auto p = defaults();
  ContactStiffnessState s = fresh(p);
  Drive d;
  d.K = -2000;
  EXPECT_EQ(d.run(p, s, 2.0), 1.0);
  EXPECT_EQ(s.K_fit, 0.0);
  EXPECT_LE(s.K_hat, p.design_stiffness);
  const ContactStiffnessState before = s;
  EXPECT_EQ(updateContactStiffness(p, filter(p), s, std::nan(""), 15.0, 0.0), 1.0);
  EXPECT_EQ(updateContactStiffness(p, filter(p), s, 0.01, 15.0, std::nan("")), 1.0);
  EXPECT_EQ(updateContactStiffness(p, filter(p), s, 0.01, INFINITY, 0.0), 1.0);
  EXPECT_EQ(s.S_yy, before.S_yy);
  EXPECT_EQ(s.f_prev, before.f_prev);
  // finite but absurd: the sums overflow, the fit restarts, K_hat and the scale stay finite
  const double K = s.K_hat;
  for (int k = 0; k < 10; ++k) {
    const double scale = updateContactStiffness(p, filter(p), s, 1e300, k % 2 ? 1e300 : -1e300, 0.0);
    EXPECT_TRUE(scale > 0.0 && scale <= 1.0) << scale;
  }
  EXPECT_TRUE(std::isfinite(s.S_yy) && std::isfinite(s.S_yf));
  EXPECT_EQ(s.K_hat, K);
}

TEST(ContactStiffness, ParametersOutOfRangeNameTheKey) {
  const auto bad = [](auto mutate, const char* key) {
    auto p = defaults();
    mutate(p);
    try {
      p.validate();
      ADD_FAILURE() << key << " accepted";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  bad([](auto& p) { p.design_stiffness = 0; }, "control.stiffness.design_stiffness");
  bad([](auto& p) { p.highpass = NAN; }, "control.stiffness.highpass");
  bad([](auto& p) { p.window = 0; }, "control.stiffness.window");
  bad([](auto& p) { p.min_excitation = 1; }, "control.stiffness.min_excitation");
  bad([](auto& p) { p.release_time = 0; }, "control.stiffness.release_time");
  // the lag rate and the period are arguments, checked where the filters are made
  for (double rate : {0.0, -1.0, double(NAN), 2e4}) {
    try {
      ContactStiffnessFilter::make(defaults(), kDt, rate);
      ADD_FAILURE() << "observer_rate " << rate << " accepted";
    } catch (const ConfigError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("observer_rate: must be a finite number in (0, 10000] 1/s", 0), 0u) << e.what();
    }
  }
  EXPECT_THROW(ContactStiffnessFilter::make(defaults(), 0.0, 50.0), ConfigError);
}

// The Pipeline hands the lag rate to its controller from its own observer (its smallest gain),
// so a scenario never sets it and cannot get it wrong; the period is the pipeline's.
TEST(ContactStiffness, ThePipelineHandsTheObserverGainToTheController) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  PipelineParams pp = PipelineParams::defaults(7);
  pp.observer.gain = Eigen::VectorXd::Constant(7, 100.0);
  pp.observer.gain[3] = 80.0;
  const Pipeline pipe(model, pp, 2e-3);
  const ContactStiffnessFilter& c = pipe.controller().stiffnessFilter();
  EXPECT_EQ(c.lag_decay, std::exp(-80.0 * 2e-3));
  EXPECT_EQ(c.dt, 2e-3);
  EXPECT_EQ(pipe.controller().dt(), 2e-3);
  EXPECT_TRUE(!pipe.controller().includesGravity());  // the LWR4 compensates gravity itself
}

// The linearised force loop against a hand (K, D), built from the physical equations rather
// than from the header's polynomial: state (y_f, y_f', F_hat),
//   y_f'' = -k_f F_hat - k_df y_f'          (19), about the equilibrium
//   F_hat' = K_I (K y_f + D y_f' - F_hat)   the residual's first-order lag of the hand's force.
// Its eigenvalues are computed numerically, independently of the Routh bound the header derives.
namespace {
double maxRealRoot(double k_f, double k_df, double K_I, double K, double D) {
  Eigen::Matrix3d A;
  A << 0, 1, 0,  //
      0, -k_df, -k_f,  //
      K_I * K, K_I * D, -K_I;
  return Eigen::EigenSolver<Eigen::Matrix3d>(A, false).eigenvalues().real().maxCoeff();
}
}  // namespace

TEST(StiffnessSchedule, KeepsTheLinearForceLoopStableWhereTheFixedGainIsNot) {
  const HybridControllerParams c;  // the paper's k_f, k_df
  const ContactStiffnessParams p;  // K_d = 500 N/m
  const double K_I = 50.0, K_d = p.design_stiffness;  // the experiments' residual gain
  // the failing fault-matrix row: 5000 N/m, 10 N s/m, fixed gain -> unstable
  EXPECT_GT(maxRealRoot(c.k_f, c.k_df, K_I, 5000, 10), 0.0);
  // the design point is stable with the simulated hand's damping, and needs D >= ~3.8 N s/m
  EXPECT_LT(maxRealRoot(c.k_f, c.k_df, K_I, K_d, 10), 0.0);
  const double D_min = c.k_f * K_d * K_d / (4 * (K_I + c.k_df) * (K_I + c.k_df) * c.k_df);
  EXPECT_NEAR(D_min, 3.8, 0.05);
  for (double x = 1.0; x <= 100.0; x *= 1.05) {
    const double K = x * K_d, k = c.k_f * forceGainScale(p, K);
    for (double D : {D_min * 1.01, 10.0, 50.0}) EXPECT_LT(maxRealRoot(k, c.k_df, K_I, K, D), 0.0) << K << " " << D;
    // without any hand damping, for K > k_f K_d^2 / G0 (2.1 K_d)
    if (x > c.k_f * K_d / ((K_I + c.k_df) * c.k_df) * 1.01) EXPECT_LT(maxRealRoot(k, c.k_df, K_I, K, 0.0), 0.0) << K;
    // an estimate 30 % low (the closed-loop fit runs low, docs/method.md#stiffness) is still
    // stable with the simulated hand's damping
    EXPECT_LT(maxRealRoot(c.k_f * forceGainScale(p, 0.7 * K), c.k_df, K_I, K, 10.0), 0.0) << K;
  }
  // and the margin is finite: 50 % low is unstable for some hands
  bool unstable_somewhere = false;
  for (double x = 1.0; x <= 10.0; x *= 1.05)
    unstable_somewhere |= maxRealRoot(c.k_f * forceGainScale(p, 0.5 * x * K_d), c.k_df, K_I, x * K_d, 10.0) > 0.0;
  EXPECT_TRUE(unstable_somewhere);
}
