// Supervisor stage: every transition, dwell times, and no chattering with a noisy force.
#include "hfvc/supervisor/supervisor.hpp"

#include "hfvc/common/validation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

using namespace hfvc;

namespace {

SupervisorInput input(double force, bool can_engage = true) {
  SupervisorInput in;
  in.force = force;
  in.F_d = 15.0;
  // everything engagement needs besides the force, or (can_engage = false) no located contact
  in.engage = {true, can_engage, 3, 0.2, true};
  in.contact_speed = 0.1;
  in.joint_speed = 0.1;
  return in;
}

struct SupervisorTest : ::testing::Test {
  Supervisor sup{SupervisorParams{}, 1e-3};  // defaults: 5 N, 3 ms, 0.5 * F_d; 1 kHz
  SupervisorState s;
  int run(const SupervisorInput& in, int cycles) {
    for (int k = 0; k < cycles; ++k) sup.step(s, in);
    return static_cast<int>(s.transitions);
  }
};

TEST_F(SupervisorTest, EngagesAfterTheDwellAboveTheThreshold) {
  run(input(4.9), 100);
  EXPECT_EQ(s.mode, Mode::kIdle);
  sup.step(s, input(5.1));
  sup.step(s, input(5.1));
  EXPECT_EQ(s.mode, Mode::kIdle);  // 2 ms < 3 ms dwell
  sup.step(s, input(5.1));
  EXPECT_EQ(s.mode, Mode::kEngaged);
  EXPECT_TRUE(s.entered);
}

TEST_F(SupervisorTest, ContactSpeedAboveTheCapStopsAtOnceAndSaysWhy) {
  run(input(15.0), 100);
  ASSERT_EQ(s.mode, Mode::kEngaged);
  SupervisorInput in = input(15.0);
  in.contact_speed = 0.25;  // at the cap: allowed
  run(in, 10);
  EXPECT_EQ(s.mode, Mode::kEngaged);
  in.contact_speed = 0.2501;
  sup.step(s, in);
  EXPECT_EQ(s.mode, Mode::kStopping);
  EXPECT_EQ(s.stop_reason, StopReason::kOverSpeed);
  EXPECT_STREQ(toString(s.stop_reason), "over_speed");
}

TEST_F(SupervisorTest, EstimatedForceAboveTheSafetyThresholdStopsAtOnce) {
  run(input(15.0), 100);
  ASSERT_EQ(s.mode, Mode::kEngaged);
  run(input(80.0), 10);
  EXPECT_EQ(s.mode, Mode::kEngaged);
  sup.step(s, input(80.01));
  EXPECT_EQ(s.mode, Mode::kStopping);
  EXPECT_EQ(s.stop_reason, StopReason::kOverForce);
}

// Never into engagement above max_force: it would stop at once (over_force) after pushing for a
// cycle. Found in the camera-free robustness sweep (sample 729): a stiff hand pushed an idle,
// ill-conditioned arm to 93 N and the arm engaged when sigma_min rose, at F_hat = 125 N.
TEST_F(SupervisorTest, AForceAboveTheSafetyThresholdNeverEngages) {
  run(input(80.01), 200);
  EXPECT_EQ(s.mode, Mode::kIdle);
  EXPECT_EQ(s.transitions, 0);
  sup.step(s, input(80.0));
  sup.step(s, input(80.0));
  sup.step(s, input(90.0));  // the dwell restarts
  sup.step(s, input(80.0));
  sup.step(s, input(80.0));
  EXPECT_EQ(s.mode, Mode::kIdle);
  sup.step(s, input(80.0));
  EXPECT_EQ(s.mode, Mode::kEngaged);
}

// Joint limits while engaged: position margin (default 0.05 rad) and speed share (0.8).
TEST_F(SupervisorTest, AJointNearItsLimitOrTooFastStopsAtOnce) {
  for (int which = 0; which < 2; ++which) {
    sup.reset(s);
    run(input(15.0), 100);
    ASSERT_EQ(s.mode, Mode::kEngaged);
    SupervisorInput in = input(15.0);
    if (which == 0) in.joint_margin = 0.0501; else in.joint_speed_ratio = 0.8;
    sup.step(s, in);
    EXPECT_EQ(s.mode, Mode::kEngaged) << "at the bound it keeps going";
    if (which == 0) in.joint_margin = 0.0499; else in.joint_speed_ratio = 0.8001;
    sup.step(s, in);
    EXPECT_EQ(s.mode, Mode::kStopping);
    EXPECT_EQ(s.stop_reason, StopReason::kJointLimit);
    EXPECT_STREQ(toString(s.stop_reason), "joint_limit");
  }
}

TEST_F(SupervisorTest, ACameraFixOlderThanTheTimeoutStopsAtOnce) {
  run(input(15.0), 100);
  SupervisorInput in = input(15.0);
  in.contact_age = 2.0;
  sup.step(s, in);
  EXPECT_EQ(s.mode, Mode::kEngaged);
  in.contact_age = 2.001;
  sup.step(s, in);
  EXPECT_EQ(s.mode, Mode::kStopping);
  EXPECT_EQ(s.stop_reason, StopReason::kCameraTimeout);
}

TEST_F(SupervisorTest, AReleaseIsRecordedAsTheStopReason) {
  run(input(15.0), 100);
  run(input(2.0), 10);
  EXPECT_EQ(s.mode, Mode::kStopping);
  EXPECT_EQ(s.stop_reason, StopReason::kReleased);
}

TEST_F(SupervisorTest, DoesNotEngageWhenTheEstimateIsNotUsable) {
  run(input(12.0, /*can_engage=*/false), 100);
  EXPECT_EQ(s.mode, Mode::kIdle);
}

TEST_F(SupervisorTest, ReleaseIsArmedOnlyOnceTheForceReachedTheReleaseLevel) {
  run(input(6.0), 5);
  ASSERT_EQ(s.mode, Mode::kEngaged);
  run(input(6.0), 100);  // below 7.5 N but never armed: keep going (force still building up)
  EXPECT_EQ(s.mode, Mode::kEngaged);
  EXPECT_FALSE(s.release_armed);
  run(input(15.0), 49);  // arm_time = 50 ms above 8 N
  EXPECT_FALSE(s.release_armed);
  run(input(15.0), 1);
  EXPECT_TRUE(s.release_armed);
  run(input(7.0), 2);
  EXPECT_EQ(s.mode, Mode::kEngaged);
  run(input(7.0), 1);
  EXPECT_EQ(s.mode, Mode::kStopping);
}

// The law finds it cannot run after the cycle's step: stop() enters kStopping at once and does
// not advance time (the supervisor is stepped once per cycle); outside kEngaged it does nothing.
TEST_F(SupervisorTest, StopsWhenTheLawFailsWithoutASecondStep) {
  run(input(6.0), 5);
  ASSERT_EQ(s.mode, Mode::kEngaged);
  sup.step(s, input(15.0));
  const long before = s.transitions;
  sup.stop(s, StopReason::kLawUnusable);
  EXPECT_EQ(s.mode, Mode::kStopping);
  EXPECT_EQ(s.stop_reason, StopReason::kLawUnusable);
  EXPECT_TRUE(s.entered);
  EXPECT_EQ(s.transitions, before + 1);
  EXPECT_EQ(s.in_mode, 0.0);  // no time passed
  sup.stop(s, StopReason::kOverForce);  // not engaged: nothing
  EXPECT_EQ(s.stop_reason, StopReason::kLawUnusable);
  EXPECT_EQ(s.transitions, before + 1);
}

// Every engage condition is checked in one place, in this order, and reported.
TEST_F(SupervisorTest, EngageConditionsAreReportedInOrder) {
  SupervisorInput in = input(12.0);
  EXPECT_EQ(sup.engageBlocker(in), EngageBlocker::kNone);
  in.joint_margin = 0.01;
  EXPECT_EQ(sup.engageBlocker(in), EngageBlocker::kNearJointLimit);
  in.engage.frame_ok = false;
  EXPECT_EQ(sup.engageBlocker(in), EngageBlocker::kNoFrame);
  in.engage.sigma_min = 0.01;  // below min_engage_sigma = 0.05 m
  EXPECT_EQ(sup.engageBlocker(in), EngageBlocker::kIllConditioned);
  in.engage.sigma_min = 0.2;
  in.engage.rank = 2;
  EXPECT_EQ(sup.engageBlocker(in), EngageBlocker::kIllConditioned);
  in.contact_age = 2.5;  // beyond camera_timeout = 2 s
  EXPECT_EQ(sup.engageBlocker(in), EngageBlocker::kContactStale);
  in.engage.contact_available = false;
  EXPECT_EQ(sup.engageBlocker(in), EngageBlocker::kNoContact);
  in.engage.observer_ready = false;
  EXPECT_EQ(sup.engageBlocker(in), EngageBlocker::kObserverNotReady);
  // a blocked input never engages, whatever the force, and step() reports the blocker
  run(in, 100);
  EXPECT_EQ(s.mode, Mode::kIdle);
  EXPECT_EQ(s.engage_blocker, EngageBlocker::kObserverNotReady);
}

TEST_F(SupervisorTest, HoldsOnceAtRestThenRearmsAfterTheHandIsGone) {
  run(input(6.0), 5);
  run(input(15.0), 60);
  run(input(1.0), 5);
  ASSERT_EQ(s.mode, Mode::kStopping);
  run(input(1.0), 100);  // still moving, within max_brake_time
  EXPECT_EQ(s.mode, Mode::kStopping);
  SupervisorInput rest = input(1.0);
  rest.contact_speed = 0.001;
  rest.joint_speed = 0.001;
  run(rest, 49);  // rest_time = 50 ms = 50 cycles
  EXPECT_EQ(s.mode, Mode::kStopping);
  run(rest, 1);
  EXPECT_EQ(s.mode, Mode::kHold);
  run(rest, 499);  // rearm_time = 0.5 s = 500 cycles below engage_force
  EXPECT_EQ(s.mode, Mode::kHold);
  run(rest, 1);
  EXPECT_EQ(s.mode, Mode::kIdle);
}

// Pure damping cannot stop a steady drift: braking hands over to the posture hold after
// max_brake_time (0.3 s) even when the arm is not yet at rest.
TEST_F(SupervisorTest, BrakingEndsAfterMaxBrakeTime) {
  run(input(6.0), 5);
  run(input(15.0), 60);
  run(input(1.0), 3);
  ASSERT_EQ(s.mode, Mode::kStopping);
  run(input(1.0), 298);  // moving at 0.1 m/s the whole time
  EXPECT_EQ(s.mode, Mode::kStopping);
  run(input(1.0), 2);
  EXPECT_EQ(s.mode, Mode::kHold);
}

TEST_F(SupervisorTest, FaultIsLatched) {
  sup.fault(s, StopReason::kNonFinite);
  EXPECT_EQ(s.mode, Mode::kFault);
  run(input(10.0), 100);
  EXPECT_EQ(s.mode, Mode::kFault);
  sup.reset(s);
  EXPECT_EQ(s.mode, Mode::kIdle);
}

// A force estimate hovering around each threshold with +-0.5 N of noise gives exactly one
// transition per threshold.
TEST_F(SupervisorTest, NoisyForceHoveringAtEachThresholdGivesOneTransition) {
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 0.5);
  int changes = 0;
  Mode last = s.mode;
  auto feed = [&](double mean, int cycles) {
    for (int k = 0; k < cycles; ++k) {
      sup.step(s, input(mean + noise(rng)));
      if (s.mode != last) ++changes;
      last = s.mode;
    }
  };
  feed(5.0, 2000);  // hovering at the engage threshold
  EXPECT_EQ(s.mode, Mode::kEngaged);
  EXPECT_EQ(changes, 1);
  feed(15.0, 500);
  feed(7.5, 250);  // hovering at the release threshold (within max_brake_time)
  EXPECT_EQ(s.mode, Mode::kStopping);
  EXPECT_EQ(changes, 2);
  feed(7.5, 2000);  // then the timed handover to hold, and no re-engagement
  EXPECT_EQ(s.mode, Mode::kHold);
  EXPECT_EQ(changes, 3);
}

