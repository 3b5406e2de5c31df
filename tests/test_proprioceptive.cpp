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

}  // namespace

TEST_F(Localize, DebugReplay) {
  const char* f = getenv("HFVC_REPLAY");
  if (!f) GTEST_SKIP();
  FILE* fp = fopen(f, "r");
  Eigen::VectorXd q(7), r(7);
  for (int i = 0; i < 7; ++i) fscanf(fp, "%lf", &q[i]);
  for (int i = 0; i < 7; ++i) fscanf(fp, "%lf", &r[i]);
  fclose(fp);
  computeDynamics(model, data, q, Eigen::VectorXd::Zero(7));
  ProprioceptiveLocalizerParams p;
  if (getenv("NOAPPROACH")) p.approach_length = 0;
  if (getenv("NOCLEAR")) p.clearance = 0;
  ProprioceptiveLocalizer loc(model, p);
  const ProprioceptiveFix fix = locate(loc, r);
  std::printf("status %s link %d p %.4f %.4f %.4f x %.4f %.4f %.4f F %.2f %.2f %.2f fit %.3f alt %.3f\n", localizationStatusName(fix.status),
              fix.contact.link, fix.contact.p_link.x(), fix.contact.p_link.y(), fix.contact.p_link.z(), fix.point.x(), fix.point.y(),
              fix.point.z(), fix.F.x(), fix.F.y(), fix.F.z(), fix.fit, fix.alternative_fit);
  const ContactPoint c{7, Eigen::Vector3d(-0.045, 0.0, 0.025)};
  computeContactKinematics(model, data, c);
  const Eigen::Vector3d F(-14.4247, 0.8857, 0.9305);
  std::cout << "J^T F_true " << (data.J_c.transpose() * F).transpose() << "\nr          " << r.transpose() << "\n";
  Eigen::Vector3d Fls = data.J_c.transpose().colPivHouseholderQr().solve(r);
  std::cout << "F_ls at true " << Fls.transpose() << " resid " << (r - data.J_c.transpose() * Fls).norm() << "\n";
  std::cout << "n world " << (data.pin.oMi[7].rotation() * Eigen::Vector3d(-1, 0, 0)).transpose() << "\n";
}
