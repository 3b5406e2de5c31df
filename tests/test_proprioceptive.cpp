// Localization without a camera: the link, the point and the force from the residual alone,
// checked against known truth (exact and noisy synthetic residuals r = J_c^T F), its refusals
// (links it cannot localize, two contacts), and the Pipeline without a camera. Its allocation-
// free update is checked in tests/test_realtime.cpp (RealTimeProprioceptive).
#include "hfvc/localization/proprioceptive_localizer.hpp"
#include "hfvc/sim/contact_sampler.hpp"
#include "support/ideal_plant.hpp"
#include "support/rig.hpp"

#include <Eigen/SVD>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <iostream>
#include <limits>
#include <random>

using namespace hfvc;


namespace {

struct Localize : ::testing::Test {
  RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData data{model};
  std::mt19937 rng{11};

  Eigen::VectorXd randomQ() {
    std::uniform_real_distribution<double> u(-0.85, 0.85);
    Eigen::VectorXd q(7);
    for (int i = 0; i < 7; ++i) q[i] = u(rng) * model.positionUpper()[i];
    return q;
  }
  /// r = J_c^T F at the sample's point (computeDynamics at q already done)
  Eigen::VectorXd torque(const sim::ContactSample& c) {
    computeContactKinematics(model, data, c.contact);
    return data.J_c.transpose() * c.force;
  }
  /// `updates` updates with the same r; the last fix
  ProprioceptiveFix locate(ProprioceptiveLocalizer& loc, const Eigen::VectorXd& r, int updates = 5) {
    ProprioceptiveLocalizerState st;
    ProprioceptiveFix fix;
    for (int i = 0; i < updates; ++i) fix = loc.update(data, r, st);
    return fix;
  }
  /// A random pose and a random touchable contact on link k (false if the pose has none).
  bool randomContact(int k, sim::ContactSample& c) {
    computeDynamics(model, data, randomQ(), Eigen::VectorXd::Zero(7));
    return sim::sampleContact(model, data, k, {}, rng, c);
  }
  /// A random pose and two pushes of 15 N on random links 5-7, at least 10 cm apart (false if
  /// this draw has none).
  bool randomPushPair(sim::ContactSample& a, sim::ContactSample& b) {
    std::uniform_int_distribution<int> link(5, 7);
    if (!randomContact(link(rng), a) || !sim::sampleContact(model, data, link(rng), {}, rng, b)) return false;
    if ((a.point - b.point).norm() < 0.1) return false;
    a.force *= 15.0 / a.force.norm();
    b.force *= 15.0 / b.force.norm();
    return true;
  }
  /// A push that stays where it is while the arm moves: 15 N along a sampled push on link k,
  /// fixed in the link's frame, while the posture goes linearly from a random q0 to q0 +
  /// U(-0.5, 0.5) rad per joint (within 85 % of the limits) in 200 updates.
  struct MovingPush {
    int k = 0;
    Eigen::VectorXd q0, q1;
    sim::ContactSample c;
    Eigen::Vector3d F_link;
  };
  bool randomMovingPush(int k, MovingPush& m) {
    m.k = k;
    m.q0 = randomQ();
    computeDynamics(model, data, m.q0, Eigen::VectorXd::Zero(7));
    if (!sim::sampleContact(model, data, k, {}, rng, m.c)) return false;
    std::uniform_real_distribution<double> step(-0.5, 0.5);
    m.q1 = m.q0;
    for (int i = 0; i < 7; ++i)
      m.q1[i] = std::clamp(m.q0[i] + step(rng), -0.85 * model.positionUpper()[i], 0.85 * model.positionUpper()[i]);
    m.F_link = data.pin.oMi[static_cast<size_t>(k)].rotation().transpose() * m.c.force.normalized() * 15.0;
    return true;
  }
  /// Update t of 200: the kinematics at that posture, and r there with `noise` per joint;
  /// `truth` is the push's point (world).
  Eigen::VectorXd movingTorque(const MovingPush& m, int t, std::normal_distribution<double>& noise, Eigen::Vector3d& truth) {
    computeDynamics(model, data, m.q0 + (m.q1 - m.q0) * (t / 199.0), Eigen::VectorXd::Zero(7));
    computeContactKinematics(model, data, m.c.contact);
    const auto& oMk = data.pin.oMi[static_cast<size_t>(m.k)];
    Eigen::VectorXd r = data.J_c.transpose() * (oMk.rotation() * m.F_link);
    for (int j = 0; j < 7; ++j) r[j] += noise(rng);
    truth = oMk.act(m.c.contact.p_link);
    return r;
  }
  /// At rest (q; computeDynamics at q done), exact torques r of a link-5 push c (8-30 N) that the
  /// residual alone leaves ambiguous, but with the prior `good` (1.5 cm off c's point) a valid
  /// fix within 5 mm of it, and with the prior w (a contact on link 6 or 7, 15 cm or more away,
  /// where no push explains r) no fix within the 5 cm gate of w. The first such draw.
  struct AmbiguousPush {
    Eigen::VectorXd q, r;
    sim::ContactSample c, w;
    ContactPoint good;
  };
  bool ambiguousLink5Push(AmbiguousPush& a) {
    ProprioceptiveLocalizer loc(model, {});
    constexpr double kGate = 0.05;
    std::uniform_int_distribution<int> other_link(6, 7);
    std::normal_distribution<double> unit(0.0, 1.0);
    for (int tries = 0; tries < 2000; ++tries) {
      a.q = randomQ();
      computeDynamics(model, data, a.q, Eigen::VectorXd::Zero(7));
      if (!sim::sampleContact(model, data, 5, {}, rng, a.c) || a.c.force.norm() < 8.0 ||
          !sim::sampleContact(model, data, other_link(rng), {}, rng, a.w) || (a.w.point - a.c.point).norm() < 0.15)
        continue;
      a.r = torque(a.c);
      const Eigen::Vector3d dir = Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
      a.good = {5, data.pin.oMi[5].actInv(Eigen::Vector3d(a.c.point + 0.015 * dir))};
      ProprioceptiveFix alone, with_good, with_wrong;
      ProprioceptiveLocalizerState s0, s1, s2;
      for (int i = 0; i < 5; ++i) {
        alone = loc.update(data, a.r, s0);
        with_good = loc.update(data, a.r, s1, &a.good, kGate);
        with_wrong = loc.update(data, a.r, s2, &a.w.contact, kGate);
      }
      const Eigen::Vector3d x_wrong = data.pin.oMi[static_cast<size_t>(a.w.contact.link)].act(a.w.contact.p_link);
      // (refused for an alternative, as kAmbiguous was before kUnlocalizable split it: the fit within the tolerance)
      const bool alternative = alone.status == LocalizationStatus::kAmbiguous ||
                               (alone.status == LocalizationStatus::kUnlocalizable &&
                                alone.fit <= loc.params().fit_tolerance + loc.params().fit_ratio * alone.residual_norm);
      if (alternative && with_good.valid() && (with_good.point - a.c.point).norm() < 0.005 &&
          !(with_wrong.valid() && (with_wrong.point - x_wrong).norm() <= kGate))
        return true;
    }
    return false;
  }
};

/// The Pipeline's inputs with the arm at rest at q (the robot's gravity g; tau_msr is the
/// caller's), and `camera` as a valid camera fix.
Measurements atRest(const Eigen::VectorXd& q, const Eigen::VectorXd& g, const ContactPoint& camera) {
  Measurements meas;
  meas.resize(7);
  meas.q = q;
  meas.g_robot = g;
  meas.contact = camera;
  meas.contact_valid = true;
  return meas;
}

ProprioceptiveLocalizerParams tracking() {
  ProprioceptiveLocalizerParams p;
  p.tracking = true;
  return p;
}

double percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(p * (v.size() - 1))];
}

// Exact torques: the fix is the true point and force, to the refinement's tolerance.
TEST_F(Localize, ExactResidualGivesTheTruePointLinks5To7) {
  ProprioceptiveLocalizer loc(model, {});
  for (int k = 5; k <= 7; ++k) {
    std::vector<double> err;
    int correct = 0, valid = 0, n = 0, status[7] = {0, 0, 0, 0, 0, 0, 0};  // (one per LocalizationStatus)
    while (n < 200) {
      sim::ContactSample c;
      if (!randomContact(k, c)) continue;
      ++n;
      const ProprioceptiveFix fix = locate(loc, torque(c));
      ++status[static_cast<int>(fix.status)];
      if (!fix.valid()) continue;
      ++valid;
      correct += fix.contact.link == k;
      err.push_back((fix.point - c.point).norm());
    }
    ASSERT_GT(valid, 0);
    std::printf("link %d: valid %d/200, correct link %d, median %.2f mm, p95 %.2f mm; no_force %d unexplained %d ambiguous %d "
                "unlocalizable %d\n",
                k, valid, correct, 1e3 * percentile(err, 0.5), 1e3 * percentile(err, 0.95), status[1], status[2], status[3],
                status[6]);
    // exact torques: the true point explains r exactly, so a fix is the truth to the refinement's
    // tolerance (0.5 mm), on the right link; links 6-7 fix >= 90 % (measured 93 and 94 %), link
    // 5 (no spare equation) is refused more often, as ambiguous or, a push on link 4 explaining
    // r as well, unlocalizable: measured 49.5 % valid, 84 % without the link-4 alternative
    // (lower_alternatives; PushOnLink4IsNotTakenForOneOnLinks5To7)
    EXPECT_GE(correct, 0.99 * valid);
    EXPECT_LT(percentile(err, 0.5), 1e-3);
    EXPECT_LT(percentile(err, 0.95), 5e-3);
    EXPECT_GE(valid, (k == 5 ? 0.45 : 0.9) * 200);
  }
}