// The force answer (docs/safety.md#no-answer): travelling answer_travel into the person with no
// rise of |F_hat| stops; a hand that pushes back (K >= answer_stiffness) never does.
TEST_F(SupervisorTest, TravelIntoThePersonWithNoForceAnswerStops) {
  run(input(15.0), 100);
  ASSERT_EQ(s.mode, Mode::kEngaged);
  SupervisorInput in = input(15.0);
  in.penetration_rate = 0.03;  // 3 cm/s into the person, |F_hat| flat (a friction bias, no hand)
  in.slide_speed = 0.0;
  const int cycles = run(in, 999);  // 29.97 mm < 30 mm
  EXPECT_EQ(s.mode, Mode::kEngaged) << cycles;
  run(in, 2);
  EXPECT_EQ(s.mode, Mode::kStopping);
  EXPECT_EQ(s.stop_reason, StopReason::kNoAnswer);
  EXPECT_STREQ(toString(s.stop_reason), "no_answer");
}

TEST_F(SupervisorTest, AHandThatPushesBackIsAnAnswer) {
  run(input(15.0), 100);
  ASSERT_EQ(s.mode, Mode::kEngaged);
  // a 150 N/m hand (the softest answer counts from 100 N/m): 5 cm deeper, 7.5 N harder
  SupervisorInput in = input(15.0);
  in.penetration_rate = 0.02;
  for (int k = 1; k <= 2500; ++k) {
    in.force = 15.0 + 150.0 * 0.02 * k * 1e-3;
    sup.step(s, in);
  }
  EXPECT_EQ(s.mode, Mode::kEngaged);
  EXPECT_NEAR(s.travel, 0.05, 1e-9);
}

