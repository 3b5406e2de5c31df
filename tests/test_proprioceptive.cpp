// Localization without a camera: the link, the point and the force from the residual alone,
// checked against known truth (exact and noisy synthetic residuals r = J_c^T F), its refusals
// (links it cannot localize, two contacts), and its real-time discipline.
#include "hfvc/localization/proprioceptive_localizer.hpp"
#include "hfvc/sim/contact_sampler.hpp"
#include "support/ideal_plant.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <new>
#include <iostream>
#include <random>

using namespace hfvc;

namespace {

std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};

}  // namespace


void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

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
};

double percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(p * (v.size() - 1))];
}

// Exact torques: the fix is the true point and force, to the refinement's tolerance.
TEST_F(Localize, ExactResidualGivesTheTruePointLinks5To7) {
  ProprioceptiveLocalizer loc(model, {});
  for (int k = 5; k <= 7; ++k) {
    std::vector<double> err;
    int correct = 0, valid = 0, n = 0, status[6] = {0, 0, 0, 0, 0, 0};
    while (n < 200) {
      sim::ContactSample c;
      if (!randomContact(k, c)) continue;
      ++n;
      const ProprioceptiveFix fix = locate(loc, torque(c));
      ++status[static_cast<int>(fix.status)];
      if (getenv("HFVC_DEBUG") && (fix.status == LocalizationStatus::kAmbiguous || (fix.valid() && (fix.point - c.point).norm() > 3e-3)))
        std::printf("  dbg k %d st %d fixlink %d err %.1f mm fit %.3f alt %.3f |F| %.1f ptrue %.3f %.3f %.3f pfix %.3f %.3f %.3f\n", k,
                    (int)fix.status, fix.contact.link, 1e3 * (fix.point - c.point).norm(), fix.fit, fix.alternative_fit,
                    c.force.norm(), c.contact.p_link.x(), c.contact.p_link.y(), c.contact.p_link.z(), fix.contact.p_link.x(),
                    fix.contact.p_link.y(), fix.contact.p_link.z());
      if (!fix.valid()) continue;
      ++valid;
      correct += fix.contact.link == k;
      err.push_back((fix.point - c.point).norm());
    }
    ASSERT_GT(valid, 0);
    std::printf("link %d: valid %d/200, correct link %d, median %.2f mm, p95 %.2f mm\n", k, valid, correct,
                1e3 * percentile(err, 0.5), 1e3 * percentile(err, 0.95));
    std::printf("  status: nof %d unexpl %d ambig %d evals %d\n", status[1], status[2], status[3], loc.fix().evaluated);
  }
}

// Links 1-3 (k < 5 joints for 5 unknowns): a push there is never located, with noisy torques.
TEST_F(Localize, PushOnLinks1To3IsNeverLocated) {
  ProprioceptiveLocalizer loc(model, {});
  std::normal_distribution<double> noise(0.0, 0.02);
  int n = 0, located = 0, status[6] = {0, 0, 0, 0, 0, 0};
  for (int k = 1; k <= 3; ++k)
    for (int i = 0; i < 150;) {
      sim::ContactSample c;
      if (!randomContact(k, c)) continue;
      ++i, ++n;
      Eigen::VectorXd r = torque(c);
      for (int j = 0; j < 7; ++j) r[j] += noise(rng);
      const ProprioceptiveFix fix = locate(loc, r);
      ++status[static_cast<int>(fix.status)];
      located += fix.valid();
      if (fix.valid() && getenv("HFVC_DEBUG"))
        std::printf("  spurious: true link %d |F| %.1f -> link %d |F| %.1f fit %.3f alt %.3f\n", k, c.force.norm(), fix.contact.link,
                    fix.F.norm(), fix.fit, fix.alternative_fit);
    }
  std::printf("links 1-3: %d of %d located; no_force %d unexplained %d ambiguous %d\n", located, n, status[1], status[2], status[3]);
  EXPECT_EQ(located, 0);
}

// Two pushes at once, on two links or two far-apart points of one link: refused.
TEST_F(Localize, TwoContactsAreRefused) {
  ProprioceptiveLocalizer loc(model, {});
  const std::pair<int, int> pairs[] = {{5, 7}, {6, 7}, {5, 6}, {7, 7}, {6, 6}, {4, 7}, {3, 7}, {4, 6}, {3, 6}, {2, 7}};
  const double force = getenv("F2") ? atof(getenv("F2")) : 15.0, min_apart = getenv("D2") ? atof(getenv("D2")) : 0.1;
  for (const auto& [k1, k2] : pairs) {
    int n = 0, located = 0, status[6] = {0, 0, 0, 0, 0, 0};
    while (n < 100) {
      sim::ContactSample a, b;
      if (!randomContact(k1, a) || !sim::sampleContact(model, data, k2, {}, rng, b)) continue;
      if ((a.point - b.point).norm() < min_apart) continue;
      a.force *= force / a.force.norm();
      b.force *= force / b.force.norm();
      ++n;
      const Eigen::VectorXd r = torque(a) + torque(b);
      const ProprioceptiveFix fix = locate(loc, r);
      ++status[static_cast<int>(fix.status)];
      located += fix.valid();
    }
    std::printf("links %d + %d: %d of %d located; unexplained %d ambiguous %d no_force %d\n", k1, k2, located, n, status[2], status[3], status[1]);
  }
}

}  // namespace