// The refinement's derivative of the fit residual e(s) = r - J_p^T F(p) along the two surface
// coordinates is analytic (variable projection: F moves with p); here it is checked against a
// five-point central difference of e, on both patches (side, caps) of links 4-7, at random
// postures and residuals (a push elsewhere plus noise, so e and F are not zero). The difference
// errs by ~h^4 |e^(5)| plus rounding, which grows as 1/h and with the force's conditioning (F =
// Q^-1 b); measured worst |analytic - difference| / (1 + |de|) at h = 30 um: 1.5e-5 on the LWR4,
// at link-4 points where J_p's condition number is 1.2-1.4e3 (4.6e-3 at 100 um, truncation;
// 2.5e-5 at 10 um, rounding: the difference's own limit there), 4.8e-7 on the FR3; so the bound
// 1e-4. A term of the derivative left out (the force's own change, dF) fails all comparisons
// (checked: with dF = 0 all 1600 fail, the worst ratio 1.6e3).
// A random posture (every joint within the middle 85 % of its range) and the residual of a random
// push on links 4..n with per-joint noise, for any robot (the Localize fixture's helpers are the
// LWR4's). False if the sampler found no touchable point.
bool noisyPushResidual(const RobotModel& model, RobotData& data, std::mt19937& rng, std::normal_distribution<double>& noise,
                       Eigen::VectorXd& r) {
  const int n = model.n();
  std::uniform_int_distribution<int> link(4, n);
  std::uniform_real_distribution<double> unit(-0.85, 0.85);
  Eigen::VectorXd q(n);
  for (int i = 0; i < n; ++i)
    q[i] = model.positionLower()[i] + 0.5 * (1.0 + unit(rng)) * (model.positionUpper()[i] - model.positionLower()[i]);
  computeDynamics(model, data, q, Eigen::VectorXd::Zero(n));
  sim::ContactSample c;
  if (!sim::sampleContact(model, data, link(rng), {}, rng, c)) return false;
  computeContactKinematics(model, data, c.contact);
  r = data.J_c.transpose() * c.force;
  for (int j = 0; j < n; ++j) r[j] += noise(rng);
  return true;
}

TEST(LocalizeDerivative, TheRefinementsDerivativeMatchesFiniteDifferences) {
  // the LWR4 (cylinders along their link's axes) and the FR3 (several cylinders per link, turned
  // in their link's frame: pose_in_link's rotation is in the derivative too)
  for (const std::string urdf : {test::lwr4Urdf(), std::string(HFVC_SOURCE_DIR) + "/models/fr3.urdf"}) {
    const RobotModel model = RobotModel::fromUrdf(urdf);
    RobotData data(model);
    std::mt19937 rng(11);
    const int n = model.n();
    ProprioceptiveLocalizerParams params;
    params.min_link = 5;
    ProprioceptiveLocalizer loc(model, params);
    std::uniform_int_distribution<size_t> pick(0, loc.grid().size() - 1);
    std::uniform_real_distribution<double> jitter(-0.002, 0.002);
    std::normal_distribution<double> noise(0.0, 0.05);
    constexpr double h = 3e-5;
    Eigen::VectorXd e(n), ep(n), em(n);
    Eigen::MatrixXd de(n, 2), dummy(n, 2);
    int side = 0, caps = 0, turned = 0;
    double worst = 0.0, largest = 0.0;
    for (int trial = 0; trial < 400; ++trial) {
      Eigen::VectorXd r;
      if (!noisyPushResidual(model, data, rng, noise, r)) continue;
      ProprioceptiveLocalizer::SurfacePoint s = loc.grid()[pick(rng)];
      const LinkCylinder& cyl = model.linkGeometry(s.link)[static_cast<size_t>(s.cylinder)];
      s.u += s.patch == 0 ? jitter(rng) / cyl.radius : jitter(rng);
      s.v += jitter(rng);
      // (away from the rims, where the central difference would straddle two patches)
      if (s.patch == 0 ? std::abs(s.v) > 0.5 * cyl.length - 1e-4 : std::hypot(s.u, s.v) > cyl.radius - 1e-4) continue;
      // the force's conditioning there: the singular values of J_p (3 x k: the point's
      // translational Jacobian, joints 1..k)
      Eigen::Vector3d p_link, n_link;
      loc.surface(s, p_link, n_link);
      computeContactKinematics(model, data, ContactPoint{s.link, p_link});
      const Eigen::JacobiSVD<Eigen::MatrixXd> svd(data.J_c.leftCols(s.link));
      const double cond = svd.singularValues()[0] / svd.singularValues()[2];
      ASSERT_TRUE(loc.fitResidual(data, r, s, e, de));
      ASSERT_TRUE(e.allFinite() && de.allFinite());
      const double scale = s.patch == 0 ? cyl.radius : 1.0;  // the side's u is arc length R u
      for (int d = 0; d < 2; ++d) {
        // the five-point central difference (error ~h^4)
        auto at = [&](double step, Eigen::VectorXd& out) {
          ProprioceptiveLocalizer::SurfacePoint sp = s;
          (d == 0 ? sp.u : sp.v) += (d == 0 ? step / scale : step);
          ASSERT_TRUE(loc.fitResidual(data, r, sp, out, dummy));
        };
        Eigen::VectorXd e2p(n), e2m(n);
        at(h, ep);
        at(-h, em);
        at(2 * h, e2p);
        at(-2 * h, e2m);
        const Eigen::VectorXd fd = (8.0 * (ep - em) - (e2p - e2m)) / (12.0 * h);
        const double err = (de.col(d) - fd).cwiseAbs().maxCoeff(), mag = fd.cwiseAbs().maxCoeff();
        worst = std::max(worst, err / (1.0 + mag));
        largest = std::max(largest, mag);
        EXPECT_LE(err, 1e-4 * (1.0 + mag)) << urdf << ": link " << s.link << " patch " << s.patch << " coordinate " << d << " cond " << cond;
      }
      ++(s.patch == 0 ? side : caps);
      turned += !cyl.pose_in_link.linear().isIdentity(1e-9);
    }
    std::printf("%s: %d side and %d cap points (%d on cylinders turned in their link), worst |analytic - central| / "
                "(1 + |de|) %.2e, largest |de| %.1f N m/m\n",
                urdf.substr(urdf.rfind('/') + 1).c_str(), side, caps, turned, worst, largest);
    EXPECT_GE(side, 100);
    EXPECT_GE(caps, 20);
    EXPECT_GT(largest, 1.0);  // (the derivative is not trivially zero)
    if (urdf.find("fr3") != std::string::npos) EXPECT_GE(turned, 50);
    // (and a wrong input is refused, not read)
    ProprioceptiveLocalizer::SurfacePoint bad = loc.grid()[0];
    bad.cylinder = 99;
    EXPECT_FALSE(loc.fitResidual(data, Eigen::VectorXd::Zero(n), bad, e, de));
  }
}

// The grid is scored by a vectorized kernel (compiled for AVX2 and the baseline, the processor's
// chosen at load), the refinement by score(): the kernel must give score()'s results to the bit,
// so that the fixes do not depend on which path scored a point, nor on the processor. Exact
// equality is the property (the kernel does score()'s operations in the same order); the cases
// cover pushes and non-pushes (inf), every link with a grid (link 4 included), both robots.
TEST(LocalizeGrid, TheGridKernelScoresAsTheRefinementDoes) {
  // min_link 1: links 1-3 too, whose normal equations are rank-deficient (regularized by eps)
  for (const auto& [urdf, min_link] : {std::pair{test::lwr4Urdf(), 5}, std::pair{test::lwr4Urdf(), 1},
                                       std::pair{std::string(HFVC_SOURCE_DIR) + "/models/fr3.urdf", 5},
                                       std::pair{std::string(HFVC_SOURCE_DIR) + "/models/fr3.urdf", 1}}) {
    const RobotModel model = RobotModel::fromUrdf(urdf);
    RobotData data(model);
    std::mt19937 rng(12);
    const int n = model.n();
    ProprioceptiveLocalizerParams params;
    params.min_link = min_link;
    ProprioceptiveLocalizer loc(model, params);
    std::normal_distribution<double> noise(0.0, 0.05);
    std::vector<ProprioceptiveLocalizer::PointScore> scalar;
    std::vector<std::vector<ProprioceptiveLocalizer::PointScore>> kernels;
    long compared = 0, pushes = 0, differ = 0;
    size_t sets = 0;
    for (int trial = 0; trial < 200; ++trial) {
      Eigen::VectorXd r;
      if (!noisyPushResidual(model, data, rng, noise, r)) continue;
      ASSERT_TRUE(loc.gridScores(data, r, scalar, kernels));
      ASSERT_EQ(scalar.size(), loc.grid().size());
      ASSERT_GE(kernels.size(), 1u);  // (point by point always; the kernel where the build has it)
      sets = kernels.size();
      for (size_t k = 0; k < kernels.size(); ++k)
        for (size_t i = 0; i < scalar.size(); ++i) {
          const auto &a = kernels[k][i], &b = scalar[i];
          const bool same = a.fit2 == b.fit2 && a.x == b.x && a.n == b.n && a.F == b.F;
          differ += !same;
          if (!same && differ <= 5)
            ADD_FAILURE() << urdf << " min_link " << min_link << ", way " << k << ", grid point " << i << " (link " << loc.grid()[i].link
                          << "): fit2 " << a.fit2 << " vs " << b.fit2 << ", F " << a.F.transpose() << " vs " << b.F.transpose();
          ++compared;
          pushes += b.fit2 < 1e300;
        }
    }
    std::printf("%s, min_link %d: %zu ways (point by point, then each instruction set), %ld grid scores compared (%ld pushes), %ld differ\n",
                urdf.substr(urdf.rfind('/') + 1).c_str(), min_link, sets, compared, pushes, differ);
    EXPECT_EQ(differ, 0);
    EXPECT_GT(pushes, compared / 10);
    EXPECT_GT(compared - pushes, compared / 10);
    EXPECT_FALSE(loc.gridScores(data, Eigen::VectorXd::Constant(n, std::nan("")), scalar, kernels));
  }
}