TEST_F(SupervisorTest, BackingOutMovesTheAnchorAndSlidingIsAllowedItsTilt) {
  run(input(15.0), 100);
  SupervisorInput in = input(15.0);
  in.penetration_rate = -0.05;  // backing out for 1 s: the anchor follows, travel stays 0
  run(in, 1000);
  EXPECT_EQ(s.travel, 0.0);
  // sliding at 0.1 m/s with 9 mm/s along -w: within the 0.1 tilt allowance, no travel
  in.penetration_rate = 0.009;
  in.slide_speed = 0.1;
  run(in, 5000);
  EXPECT_EQ(s.mode, Mode::kEngaged);
  EXPECT_EQ(s.travel, 0.0);
  // 0 turns the check off
  SupervisorParams off;
  off.answer_travel = 0.0;
  Supervisor sup_off(off, 1e-3);
  SupervisorState so;
  for (int k = 0; k < 100; ++k) sup_off.step(so, input(15.0));
  in.penetration_rate = 0.1;
  in.slide_speed = 0.0;
  for (int k = 0; k < 2000; ++k) sup_off.step(so, in);
  EXPECT_EQ(so.mode, Mode::kEngaged);
}

TEST(SupervisorParams, RejectsBadThresholds) {
  SupervisorParams p;
  p.engage_force = -1;
  EXPECT_THROW(Supervisor(p, 1e-3), std::invalid_argument);
  p = {};
  p.release_ratio = 1.0;
  EXPECT_THROW(Supervisor(p, 1e-3), std::invalid_argument);
  p = {};
  p.max_force = 4.0;  // not above engage_force
  EXPECT_THROW(Supervisor(p, 1e-3), std::invalid_argument);
  EXPECT_THROW(Supervisor({}, 0.0), std::invalid_argument);  // the period
  EXPECT_THROW(Supervisor({}, 0.5), std::invalid_argument);
}

}  // namespace