// Links 1-3 (k < 5 joints for 5 unknowns): a push there leaves joints 4-7 at zero torque, which
// a link-5 push (no spare equation) or a link-6 push through the wrist centre can also give.
// Before links 1-3 were an alternative (|r_4..7| is their fit), 40 of 450 (8.9 %) were taken for
// such a push, with 0.02 N m noise; now the residual is ambiguous and none may be located
// (docs/method.md#proprioceptive-limits).
TEST_F(Localize, PushOnLinks1To3IsNeverLocated) {
  ProprioceptiveLocalizer loc(model, {});
  std::normal_distribution<double> noise(0.0, 0.02);
  int n = 0, located = 0, unlocalizable = 0, other[7] = {0, 0, 0, 0, 0, 0, 0};
  for (int k = 1; k <= 3; ++k)
    for (int i = 0; i < 150;) {
      sim::ContactSample c;
      if (!randomContact(k, c)) continue;
      ++i, ++n;
      Eigen::VectorXd r = torque(c);
      for (int j = 0; j < 7; ++j) r[j] += noise(rng);
      const ProprioceptiveFix fix = locate(loc, r);
      located += fix.valid();
      unlocalizable += fix.status == LocalizationStatus::kUnlocalizable;
      ++other[static_cast<int>(fix.status)];
      if (fix.valid()) ADD_FAILURE() << "link " << k << ": taken for a push on link " << fix.contact.link;
    }
  std::printf("links 1-3: %d of %d taken for a push on links 5-7; refused as unlocalizable %d (no_force %d, unexplained %d, "
              "ambiguous %d, confirming %d)\n",
              located, n, unlocalizable, other[1], other[2], other[3], other[4]);
  EXPECT_EQ(located, 0);
  // reported as what it is (measured 142 and 308 of 450): a push a link below min_link explains,
  // or no push of min_force on the candidate links; never one of theirs, ambiguous or unexplained
  EXPECT_EQ(unlocalizable + other[static_cast<int>(LocalizationStatus::kNoForce)], n);
}

// Link 4 (4 equations for 5 unknowns: a curve of solutions) is not a candidate with min_link 5,
// and a push there leaves r_5..7 = 0, which a push on link 5 (no spare equation) can often explain
// exactly. So link 4 is searched as an alternative only (lower_alternatives, the default): a
// residual that a push on link 4 explains about as well as the fix is ambiguous. 500 pushes
// (sim::sampleContact), 0.02 N m noise, the same residuals for both: without the search 63 were
// located (57 on link 5), with it none. With exact residuals (not asserted here) 93 and 2: the
// search refines the few best link-4 grid points, so it can miss.
TEST_F(Localize, PushOnLink4IsNotTakenForOneOnLinks5To7) {
  ProprioceptiveLocalizerParams assume;
  assume.lower_alternatives = false;
  ProprioceptiveLocalizer loc(model, {}), unsearched(model, assume);
  EXPECT_GT(loc.lowerAlternatives(), 0);
  EXPECT_EQ(unsearched.lowerAlternatives(), 0);
  EXPECT_EQ(loc.candidates(), unsearched.candidates());
  std::normal_distribution<double> noise(0.0, 0.02);
  int n = 0, located[2] = {0, 0}, unlocalizable = 0;
  while (n < 500) {
    sim::ContactSample c;
    if (!randomContact(4, c)) continue;
    ++n;
    Eigen::VectorXd r = torque(c);
    for (int j = 0; j < 7; ++j) r[j] += noise(rng);
    const ProprioceptiveFix fix = locate(loc, r);
    located[0] += fix.valid();
    unlocalizable += fix.status == LocalizationStatus::kUnlocalizable;
    if (fix.valid()) ADD_FAILURE() << "a link-4 push taken for one on link " << fix.contact.link;
    located[1] += locate(unsearched, r).valid();
  }
  std::printf("link 4: %d of %d located (refused as unlocalizable %d), %d without the search of link 4\n", located[0], n,
              unlocalizable, located[1]);
  EXPECT_EQ(located[0], 0);
  EXPECT_GT(located[1], 25);  // the case this guards against is real (measured 63)
}

// Two pushes at once (15 N each, >= 5 cm apart): refused when no single push explains r. The
// rates are physics (2 spare equations at most on a 7-joint arm); the floors are 10 points below
// the rates measured on 2026-12-22 and 10-19 below those of 2026-12-25 (79, 71, 75, 86, 89, 84,
// 88, 59, 41 and 36 %; docs/method.md#proprioceptive-limits).
TEST_F(Localize, TwoContactsAreMostlyRefused) {
  ProprioceptiveLocalizer loc(model, {});
  struct Pair {
    int k1, k2;
    double min_refused;
  };
  const Pair pairs[] = {{5, 7, 0.67}, {6, 7, 0.60}, {5, 6, 0.60}, {4, 7, 0.75}, {3, 7, 0.79}, {4, 6, 0.65}, {3, 6, 0.76},
                        {2, 7, 0.48}, {7, 7, 0.29}, {6, 6, 0.25}};
  for (const Pair& p : pairs) {
    int n = 0, located = 0;
    while (n < 100) {
      sim::ContactSample a, b;
      if (!randomContact(p.k1, a) || !sim::sampleContact(model, data, p.k2, {}, rng, b)) continue;
      if ((a.point - b.point).norm() < 0.05) continue;
      a.force *= 15.0 / a.force.norm();
      b.force *= 15.0 / b.force.norm();
      ++n;
      located += locate(loc, torque(a) + torque(b)).valid();
    }
    std::printf("links %d + %d: %d of %d refused\n", p.k1, p.k2, n - located, n);
    EXPECT_GE(n - located, p.min_refused * n) << "links " << p.k1 << " + " << p.k2;
  }
}

// Tracking (docs/method.md#tracking): a push that stays where it is while the arm moves (MovingPush). The
// posture goes linearly from a random q0 to q0 + U(-0.5, 0.5) rad per joint in 200 updates, the
// push (15 N, fixed in the link's frame) stays at its point, and r has 0.02 N m of noise per
// joint. Without tracking a near-ambiguity that appears on the way refuses the fix (ambiguous);
// with it, the fix is kept, and a track that starts on the true point stays on its link and near
// the point (4 cm, ambiguity_distance: closer points are the same contact to the localizer).
TEST_F(Localize, TrackingKeepsAFixThroughANearAmbiguityThatAppearsLater) {
  ProprioceptiveLocalizer tracker(model, tracking()), single(model, {});
  std::normal_distribution<double> noise(0.0, 0.02);
  int total_valid[2] = {0, 0}, rescued = 0, drifted = 0, drifted_link = 0, tracks = 0, wrong_tracks = 0;
  double max_creep = 0.0;
  for (int k = 5; k <= 7; ++k) {
    int valid[2] = {0, 0}, wrong[2] = {0, 0}, n = 0, updates = 0;
    while (n < 40) {
      MovingPush push;
      if (!randomMovingPush(k, push)) continue;
      ++n;
      ProprioceptiveLocalizerState st[2];
      bool in_track = false, track_wrong = false;  // (st[0].tracking before this update)
      for (int t = 0; t < 200; ++t, ++updates) {
        Eigen::Vector3d truth;
        const Eigen::VectorXd r = movingTorque(push, t, noise, truth);
        bool valid_now[2] = {false, false};
        for (int m = 0; m < 2; ++m) {
          const ProprioceptiveFix& fix = (m == 0 ? tracker : single).update(data, r, st[m]);
          valid_now[m] = fix.valid();
          // wrong: another link, or a distinct point (farther than ambiguity_distance, 4 cm)
          const bool is_wrong = fix.valid() && (fix.contact.link != k || (fix.point - truth).norm() > 0.04);
          if (m == 0) {
            // a track lasts while the state holds it (through its misses, track_updates)
            if (fix.valid() && !in_track) ++tracks, track_wrong = is_wrong, wrong_tracks += is_wrong;
            // a track that started on the true point and left it: for another link, or how far
            if (is_wrong && !track_wrong) {
              ++drifted;
              drifted_link += fix.contact.link != k;
              max_creep = std::max(max_creep, (fix.point - truth).norm());
            }
            in_track = st[0].tracking;
          }
          valid[m] += fix.valid();
          wrong[m] += is_wrong;
        }
        rescued += valid_now[0] && !valid_now[1];
      }
    }
    std::printf("link %d, %d updates: valid %.1f %% tracking, %.1f %% without; wrong (link, or > 4 cm) %d and %d\n", k,
                updates, 100.0 * valid[0] / updates, 100.0 * valid[1] / updates, wrong[0], wrong[1]);
    for (int m = 0; m < 2; ++m) total_valid[m] += valid[m];
  }
  std::printf("updates valid with tracking and not without: %d; tracks %d, %d of them "
              "wrong from the start; fixes of a right track more than 4 cm from the true point: %d (%d on another "
              "link, at most %.1f cm away)\n",
              rescued, tracks, wrong_tracks, drifted, drifted_link, 100.0 * max_creep);
  EXPECT_GT(total_valid[0], total_valid[1]);
  EXPECT_GT(rescued, 0);
  // a right track never moves to another link; it may creep on its link with the noise: measured
  // first (2026-12-20), one link-5 track, 4 fixes at 4.0-5.1 cm (link 5 has no spare equation; its
  // fresh fixes scatter up to 2.7 cm here), and the bound set to that plus 1 cm; with the anchor
  // and the link-4 search (2026-12-22) 4 fixes, at most 5.4 cm: the anchor, a fresh fix, can itself
  // be up to 2.7 cm off, and the track may lie confirm_distance (2 cm) from it.
  EXPECT_EQ(drifted_link, 0);
  EXPECT_LT(max_creep, 0.061);
}

// The track survives track_updates (50) updates without a valid fix: after 50 updates in which a
// disturbance of 1 N m on joint 7 leaves r unexplained, the fix is valid again in the first
// update, at the tracked point; after 51 the track is gone and the fix needs confirm_updates (5)
// updates again, as without tracking. With track_updates = 0 one such update ends it.
TEST_F(Localize, ATrackSurvivesAShortLossAndEndsAfterTrackUpdates) {
  ProprioceptiveLocalizerParams none = tracking();
  none.track_updates = 0;
  ProprioceptiveLocalizer loc(model, tracking()), brief(model, none);
  int n = 0;
  while (n < 20) {
    sim::ContactSample c;
    if (!randomContact(7, c)) continue;
    c.force *= 15.0 / c.force.norm();
    const Eigen::VectorXd r = torque(c);
    Eigen::VectorXd disturbed = r;
    disturbed[6] += 1.0;
    ProprioceptiveLocalizerState probe;
    bool valid = false;
    for (int t = 0; t < 20; ++t) valid = loc.update(data, r, probe).valid();
    if (!valid || loc.update(data, disturbed, probe).status != LocalizationStatus::kUnexplained) continue;
    ++n;
    for (int misses : {1, 50, 51}) {
      for (ProprioceptiveLocalizer* l : {&loc, &brief}) {
        const int allowed = l->params().track_updates;
        ProprioceptiveLocalizerState st;
        for (int t = 0; t < 20; ++t) l->update(data, r, st);
        for (int t = 0; t < misses; ++t) EXPECT_FALSE(l->update(data, disturbed, st).valid());
        const ProprioceptiveFix& back = l->update(data, r, st);
        if (misses <= allowed) {
          EXPECT_TRUE(back.valid() && back.tracked) << "contact " << n << ", " << misses << " misses: " << localizationStatusName(back.status);
          EXPECT_LT((back.point - c.point).norm(), 0.005) << "contact " << n;
        } else {
          EXPECT_EQ(back.status, LocalizationStatus::kConfirming) << "contact " << n << ", " << misses << " misses, track_updates " << allowed;
          for (int t = 1; t < 4; ++t) EXPECT_FALSE(l->update(data, r, st).valid());
          EXPECT_TRUE(l->update(data, r, st).valid()) << "contact " << n;
        }
      }
    }
  }
}

// A state the localizer did not write (a track on link 0, or on a cylinder the link does not
// have) is dropped, never used: no crash, and the push is located as a fresh one.
TEST_F(Localize, AForeignTrackIsDropped) {
  ProprioceptiveLocalizer loc(model, tracking());
  sim::ContactSample c;
  while (!randomContact(7, c)) {}
  const Eigen::VectorXd r = torque(c);
  for (const ProprioceptiveLocalizer::SurfacePoint bad : {ProprioceptiveLocalizer::SurfacePoint{0, 0, 0, 0.0, 0.0},
                                                           ProprioceptiveLocalizer::SurfacePoint{7, 99, 0, 0.0, 0.0},
                                                           ProprioceptiveLocalizer::SurfacePoint{7, 0, 5, 0.0, 0.0},
                                                           ProprioceptiveLocalizer::SurfacePoint{7, 0, 0, NAN, 0.0}}) {
    ProprioceptiveLocalizerState st;
    st.tracking = true;
    st.track = bad;
    const ProprioceptiveFix fix = loc.update(data, r, st);
    EXPECT_FALSE(fix.tracked);
    EXPECT_NE(fix.status, LocalizationStatus::kValid);  // a fresh fix must be confirmed first
    EXPECT_EQ(fix.status == LocalizationStatus::kConfirming, locate(loc, r, 1).status == LocalizationStatus::kConfirming);
  }
}

// A track is never carried to a new touch: when the push at A lifts off (15 N to 0 in 50 updates,
// with 0.02 N m of noise) and a push at B (>= 10 cm away, links 5-7) ramps on, the track ends below
// min_force: the fix is never at A after the lift-off, and at the end it is at B whenever the
// localizer without tracking has a fix.
TEST_F(Localize, ATrackEndsWhenThePushLiftsOff) {
  ProprioceptiveLocalizer tracker(model, tracking()), single(model, {});
  std::normal_distribution<double> noise(0.0, 0.02);
  int n = 0, at_b = 0, at_b_single = 0;
  while (n < 100) {
    sim::ContactSample a, b;
    if (!randomPushPair(a, b)) continue;
    const Eigen::VectorXd ra = torque(a), rb = torque(b);
    ProprioceptiveLocalizerState st[2];
    bool tracked_a = false;
    for (int t = 0; t < 40; ++t) tracked_a = tracker.update(data, ra, st[0]).valid();
    if (!tracked_a) continue;
    ++n;
    ProprioceptiveFix last[2];
    for (int t = 0; t < 120; ++t) {
      Eigen::VectorXd r = t < 50 ? Eigen::VectorXd((1.0 - t / 50.0) * ra) : Eigen::VectorXd(std::min(1.0, (t - 50) / 50.0) * rb);
      for (int j = 0; j < 7; ++j) r[j] += noise(rng);  // (never exactly 0: the end below min_force is tested, not the empty residual)
      for (int m = 0; m < 2; ++m) last[m] = (m == 0 ? tracker : single).update(data, r, st[m]);
      EXPECT_FALSE(t >= 50 && last[0].valid() && (last[0].point - a.point).norm() < 0.04) << "pair " << n << ", update " << t;
    }
    // at the end: valid whenever the localizer without tracking is (it may be valid more often: B,
    // once located on its ramp, is tracked), and then at B
    EXPECT_TRUE(last[0].valid() || !last[1].valid()) << "pair " << n;
    at_b_single += last[1].valid();
    if (last[0].valid()) {
      ++at_b;
      EXPECT_LT((last[0].point - b.point).norm(), 0.04) << "pair " << n;
    }
  }
  std::printf("lift-off, then a push elsewhere: %d of %d located at B with tracking, %d without\n", at_b, n, at_b_single);
}

// Nor is it carried when the push jumps from A to B (>= 10 cm away, links 5-7) without lifting
// off, the worst case for a tracker: A, refined, does not explain B's residual, so in none of the
// 100 updates after the jump is the fix at A, and at the end it is at B or refused, as without
// tracking (a track that the refinement carries off its point is tested as a fresh fix: before
// that rule, 2 of 300 ended valid at a third point, found in review).
TEST_F(Localize, ATrackIsNotKeptWhenThePushJumpsElsewhere) {
  ProprioceptiveLocalizer tracker(model, tracking()), single(model, {});
  int n = 0, at_b[2] = {0, 0}, refused[2] = {0, 0};
  while (n < 300) {
    sim::ContactSample a, b;
    if (!randomPushPair(a, b)) continue;
    const Eigen::VectorXd ra = torque(a), rb = torque(b);
    ProprioceptiveLocalizerState st[2];
    bool tracked_a = false;
    for (int t = 0; t < 40; ++t) {
      tracked_a = tracker.update(data, ra, st[0]).valid();
      single.update(data, ra, st[1]);
    }
    if (!tracked_a) continue;
    ++n;
    ProprioceptiveFix last[2];
    for (int t = 0; t < 100; ++t)
      for (int m = 0; m < 2; ++m) {
        last[m] = (m == 0 ? tracker : single).update(data, rb, st[m]);
        if (m == 0) EXPECT_FALSE(last[0].valid() && (last[0].point - a.point).norm() < 0.04) << "pair " << n << ", update " << t;
      }
    for (int m = 0; m < 2; ++m) {
      at_b[m] += last[m].valid() && (last[m].point - b.point).norm() < 0.04;
      refused[m] += !last[m].valid();
    }
    EXPECT_FALSE(last[0].valid() && (last[0].point - b.point).norm() >= 0.04) << "pair " << n << ": valid elsewhere";
  }
  std::printf("jump without lift-off, %d pairs: at B %d with tracking, %d without; refused %d and %d\n", n, at_b[0],
              at_b[1], refused[0], refused[1]);
  EXPECT_GE(at_b[0], at_b[1] - 0.01 * n);
}