// A camera-free fix far from the contact in use (docs/safety.md#contact-jump): one hand slides,
// it does not jump; a second hand, or a push now explained elsewhere, stops the arm. Below the
// threshold, or when off, it never does; not engaged, it does not matter.
TEST_F(SupervisorTest, AFixFarFromTheContactInUseStopsTheEngagedArm) {
  SupervisorInput in = input(15.0);
  in.contact_jump = 0.2;  // idle, before engagement: nothing to jump from
  for (int k = 0; k < 2; ++k) sup.step(s, in);
  EXPECT_EQ(s.mode, Mode::kIdle);
  in.contact_jump = 0.0;
  run(in, 100);
  ASSERT_EQ(s.mode, Mode::kEngaged);
  in.contact_jump = 0.0599;
  run(in, 100);
  EXPECT_EQ(s.mode, Mode::kEngaged);
  in.contact_jump = 0.06;
  sup.step(s, in);
  EXPECT_EQ(s.mode, Mode::kStopping);
  EXPECT_EQ(s.stop_reason, StopReason::kContactJump);
  EXPECT_STREQ(toString(s.stop_reason), "contact_jump");

  SupervisorParams off;
  off.max_contact_jump = 0.0;
  Supervisor never(off, 1e-3);
  SupervisorState t;
  in.contact_jump = 1.0;
  for (int k = 0; k < 200; ++k) never.step(t, in);
  EXPECT_EQ(t.mode, Mode::kEngaged);
}