// The track never resolves the links 1-3 alternative: a push that moves from link 7 (tracked) to
// links 1-3 at once (no lift-off: the worst case for a tracker) is never located.
TEST_F(Localize, ATrackIsNeverCarriedOntoAPushOnLinks1To3) {
  ProprioceptiveLocalizer loc(model, tracking());
  std::normal_distribution<double> noise(0.0, 0.02);
  std::uniform_int_distribution<int> upper(1, 3);
  int n = 0, located = 0;
  while (n < 150) {
    sim::ContactSample a, b;
    if (!randomContact(7, a) || !sim::sampleContact(model, data, upper(rng), {}, rng, b)) continue;
    ProprioceptiveLocalizerState st;
    const Eigen::VectorXd ra = torque(a), rb = torque(b);
    bool tracked = false;
    for (int t = 0; t < 40; ++t) tracked = loc.update(data, ra, st).valid();
    if (!tracked) continue;
    ++n;
    for (int t = 0; t < 40; ++t) {
      Eigen::VectorXd r = rb;
      for (int j = 0; j < 7; ++j) r[j] += noise(rng);
      located += loc.update(data, r, st).valid();
    }
  }
  EXPECT_EQ(located, 0);
}

// Nor onto a push on link 4 (searched as an alternative, lower_alternatives): a push that moves
// from links 5-7 (tracked) to link 4 at once, without lift-off.
TEST_F(Localize, ATrackIsNeverCarriedOntoAPushOnLink4) {
  ProprioceptiveLocalizer loc(model, tracking());
  std::normal_distribution<double> noise(0.0, 0.02);
  std::uniform_int_distribution<int> first(5, 7);
  int n = 0, located = 0, near = 0, pushes = 0;
  while (n < 150) {
    sim::ContactSample a, b;
    if (!randomContact(first(rng), a) || !sim::sampleContact(model, data, 4, {}, rng, b)) continue;
    ProprioceptiveLocalizerState st;
    const Eigen::VectorXd ra = torque(a), rb = torque(b);
    bool tracked = false;
    for (int t = 0; t < 40; ++t) tracked = loc.update(data, ra, st).valid();
    if (!tracked) continue;
    ++n;
    bool any = false;
    for (int t = 0; t < 40; ++t) {
      Eigen::VectorXd r = rb;
      for (int j = 0; j < 7; ++j) r[j] += noise(rng);
      const ProprioceptiveFix& fix = loc.update(data, r, st);
      located += fix.valid();
      near += fix.valid() && (fix.point - b.point).norm() <= 0.04;
      any = any || fix.valid();
    }
    pushes += any;
  }
  std::printf("track on links 5-7, then a push on link 4: %d of %d updates located (%d within 4 cm of it), in %d of %d pushes\n",
              located, 40 * n, near, pushes, n);
  EXPECT_EQ(located, 0);
}

// The prior (fused: the camera's fix) on static pushes from sim::sampleContact, r with 0.02 N m
// noise, 5 updates with the same r, 200 contacts per link, each located three times: without a
// prior; with a camera-like prior (the true point moved 1.5 cm in a random direction); with a
// wrong prior (a touchable point on another random link 5-7, at least 15 cm away). A good prior
// resolves the ambiguity the residual alone cannot, and its fixes are as accurate; a wrong one
// may only be used (a valid fix within the gate of it, as the pipeline's gate requires) where a
// push there explains r about as well as the truth.
TEST_F(Localize, ACameraPriorResolvesTheAlternativesItRulesOut) {
  ProprioceptiveLocalizer loc(model, {});
  constexpr double kGate = 0.05;  // localization.fused_gate's default
  std::normal_distribution<double> noise(0.0, 0.02);
  std::uniform_int_distribution<int> other_link(5, 7);
  for (int k = 5; k <= 7; ++k) {
    int n = 0, valid[2] = {0, 0}, wrong_link[2] = {0, 0}, far[2] = {0, 0}, edge_valid = 0, edge_far = 0, used_wrong = 0, from_prior = 0, wrong_tried = 0;
    std::vector<double> err[2];
    while (n < 200) {
      sim::ContactSample c, w;
      if (!randomContact(k, c) || !sim::sampleContact(model, data, other_link(rng), {}, rng, w) ||
          (w.point - c.point).norm() < 0.15)
        continue;
      ++n;
      Eigen::VectorXd r = torque(c);
      for (int j = 0; j < 7; ++j) r[j] += noise(rng);
      Eigen::Vector3d dir(noise(rng), noise(rng), noise(rng));
      const auto& oMk = data.pin.oMi[static_cast<size_t>(k)];
      const Eigen::Vector3d x_good = c.point + 0.015 * dir.normalized();
      const ContactPoint good{k, oMk.actInv(x_good)};
      const ContactPoint edge{k, oMk.actInv(Eigen::Vector3d(c.point + 0.04 * dir.normalized()))};
      const ContactPoint* priors[4] = {nullptr, &good, &w.contact, &edge};
      ProprioceptiveFix fix[4];
      for (int m = 0; m < 4; ++m) {
        ProprioceptiveLocalizerState st;
        for (int i = 0; i < 5; ++i) fix[m] = loc.update(data, r, st, priors[m], kGate);
      }
      for (int m = 0; m < 2; ++m) {
        if (!fix[m].valid()) continue;
        ++valid[m];
        wrong_link[m] += fix[m].contact.link != k;
        far[m] += (fix[m].point - c.point).norm() > 0.04;
        err[m].push_back((fix[m].point - c.point).norm());
      }
      edge_valid += fix[3].valid();
      edge_far += fix[3].valid() && (fix[3].point - c.point).norm() > 0.04;
      from_prior += fix[1].valid() && fix[1].from_prior;
      if (fix[1].valid() && fix[1].from_prior) EXPECT_LE((fix[1].point - x_good).norm(), kGate + 1e-9);
      const Eigen::Vector3d x_wrong = data.pin.oMi[static_cast<size_t>(w.contact.link)].act(w.contact.p_link);
      ++wrong_tried;
      used_wrong += fix[2].valid() && (fix[2].point - x_wrong).norm() <= kGate;
    }
    std::printf("link %d: valid %d without a prior, %d with (%d decided by it); wrong link %d and %d; median %.2f and %.2f mm, "
                "p95 %.2f and %.2f mm; > 4 cm off %d and %d; a wrong prior used in %d of %d\n",
                k, valid[0], valid[1], from_prior, wrong_link[0], wrong_link[1], 1e3 * percentile(err[0], 0.5),
                1e3 * percentile(err[1], 0.5), 1e3 * percentile(err[0], 0.95), 1e3 * percentile(err[1], 0.95), far[0], far[1], used_wrong,
                wrong_tried);
    // measured (links 5/6/7): valid 95/170/189 without a prior, 179/192/196 with it; fixes more
    // than 4 cm (ambiguity_distance) off 5/1/0 both ways; on the wrong link 0/3/2 and 2/4/2;
    // p95 36.1/19.2/9.3 mm with it (38.3/14.6/8.2 without); a wrong prior used 2/2/0 times;
    // a prior 4 cm off (the same direction): valid 173/190/197, > 4 cm off 7/1/0
    EXPECT_GE(valid[1], 0.85 * n);
    EXPECT_GE(valid[1], valid[0]);
    EXPECT_LE(far[1], far[0]);  // the alternatives it resolves were not taken for the truth
    EXPECT_LE(wrong_link[1], 0.025 * valid[1]);
    EXPECT_LT(percentile(err[1], 0.5), 0.01);
    EXPECT_LT(percentile(err[1], 0.95), 0.04);
    EXPECT_LE(used_wrong, 0.02 * n);
    std::printf("  a prior 4 cm off (near the gate's edge): valid %d, > 4 cm off %d\n", edge_valid, edge_far);
    EXPECT_LE(edge_far, far[0] + 0.01 * n);
  }
}

// A push on link 4 with a camera-like prior (the true point moved 1.5 cm, given on link 5, where
// a camera that confuses the two links would put it; or on link 4, below min_link, which is
// ignored): the link-4 search runs within the gate as without a prior, so the prior adds no fix
// far from the push. 1000 pushes, 0.02 N m noise, 5 updates. Measured: located 10 of 1000
// without a prior (8 more than 4 cm away, 7 of them 15-40 cm: PushOnLink4IsNotTakenForOneOnLinks5To7 saw 0 of 500
// at its draws), 10 with the prior on link 4, 16 with it on link 5, of which 7 more than 4 cm
// off but none within the gate of the prior (what fused would use), against 1 without.
TEST_F(Localize, APriorAddsNoFarFixOfAPushOnLink4) {
  ProprioceptiveLocalizer loc(model, {});
  std::normal_distribution<double> noise(0.0, 0.02), unit(0.0, 1.0);
  int n = 0, located[3] = {0, 0, 0}, far[3] = {0, 0, 0}, used_far[3] = {0, 0, 0};
  while (n < 1000) {
    sim::ContactSample c;
    if (!randomContact(4, c)) continue;
    ++n;
    Eigen::VectorXd r = torque(c);
    for (int j = 0; j < 7; ++j) r[j] += noise(rng);
    const Eigen::Vector3d x = c.point + 0.015 * Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
    const ContactPoint priors[2] = {{5, data.pin.oMi[5].actInv(x)}, {4, data.pin.oMi[4].actInv(x)}};
    for (int m = 0; m < 3; ++m) {
      ProprioceptiveLocalizerState st;
      ProprioceptiveFix fix;
      for (int i = 0; i < 5; ++i) fix = loc.update(data, r, st, m < 2 ? &priors[m] : nullptr, 0.05);
      located[m] += fix.valid();
      far[m] += fix.valid() && (fix.point - c.point).norm() > 0.04;
      // what fused would use (within the gate of the camera's point) although far from the push
      used_far[m] += fix.valid() && (fix.point - c.point).norm() > 0.04 && (fix.point - x).norm() <= 0.05;
    }
  }
  std::printf("link 4 with a prior: %d of %d located with it on link 5 (%d > 4 cm off, %d of them in the gate), %d on link 4 "
              "(%d), %d without (%d, %d)\n",
              located[0], n, far[0], used_far[0], located[1], far[1], located[2], far[2], used_far[2]);
  EXPECT_LE(far[0], far[2]);
  EXPECT_LE(used_far[0], used_far[2]);
  EXPECT_EQ(located[1], located[2]);  // a prior below min_link is ignored
  EXPECT_LE(located[2], 0.015 * n);
}