// The misfit stop (docs/safety.md#misfit): s follows the share of cycles whose fit exceeds
// max_misfit with time constant misfit_window, from 0 at engagement, and stops at s > 1/2 within
// misfit_horizon of engagement. So a fit above throughout stops after tau ln 2 (173 cycles at the
// defaults: 1 - (1 - 0.004)^n > 1/2 first at n = 173), a fit above on 40 % of the cycles never
// does (s settles at 0.4, its ripple 0.004), 60 % does; not before engagement, not after the
// horizon, not with no fit (misfit < 0 or NaN), not when off.
TEST_F(SupervisorTest, AFitAboveMaxMisfitForMostOfTheWindowStopsEarlyInTheTouch) {
  const SupervisorParams p;
  ASSERT_DOUBLE_EQ(p.max_misfit, 0.07);
  ASSERT_DOUBLE_EQ(p.misfit_window, 0.25);
  const int expected = static_cast<int>(std::ceil(std::log(0.5) / std::log(1.0 - 1e-3 / p.misfit_window)));
  ASSERT_EQ(expected, 173);
  SupervisorInput in = input(15.0);
  in.misfit = 1.0;  // idle: not counted
  for (int k = 0; k < 100 && s.mode == Mode::kIdle; ++k) sup.step(s, in);
  ASSERT_EQ(s.mode, Mode::kEngaged);  // (after the 3 ms dwell)
  int cycles = 0;
  while (s.mode == Mode::kEngaged && cycles < 1000) {
    sup.step(s, in);
    ++cycles;
  }
  EXPECT_EQ(cycles, expected);
  EXPECT_EQ(s.stop_reason, StopReason::kMisfit);
  EXPECT_STREQ(toString(s.stop_reason), "misfit");

  // the share of cycles above: 40 % never stops within the horizon, 60 % does
  auto share_run = [&](int above_of_5, double horizon) {
    SupervisorParams q;
    q.misfit_horizon = horizon;
    Supervisor sv(q, 1e-3);
    SupervisorState t;
    SupervisorInput x = input(15.0);
    x.misfit = 0.0;
    for (int k = 0; k < 10; ++k) sv.step(t, x);
    EXPECT_EQ(t.mode, Mode::kEngaged);
    for (int k = 0; k < 3000 && t.mode == Mode::kEngaged; ++k) {
      x.misfit = k % 5 < above_of_5 ? 0.0701 : 0.07;  // above, or at the threshold (not above)
      sv.step(t, x);
    }
    return t;
  };
  SupervisorState t = share_run(2, 10.0);
  EXPECT_EQ(t.mode, Mode::kEngaged);
  EXPECT_NEAR(t.misfit_share, 0.4, 0.01);
  t = share_run(3, 10.0);
  EXPECT_EQ(t.mode, Mode::kStopping);
  EXPECT_EQ(t.stop_reason, StopReason::kMisfit);
  {  // a fit that rises 0.1 s before the horizon ends: s reaches 1 - 0.996^100 = 0.33 by then, and
     // no more counts after it
    SupervisorParams q;
    q.misfit_horizon = 0.2;
    Supervisor sv(q, 1e-3);
    SupervisorState u;
    SupervisorInput x = input(15.0);
    for (int k = 0; k < 3000; ++k) {
      x.misfit = k < 103 ? 0.0 : 1.0;  // engaged at k = 2 (the 3 ms dwell): above from 0.1 s on
      sv.step(u, x);
    }
    EXPECT_EQ(u.mode, Mode::kEngaged);
    EXPECT_NEAR(u.misfit_share, 1.0 - std::pow(1.0 - 0.004, 100), 0.01);
  }

  // no fit (no localizer, or not finite), or the test off: never
  for (double none : {-1.0, std::nan("")}) {
    SupervisorState u;
    SupervisorInput x = input(15.0);
    x.misfit = none;
    for (int k = 0; k < 600; ++k) sup.step(u, x);
    EXPECT_EQ(u.mode, Mode::kEngaged) << none;
  }
  SupervisorParams off;
  off.max_misfit = 0.0;
  Supervisor never(off, 1e-3);
  SupervisorState u;
  for (int k = 0; k < 600; ++k) never.step(u, in);
  EXPECT_EQ(u.mode, Mode::kEngaged);
}