// In the Pipeline, at rest with exact torques: the first link-5 push (8-30 N) of the sampler's
// draws that the residual alone leaves ambiguous. Without a camera the arm never engages on it;
// fused, with the camera's fix 1.5 cm off the true point, it engages there; fused, with the
// camera's fix on another link 15 cm or more away where no push explains r, it never engages.
TEST_F(Localize, FusedEngagesWhereTheCameraResolvesAnAmbiguity) {
  AmbiguousPush a;
  ASSERT_TRUE(ambiguousLink5Push(a));
  const Eigen::VectorXd &q = a.q, &r = a.r;
  const sim::ContactSample &c = a.c, &w = a.w;
  const ContactPoint& good = a.good;
  auto run = [&](ContactSource source, const ContactPoint& camera, double& max_error) {
    PipelineParams p = PipelineParams::defaults(7);
    p.localization.source = source;
    Pipeline pipe(model, p, 1e-3);
    Measurements meas = atRest(q, data.g, camera);
    ControlReference ref;
    int engaged = 0;
    max_error = 0.0;
    for (int k = 0; k < 1500; ++k) {
      meas.tau_msr = data.g - (k < 300 ? Eigen::VectorXd::Zero(7) : r);
      const PipelineOutput& out = pipe.update(meas, ref);
      if (out.mode != Mode::kEngaged) continue;
      ++engaged;
      max_error = std::max(max_error, (out.x_c - c.point).norm());
    }
    return engaged;
  };
  double e_alone = 0.0, e_good = 0.0, e_wrong = 0.0;
  EXPECT_EQ(run(ContactSource::kProprioceptive, good, e_alone), 0);
  EXPECT_GT(run(ContactSource::kFused, good, e_good), 100);
  EXPECT_LT(e_good, 0.01);  // the localizer's point, not the camera's 1.5 cm error
  EXPECT_EQ(run(ContactSource::kFused, w.contact, e_wrong), 0);
}

// A fused Pipeline at rest at q with exact torques: g - tau_ext(k) measured in cycle k, and a
// camera at 30 Hz (a frame every 33 cycles; frame(i, fix) gives frame i's fix, false: nothing
// seen, as until the next frame). What the supervisor did, and the contact point's largest error
// from `truth` (world) while engaged.
struct FusedRun {
  int engaged = 0, first_engaged = -1, first_near = -1, stop_at = -1;  ///< first_near: engaged within 1 cm of truth
  int last_used = -1;  ///< the last cycle whose localizer fix was used (inside the gate)
  StopReason stop = StopReason::kNone;
  ProprioceptiveFix stop_fix;  ///< the localizer's answer in the cycle of the first stop
  double max_error = 0.0;
};
FusedRun runFused(const RobotModel& model, const PipelineParams& p, const Eigen::VectorXd& q, const Eigen::VectorXd& g,
                  int cycles, const std::function<const Eigen::VectorXd&(int)>& tau_ext,
                  const std::function<bool(int, ContactPoint&)>& frame, const Eigen::Vector3d& truth) {
  Pipeline pipe(model, p, 1e-3);
  Measurements meas = atRest(q, g, ContactPoint{});
  meas.contact_valid = false;
  ControlReference ref;
  FusedRun res;
  for (int k = 0; k < cycles; ++k) {
    if (k % 33 == 0) {
      meas.contact_valid = frame(k / 33, meas.contact);
      meas.contact_age = 0.0;
    } else {
      meas.contact_age += 1e-3;
    }
    meas.tau_msr = g - tau_ext(k);
    const PipelineOutput& out = pipe.update(meas, ref);
    if (out.localization_used) res.last_used = k;
    if (out.mode_changed && out.mode == Mode::kStopping && res.stop == StopReason::kNone) {
      res.stop = out.stop_reason;
      res.stop_at = k;
      res.stop_fix = out.localization;
    }
    if (out.mode != Mode::kEngaged) continue;
    if (res.first_engaged < 0) res.first_engaged = k;
    if (res.first_near < 0 && (out.x_c - truth).norm() < 0.01) res.first_near = k;
    ++res.engaged;
    res.max_error = std::max(res.max_error, (out.x_c - truth).norm());
  }
  return res;
}

PipelineParams fusedParams() {
  PipelineParams p = PipelineParams::defaults(7);
  p.localization.source = ContactSource::kFused;
  return p;
}

// The prior is the mean of the touch's camera fixes, not the latest one (docs/method.md#fused).
// The ambiguous link-5 push above, from 0.3 s on; the camera's fixes alternate 8 cm to either side
// of `good` (each 6.5-9.5 cm from the push, outside the 5 cm gate; their mean within 1.5 cm +
// 8 cm / (the fixes so far) of it). With the mean as the prior the arm engages at the push; with
// the latest fix as the prior (contact_fixes 0) the localizer's point at the push (within 5 mm of
// it) is never inside the gate, so the arm never engages there, and at this draw not at all.
TEST_F(Localize, FusedUsesTheMeanOfTheCameraFixesAsItsPrior) {
  AmbiguousPush a;
  ASSERT_TRUE(ambiguousLink5Push(a));
  const Eigen::Vector3d side = Eigen::Vector3d(0.3, -0.5, 0.8).normalized();  // link frame
  auto frame = [&](int i, ContactPoint& fix) {
    fix = {5, a.good.p_link + (i % 2 ? -0.08 : 0.08) * side};
    return true;
  };
  const Eigen::VectorXd none = Eigen::VectorXd::Zero(7);
  auto push = [&](int k) -> const Eigen::VectorXd& { return k < 300 ? none : a.r; };
  const FusedRun mean = runFused(model, fusedParams(), a.q, data.g, 1500, push, frame, a.c.point);
  EXPECT_GT(mean.engaged, 100);
  EXPECT_LT(mean.max_error, 0.01);  // the localizer's point, not the camera's
  PipelineParams latest_p = fusedParams();
  latest_p.contact_fixes = 0;
  const FusedRun latest = runFused(model, latest_p, a.q, data.g, 1500, push, frame, a.c.point);
  std::printf("camera fixes 8 cm to either side: engaged %d cycles with their mean as prior (first at %d ms, max error "
              "%.1f mm), %d with the latest fix\n",
              mean.engaged, mean.first_engaged, 1e3 * mean.max_error, latest.engaged);
  EXPECT_LT(latest.first_near, 0);
  EXPECT_EQ(latest.engaged, 0);
}

// A camera gap longer than contact_gap while not engaged starts a new camera mean. The camera
// first sees a point of link 5's surface 15-20 cm from `good` (no push), then, after a gap of 0.33 s
// (contact_gap 0.2 s), `good`, from its frame at 0.627 s on, when the ambiguous push begins. The
// new mean is `good` from its first fix on, so the arm engages in the same cycle as with a camera
// that saw `good` from the start. Without the gap (the camera saw the far point up to 0.594 s: 19
// fixes) the touch's mean lies d x 19 / (19 + n) from `good` after n fixes of it (d: the far
// point's distance, 15-20 cm); a fix within 1 cm of the push (which is 1.5 cm from `good`) lies
// within the 5 cm gate of that mean only once the mean is within 7.5 cm of `good`, after n >= 19
// fixes (0.63 s): no engagement at the push before then. (That it engages nowhere else before
// then either is measured, not derived.)
TEST_F(Localize, FusedStartsANewCameraMeanAfterAGap) {
  AmbiguousPush a;
  ASSERT_TRUE(ambiguousLink5Push(a));
  // the far point: the surface point of link 5 (of the localizer's grid) nearest to 15 cm from `good`, not nearer
  const ProprioceptiveLocalizer loc(model, {});
  ContactPoint far{5, Eigen::Vector3d::Zero()};
  double d_far = std::numeric_limits<double>::infinity();
  for (const auto& g : loc.grid()) {
    if (g.link != 5) continue;
    Eigen::Vector3d p, n;
    loc.surface(g, p, n);
    const double d = (p - a.good.p_link).norm();
    if (d >= 0.15 && d < d_far) d_far = d, far.p_link = p;
  }
  ASSERT_LT(d_far, 0.2);
  constexpr int kPush = 627;  // frame 19
  // fixes of `good` needed before the mean of the 19 far ones and them lies within 7.5 cm of it
  const int n_min = static_cast<int>(std::ceil(19.0 * d_far / 0.075 - 19.0));
  const Eigen::VectorXd none = Eigen::VectorXd::Zero(7);
  auto push = [&](int k) -> const Eigen::VectorXd& { return k < kPush ? none : a.r; };
  auto run = [&](int far_until, int gap_until) {
    auto frame = [=, &a, &far](int i, ContactPoint& fix) {
      const int k = 33 * i;
      fix = k < far_until ? far : a.good;
      return !(k >= far_until && k < gap_until);
    };
    return runFused(model, fusedParams(), a.q, data.g, 2500, push, frame, a.c.point);
  };
  const FusedRun fresh = run(0, 0), with_gap = run(300, kPush), without_gap = run(kPush, kPush);
  std::printf("engaged %d ms after the push with the camera at it from the start; %d ms after a gap; without one %d ms "
              "(%d ms within 1 cm of it, max error %.1f cm)\n",
              fresh.first_engaged - kPush, with_gap.first_engaged - kPush, without_gap.first_engaged - kPush,
              without_gap.first_near - kPush, 1e2 * without_gap.max_error);
  ASSERT_GE(fresh.first_engaged, kPush);
  EXPECT_EQ(with_gap.first_engaged, fresh.first_engaged);
  EXPECT_LT(with_gap.max_error, 0.01);
  EXPECT_GE(without_gap.first_near, kPush + 33 * (n_min - 1));     // not at the push before then
  EXPECT_GE(without_gap.first_engaged, kPush + 33 * (n_min - 1));  // nor anywhere (measured)
  EXPECT_EQ(without_gap.first_near, without_gap.first_engaged);       // and then at the push
}

// Not engaged, the camera's point counts only while its latest fix is at most camera_timeout (2 s)
// old, the oldest the camera alone could engage on. The camera sees `good` for 0.3 s and then
// nothing; the ambiguous push begins 1.9 s after its last fix (the arm engages within 0.1 s,
// before the prior expires, and engaged it is kept) or 2.1 s after it (the prior has expired, and
// the residual alone never engages on this push).
TEST_F(Localize, FusedIgnoresACameraPointOlderThanCameraTimeout) {
  AmbiguousPush a;
  ASSERT_TRUE(ambiguousLink5Push(a));
  auto frame = [&](int i, ContactPoint& fix) {
    fix = a.good;
    return 33 * i < 300;
  };
  const Eigen::VectorXd none = Eigen::VectorXd::Zero(7);
  const int last_fix = 297;  // the cycle of the camera's last frame
  auto after = [&](int start) {
    auto push = [&, start](int k) -> const Eigen::VectorXd& { return k < start ? none : a.r; };
    return runFused(model, fusedParams(), a.q, data.g, start + 1000, push, frame, a.c.point);
  };
  const FusedRun fresh = after(last_fix + 1900), stale = after(last_fix + 2100);
  EXPECT_LT(fresh.first_engaged, last_fix + 2000);
  EXPECT_GE(fresh.last_used, last_fix + 2500);  // engaged, the expired camera point still gates
  EXPECT_GT(fresh.engaged, 100);
  EXPECT_LT(fresh.max_error, 0.01);
  EXPECT_EQ(stale.engaged, 0);
}

// Fused, engaged on link 7 while the camera sees the push there; then the push jumps to a point
// on link 6 at least 10 cm away (a second hand took over), which the localizer places (a valid fix
// outside the gate, so not used) while the camera still reports link 7. The contact-jump check
// sees such a fix and stops the arm within 0.2 s. (With the check fed only the fixes used, tried
// once on 2026-12-22, the arm stayed engaged on the camera's point to the end of the run.)
TEST(LocalizePipeline, FusedStopsOnAValidFixFarFromTheContactInUse) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData d(model);
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, -0.2, 0.0, 1.8, 0.0, -0.6, 0.0).finished();
  computeDynamics(model, d, q, Eigen::VectorXd::Zero(7));
  auto push = [&](const ContactPoint& c, const Eigen::Vector3d& n_link) {
    computeContactKinematics(model, d, c);
    return Eigen::VectorXd(d.J_c.transpose() * (-15.0 * (d.pin.oMi[static_cast<size_t>(c.link)].rotation() * n_link)));
  };
  const ContactPoint on7{7, Eigen::Vector3d(0.045, 0.0, 0.025)}, on6{6, Eigen::Vector3d(0.0, -0.065, 0.04)};
  const Eigen::VectorXd first = push(on7, Eigen::Vector3d(1, 0, 0)), second = push(on6, Eigen::Vector3d(0, -1, 0));
  const Eigen::Vector3d x7 = d.pin.oMi[7].act(on7.p_link), x6 = d.pin.oMi[6].act(on6.p_link);
  ASSERT_GT((x7 - x6).norm(), 0.1);
  {  // the precondition: the localizer places the second push, with the camera's point as the prior
    ProprioceptiveLocalizer loc(model, {});
    ProprioceptiveLocalizerState st;
    ProprioceptiveFix fix;
    for (int i = 0; i < 5; ++i) fix = loc.update(d, second, st, &on7, 0.05);
    ASSERT_TRUE(fix.valid());
    ASSERT_LT((fix.point - x6).norm(), 0.01);
  }
  const Eigen::VectorXd none = Eigen::VectorXd::Zero(7);
  auto tau = [&](int k) -> const Eigen::VectorXd& { return k < 300 ? none : k < 1500 ? first : second; };
  auto frame = [&](int, ContactPoint& fix) {
    fix = on7;
    return true;
  };
  const FusedRun run = runFused(model, fusedParams(), q, d.g, 2500, tau, frame, x7);
  ASSERT_GE(run.first_engaged, 300);
  ASSERT_LT(run.first_engaged, 1500);
  EXPECT_EQ(run.stop, StopReason::kContactJump);
  EXPECT_GE(run.stop_at, 1500);
  EXPECT_LT(run.stop_at, 1700);
  // The fix that stopped it: valid, on link 6, outside the gate of the camera's point and at least
  // max_contact_jump (6 cm) from the contact in use (both at x7). It is a fix of the residual in
  // transition (it moves from the first push to the second with the observer's 20 ms time
  // constant): measured 4.2 cm from x6, nearer to it than to x7.
  EXPECT_TRUE(run.stop_fix.valid());
  EXPECT_EQ(run.stop_fix.contact.link, 6);
  EXPECT_GE((run.stop_fix.point - x7).norm(), 0.06);
  EXPECT_LT((run.stop_fix.point - x6).norm(), (run.stop_fix.point - x7).norm());
}

// In the Pipeline, without a camera, at rest with exact torques (tau_msr = g - J_c^T F): a light
// touch on link 7 (4 N: located, below engage_force), 0.3 s without a touch, then 15 N on link 3,
// which the residual cannot place. The mean of the first touch must not be used to engage on the
// second (it did, 36 cm away, before the fix: found in review).
TEST(LocalizePipeline, AStaleTouchNeverEngagesOnALaterPushElsewhere) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  PipelineParams p = PipelineParams::defaults(7);
  p.localization.source = ContactSource::kProprioceptive;
  Pipeline pipe(model, p, 1e-3);
  RobotData d(model);
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, -0.2, 0.0, 1.8, 0.0, -0.6, 0.0).finished();
  computeDynamics(model, d, q, Eigen::VectorXd::Zero(7));
  auto push = [&](int link, const Eigen::Vector3d& p_link, const Eigen::Vector3d& n_link, double f) {
    computeContactKinematics(model, d, {link, p_link});
    const Eigen::Vector3d F = -f * (d.pin.oMi[static_cast<size_t>(link)].rotation() * n_link);
    return Eigen::VectorXd(d.J_c.transpose() * F);
  };
  Measurements meas;
  meas.resize(7);
  meas.q = q;
  meas.g_robot = d.g;
  ControlReference ref;
  const Eigen::VectorXd none = Eigen::VectorXd::Zero(7);
  const Eigen::VectorXd wrist = push(7, Eigen::Vector3d(0.045, 0.0, 0.025), Eigen::Vector3d(1, 0, 0), 4.0);
  const Eigen::VectorXd upper = push(3, Eigen::Vector3d(0.07, 0.0, 0.1), Eigen::Vector3d(1, 0, 0), 15.0);
  int located_wrist = 0, engaged = 0;
  for (int k = 0; k < 1500; ++k) {
    const Eigen::VectorXd& tau_ext = k < 300 ? none : k < 600 ? wrist : k < 900 ? none : upper;
    meas.tau_msr = d.g - tau_ext;
    const PipelineOutput& out = pipe.update(meas, ref);
    located_wrist += k < 600 && out.localization.valid() && out.localization.contact.link == 7;
    engaged += out.mode == Mode::kEngaged;
  }
  EXPECT_GT(located_wrist, 100);  // the first touch was located
  EXPECT_EQ(engaged, 0);
}