// s restarts at each engagement, and the horizon counts from it: after a misfit stop, the hold
// and the person letting go, a touch that begins 2 s later stops after the same 173 cycles; and
// a window or horizon with which the test could not work as documented is refused.
TEST_F(SupervisorTest, TheMisfitTestRestartsAtEachEngagementAndRefusesParametersThatBreakIt) {
  auto engaged_cycles_to_stop = [&](SupervisorState& st) {
    SupervisorInput in = input(15.0);
    in.misfit = 1.0;
    for (int k = 0; k < 100 && st.mode != Mode::kEngaged; ++k) sup.step(st, in);
    EXPECT_EQ(st.mode, Mode::kEngaged);
    int cycles = 0;
    while (st.mode == Mode::kEngaged && cycles < 1000) {
      sup.step(st, in);
      ++cycles;
    }
    return cycles;
  };
  EXPECT_EQ(engaged_cycles_to_stop(s), 173);
  SupervisorInput rest = input(0.0);
  rest.contact_speed = rest.joint_speed = 0.0;
  run(rest, 2000);  // at rest: stopping -> hold; let go: hold -> idle
  ASSERT_EQ(s.mode, Mode::kIdle);
  EXPECT_EQ(engaged_cycles_to_stop(s), 173);

  SupervisorParams p;
  p.misfit_window = 1.5e-3;  // < 2 periods: a single cycle would stop the arm
  EXPECT_THROW(Supervisor(p, 1e-3), ConfigError);
  p.misfit_window = 2e-3;
  EXPECT_NO_THROW(Supervisor(p, 1e-3));
  p = {};
  p.misfit_horizon = 0.17;  // < 0.25 ln 2 = 0.173 s: it could never stop
  try {
    p.validate();
    ADD_FAILURE() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("supervisor.misfit_horizon: must exceed supervisor.misfit_window * ln 2"),
              std::string::npos) << e.what();
  }
  p.max_misfit = 0.0;  // off: any horizon, any window
  EXPECT_NO_THROW(p.validate());
  p.misfit_window = 1e-4;
  EXPECT_NO_THROW(Supervisor(p, 1e-3));
  // in whole cycles: a 2 ms window at 1 kHz stops after 2 cycles (s = 0.5, then 0.75), so a
  // horizon of 1.5 ms passes the continuous rule (> 2 ms ln 2 = 1.39 ms) and is refused here
  p = {};
  p.misfit_window = 2e-3;
  p.misfit_horizon = 1.5e-3;
  EXPECT_NO_THROW(p.validate());
  EXPECT_THROW(Supervisor(p, 1e-3), ConfigError);
  p.misfit_horizon = 2e-3;
  EXPECT_NO_THROW(Supervisor(p, 1e-3));
}

// The period rules are checked where the period is known: by the constructor, and by the scenario
// loader under the YAML keys (so `hfvc validate` refuses what `hfvc run` would).
TEST(SupervisorParams, ThePeriodRulesNameTheKeyTheCallerGives) {
  SupervisorParams p;
  p.misfit_window = 1.5e-3;
  try {
    Supervisor::checkPeriod(p, 1e-3, "controller.supervisor.");
    ADD_FAILURE() << "accepted";
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "controller.supervisor.misfit_window: must be at least 2 control periods, 0.002 s (got 0.0015)");
  }
  p.misfit_window = 0.25;
  EXPECT_NO_THROW(Supervisor::checkPeriod(p, 0.1, "x."));  // the default at the longest period: 2 cycles, 0.2 s
}