// Without a camera the chain never reads Measurements::contact (the truth in the simulator's and
// the real-time tests' rigs): two pipelines given the same joint signals, one with the true
// contact there and one with another contact on another link, give the same torques, bit for
// bit, in every cycle, idle and engaged.
TEST(LocalizePipeline, TheCameraFreeChainNeverReadsTheMeasuredContact) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData d(model);
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, -0.2, 0.0, 1.8, 0.0, -0.6, 0.0).finished();
  computeDynamics(model, d, q, Eigen::VectorXd::Zero(7));
  const ContactPoint truth{7, Eigen::Vector3d(0.045, 0.0, 0.025)};
  computeContactKinematics(model, d, truth);
  const Eigen::Vector3d F = -15.0 * (d.pin.oMi[7].rotation() * Eigen::Vector3d(1, 0, 0));
  const Eigen::VectorXd push = d.J_c.transpose() * F;
  // the cycles engaged, and those in which the two pipelines differ
  auto run = [&](ContactSource source, int& engaged, int& differ) {
    PipelineParams p = PipelineParams::defaults(7);
    p.localization.source = source;
    Pipeline a(model, p, 1e-3), b(model, p, 1e-3);
    Measurements ma, mb;
    ma.resize(7);
    ma.q = q;
    ma.g_robot = d.g;
    ma.contact = truth;
    ma.contact_valid = true;
    mb = ma;
    mb.contact = ContactPoint{6, Eigen::Vector3d(0.0, -0.065, 0.04)};
    ControlReference ref;
    engaged = differ = 0;
    for (int k = 0; k < 1500; ++k) {
      ma.tau_msr = mb.tau_msr = d.g - (k < 300 ? Eigen::VectorXd::Zero(7) : push);
      const PipelineOutput& oa = a.update(ma, ref);
      const PipelineOutput& ob = b.update(mb, ref);
      differ += oa.mode != ob.mode || oa.tau != ob.tau || oa.contact.link != ob.contact.link;
      engaged += oa.mode == Mode::kEngaged;
    }
  };
  int engaged = 0, differ = 0;
  run(ContactSource::kProprioceptive, engaged, differ);
  EXPECT_GT(engaged, 100);  // the push was located and engaged on
  EXPECT_EQ(differ, 0);
  run(ContactSource::kCamera, engaged, differ);  // the instrument: with the camera it is read
  EXPECT_GT(differ, 100);
}

// Fused, engaged, the localizer loses the push (a 1 N m bias on joints 5-7 from 1.2 s engaged on,
// which no single push explains: unexplained) while the camera still sees the hand: the contact
// stays, as with the camera alone. With the camera gone as well (a dropout), or without a camera,
// the arm stops on camera_timeout after 2 s. At rest with exact torques, as above.
TEST(LocalizePipeline, FusedKeepsAnEngagedContactWhileTheCameraSeesIt) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData d(model);
  const Eigen::VectorXd q = (Eigen::VectorXd(7) << 0.0, -0.2, 0.0, 1.8, 0.0, -0.6, 0.0).finished();
  computeDynamics(model, d, q, Eigen::VectorXd::Zero(7));
  const ContactPoint truth{7, Eigen::Vector3d(0.045, 0.0, 0.025)};
  computeContactKinematics(model, d, truth);
  const Eigen::Vector3d F = -15.0 * (d.pin.oMi[7].rotation() * Eigen::Vector3d(1, 0, 0));
  const Eigen::VectorXd push = d.J_c.transpose() * F;
  const Eigen::VectorXd bias = (Eigen::VectorXd(7) << 0.0, 0.0, 0.0, 0.0, 1.0, -1.0, 1.0).finished();
  struct Result {
    int engaged_at_end = 0, lost = 0, biased = 0;
    StopReason stop = StopReason::kNone;
  };
  auto run = [&](ContactSource source, bool camera_stays) {
    PipelineParams p = PipelineParams::defaults(7);
    p.localization.source = source;
    Pipeline pipe(model, p, 1e-3);
    Measurements meas = atRest(q, d.g, truth);
    ControlReference ref;
    Result res;
    for (int k = 0; k < 5500; ++k) {
      const bool biased = k >= 1500;
      meas.contact_valid = !biased || camera_stays;
      meas.tau_msr = d.g - (k < 300 ? Eigen::VectorXd::Zero(7) : biased ? Eigen::VectorXd(push + bias) : push);
      const PipelineOutput& out = pipe.update(meas, ref);
      if (biased && k >= 1600) {
        ++res.biased;
        res.lost += !out.localization_used;
      }
      if (out.mode_changed && out.mode == Mode::kStopping && res.stop == StopReason::kNone) res.stop = out.stop_reason;
      res.engaged_at_end = out.mode == Mode::kEngaged;
    }
    return res;
  };
  const Result kept = run(ContactSource::kFused, true);
  EXPECT_EQ(kept.lost, kept.biased);  // the precondition: the localizer gives no fix to use
  EXPECT_EQ(kept.engaged_at_end, 1);
  EXPECT_EQ(kept.stop, StopReason::kNone);
  const Result dropout = run(ContactSource::kFused, false);
  EXPECT_EQ(dropout.engaged_at_end, 0);
  EXPECT_EQ(dropout.stop, StopReason::kCameraTimeout);
  const Result alone = run(ContactSource::kProprioceptive, true);
  EXPECT_EQ(alone.lost, alone.biased);
  EXPECT_EQ(alone.stop, StopReason::kCameraTimeout);
}

}  // namespace

// seed_reach (docs/method.md#seed-reach): each grid point refined within 4 cm of it.
// Static pushes from sim::sampleContact (5-30 N within 30 degrees of the normal), r with fresh
// 0.02 N m noise in each of 5 updates, the same draws for both: the bound finds alternatives that
// the unbounded descent runs past, so it refuses more and gives fewer wrong fixes (another link,
// or farther than ambiguity_distance, 4 cm, from the true point).
// Measured without the link-4 alternative (lower_alternatives false), as when seed_reach was
// introduced: with it, the unbounded search's wrong fixes on the moving arm are already 0
// (docs/method.md#lower-links).
TEST_F(Localize, ABoundedSeedReachGivesFewerWrongFixesAndMoreRefusals) {
  ProprioceptiveLocalizerParams unbounded;
  unbounded.lower_alternatives = false;
  ProprioceptiveLocalizerParams bounded = unbounded;
  bounded.seed_reach = 0.04;
  ProprioceptiveLocalizer loc[2] = {ProprioceptiveLocalizer(model, unbounded), ProprioceptiveLocalizer(model, bounded)};
  std::normal_distribution<double> noise(0.0, 0.02);
  int total_valid[2] = {0, 0}, total_wrong[2] = {0, 0};
  for (int k = 5; k <= 7; ++k) {
    int valid[2] = {0, 0}, wrong[2] = {0, 0}, ambiguous[2] = {0, 0}, n = 0;
    while (n < 1000) {
      sim::ContactSample c;
      if (!randomContact(k, c)) continue;
      ++n;
      const Eigen::VectorXd tau = torque(c);
      Eigen::VectorXd r[5];
      for (auto& ri : r) {
        ri = tau;
        for (int j = 0; j < 7; ++j) ri[j] += noise(rng);
      }
      for (int m = 0; m < 2; ++m) {
        ProprioceptiveLocalizerState st;
        ProprioceptiveFix fix;
        for (const auto& ri : r) fix = loc[m].update(data, ri, st);
        valid[m] += fix.valid();
        wrong[m] += fix.valid() && (fix.contact.link != k || (fix.point - c.point).norm() > 0.04);
        ambiguous[m] += fix.status == LocalizationStatus::kAmbiguous || fix.status == LocalizationStatus::kUnlocalizable;
      }
    }
    std::printf("link %d, %d pushes: valid %d unbounded, %d with seed_reach 0.04; wrong %d and %d; ambiguous %d and %d\n", k, n,
                valid[0], valid[1], wrong[0], wrong[1], ambiguous[0], ambiguous[1]);
    for (int m = 0; m < 2; ++m) total_valid[m] += valid[m], total_wrong[m] += wrong[m];
  }
  // at rest the wrong fixes are few either way (measured 3 and 1 in 3000, one of them a link-7
  // fix that only the bound gives): not more in total, and it refuses more
  EXPECT_LE(total_wrong[1], total_wrong[0]);
  EXPECT_LT(total_valid[1], total_valid[0]);

  // link 5 (no spare equation) on a moving arm, as in TrackingKeepsAFixThroughANearAmbiguity-
  // ThatAppearsLater (15 N fixed in the link's frame, 0.5 rad per joint at most in 200 updates):
  // here the unbounded descent runs past the true basin, and the bound finds it
  int moving_valid[2] = {0, 0}, moving_wrong[2] = {0, 0}, updates = 0;
  for (int n = 0; n < 100;) {
    MovingPush push;
    if (!randomMovingPush(5, push)) continue;
    ++n;
    ProprioceptiveLocalizerState st[2];
    for (int t = 0; t < 200; ++t, ++updates) {
      Eigen::Vector3d truth;
      const Eigen::VectorXd r = movingTorque(push, t, noise, truth);
      for (int m = 0; m < 2; ++m) {
        const ProprioceptiveFix& fix = loc[m].update(data, r, st[m]);
        moving_valid[m] += fix.valid();
        moving_wrong[m] += fix.valid() && (fix.contact.link != 5 || (fix.point - truth).norm() > 0.04);
      }
    }
  }
  std::printf("link 5, moving arm, %d updates: valid %d unbounded, %d with seed_reach 0.04; wrong %d and %d\n", updates,
              moving_valid[0], moving_valid[1], moving_wrong[0], moving_wrong[1]);
  EXPECT_LT(moving_wrong[1], moving_wrong[0]);
  EXPECT_LT(moving_valid[1], moving_valid[0]);
}

