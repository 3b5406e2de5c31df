// Real time: update() makes no heap allocation after configuration, in every mode, over
// 10^4 calls (idle -> engaged with the hybrid law -> stopping -> hold, plus a fault).
#include "hfvc/localization/proprioceptive_localizer.hpp"
#include "support/rig.hpp"

#include <gtest/gtest.h>

#include <string>
#include <tuple>

#include <atomic>
#include <cstdlib>
#include <new>
#include <random>

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace

// A counting global allocator: every operator new while g_counting is set is counted.
void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void* operator new(std::size_t size, std::align_val_t al) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::aligned_alloc(static_cast<std::size_t>(al), (size + static_cast<std::size_t>(al) - 1) & ~(static_cast<std::size_t>(al) - 1))) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size, std::align_val_t al) { return operator new(size, al); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

using namespace hfvc;

TEST(RealTimeInstrument, CountingAllocatorSeesAllocations) {  // the instrument works
  g_allocations = 0;
  g_counting = true;
  auto* v = new Eigen::VectorXd(100);
  g_counting = false;
  delete v;
  EXPECT_GE(g_allocations.load(), 1);
}

class RealTime : public ::testing::TestWithParam<std::tuple<ObserverVelocity, ObserverTorque>> {};

namespace {
// The closed loop of the allocation tests: idle, a push on link 6 (engaged), the release
// (stopping, hold), and a NaN at the very end (fault). Counts update()'s heap allocations.
void runCountedLoop(const PipelineParams& p, long& allocations_in_update, int (&cycles)[5], bool* fitted = nullptr) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  // Exercise every branch of the law. (With the central-difference residual AND the Rdot term
  // this rig went unstable after ~0.4 s engaged: an open finding, see the notes.)
  // joint 6 at -0.4: the law turns it by ~1.5 rad in 2.5 s engaged (see test_pipeline.cpp, kQ0Loop)
  const Eigen::VectorXd q0 = (Eigen::VectorXd(7) << 0.0, 0.6, 0.0, -1.2, 0.0, -0.4, 0.0).finished();
  test::Rig rig(model, p, q0);
  const ContactPoint c{6, Eigen::Vector3d(0.0, -0.065, 0.04)};
  Eigen::Vector3d x0, v0;
  rig.plant.pointState(q0, Eigen::VectorXd::Zero(7), c, x0, v0);
  rig.plant.contact = c;
  rig.meas.contact = c;
  ControlReference ref;
  ref.nu_d << 0.015, 0.03;

  allocations_in_update = 0;
  for (int& k : cycles) k = 0;
  for (int k = 0; k < 10000; ++k) {
    if (k == 300) {
      // Tilted off +y: at this planar posture a push along +y leaves joints 4-7 at zero torque,
      // which a push on links 1-3 explains too, so the proprioceptive localizer rightly refuses it.
      const Eigen::Vector3d n = Eigen::Vector3d(0.2, 1.0, 0.3).normalized();
      rig.plant.force_law = test::CompliantWall{n, x0 + 0.02 * n, 500, 10};
      rig.meas.contact_valid = true;
    }
    if (k == 2800) rig.plant.force_law = nullptr;  // release -> stopping -> hold
    // Build the measurement outside the counted region (the test rig allocates; update must not).
    rig.meas.q = rig.plant.q;
    rig.meas.dq = rig.plant.dq;
    rig.meas.tau_msr = rig.tau_applied;
    rig.meas.g_robot = rig.plant.gravity(rig.plant.q);
    if (k == 9990) rig.meas.dq[2] = NAN;  // and a fault at the very end
    g_allocations = 0;
    g_counting = true;
    const PipelineOutput& out = rig.pipe.update(rig.meas, ref);
    g_counting = false;
    allocations_in_update += g_allocations.load();
    ++cycles[static_cast<int>(out.mode)];
    rig.tau_applied = out.tau + rig.meas.g_robot;
    rig.plant.step(rig.tau_applied, rig.pipe.dt(), 1);
    if (fitted && k == 2000) *fitted = rig.pipe.gravityFit().fitted;
  }
}

void expectEveryMode(long allocations_in_update, const int (&cycles)[5]) {
  EXPECT_EQ(allocations_in_update, 0);
  EXPECT_GT(cycles[static_cast<int>(Mode::kIdle)], 100);
  EXPECT_GT(cycles[static_cast<int>(Mode::kEngaged)], 2000);
  EXPECT_GT(cycles[static_cast<int>(Mode::kStopping)], 10);
  EXPECT_GT(cycles[static_cast<int>(Mode::kHold)], 400);  // then back to idle after rearm_time
  EXPECT_GT(cycles[static_cast<int>(Mode::kFault)], 0);
}
}  // namespace

TEST_P(RealTime, UpdateMakesNoHeapAllocationInAnyMode) {
  PipelineParams p = PipelineParams::defaults(7);
  p.observer.velocity = std::get<0>(GetParam());
  p.observer.torque = std::get<1>(GetParam());
  long allocations = 0;
  int cycles[5];
  runCountedLoop(p, allocations, cycles);
  expectEveryMode(allocations, cycles);
}

// The camera-free chain: the proprioceptive localizer runs in every cycle, and finds the push.
static void expectProprioceptiveLoopAllocatesNothing(bool tracking, double seed_reach = 0.0,
                                                     ContactSource source = ContactSource::kProprioceptive) {
  PipelineParams p = PipelineParams::defaults(7);
  p.localization.source = source;
  p.localization.proprioceptive.tracking = tracking;
  p.localization.proprioceptive.seed_reach = seed_reach;
  long allocations = 0;
  int cycles[5];
  runCountedLoop(p, allocations, cycles);
  expectEveryMode(allocations, cycles);
}

TEST(RealTimeProprioceptive, UpdateMakesNoHeapAllocationInAnyMode) { expectProprioceptiveLoopAllocatesNothing(false); }

// And with tracking (docs/method.md#tracking): the track's refinement in every cycle after a fix.
TEST(RealTimeProprioceptive, UpdateMakesNoHeapAllocationWithTracking) { expectProprioceptiveLoopAllocatesNothing(true); }

// And with a bounded seed reach (docs/method.md#seed-reach), with and without tracking.
TEST(RealTimeProprioceptive, UpdateMakesNoHeapAllocationWithASeedReach) {
  expectProprioceptiveLoopAllocatesNothing(false, 0.04);
  expectProprioceptiveLoopAllocatesNothing(true, 0.04);
}

// And fused (docs/method.md#fused): the camera's fix (the rig's contact, valid from the push on)
// is the localizer's prior in every cycle.
TEST(RealTimeProprioceptive, FusedMakesNoHeapAllocation) {
  expectProprioceptiveLoopAllocatesNothing(false, 0.0, ContactSource::kFused);
}

// And the search of link 4 as an alternative (lower_alternatives, docs/method.md#lower-links),
// which runs only when it could make a fix ambiguous: pushes on link 4 (r_5..7 = 0), which a push
// on link 5 can explain. Allocations are counted in every update of the loop; it ends after 20
// in which the search ran as far as its refinement (more evaluations than the localizer without
// it plus the link-4 grid, on the same residual).
TEST(RealTimeProprioceptive, TheSearchOfLink4MakesNoHeapAllocation) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData data(model);
  ProprioceptiveLocalizerParams off;
  off.lower_alternatives = false;
  ProprioceptiveLocalizer loc(model, {}), without(model, off);
  ProprioceptiveLocalizerState st, st_without;
  ASSERT_GT(loc.lowerAlternatives(), 0);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.85, 0.85);
  long allocations = 0;
  int searched = 0;
  for (int i = 0; i < 500 && searched < 20; i += 7) {
    Eigen::VectorXd q(7);
    for (int j = 0; j < 7; ++j) q[j] = u(rng) * model.positionUpper()[j];
    computeDynamics(model, data, q, Eigen::VectorXd::Zero(7));
    // 15 N along the inward normal at a grid point of link 4 (the first lowerAlternatives())
    const auto& s = loc.grid()[static_cast<size_t>(i) % static_cast<size_t>(loc.lowerAlternatives())];
    Eigen::Vector3d p_link, n_link;
    loc.surface(s, p_link, n_link);
    computeContactKinematics(model, data, ContactPoint{s.link, p_link});
    const Eigen::Vector3d F = -15.0 * (data.pin.oMi[static_cast<size_t>(s.link)].rotation() * n_link);
    const Eigen::VectorXd r = data.J_c.transpose() * F;
    const int plain = without.update(data, r, st_without).evaluated;
    g_allocations = 0;
    g_counting = true;
    const ProprioceptiveFix& fix = loc.update(data, r, st);
    g_counting = false;
    allocations += g_allocations.load();
    searched += fix.evaluated > plain + loc.lowerAlternatives();
  }
  EXPECT_EQ(searched, 20);
  EXPECT_EQ(allocations, 0);
}

// And the prior's own branches (docs/method.md#fused), on pushes on links 5-7: a prior 1.5 cm
// from the true point (the answer placed by it, its alternatives searched within the gate) and
// a prior on another link 15 cm or more away (its grid point refined there). Allocations are
// counted in every update; the test ends after 20 updates of each kind in which those branches
// ran (from_prior; more evaluations than the same update without a prior).
TEST(RealTimeProprioceptive, ThePriorMakesNoHeapAllocation) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData data(model);
  ProprioceptiveLocalizer loc(model, {});
  ProprioceptiveLocalizerState st, st_plain;
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-0.85, 0.85);
  std::uniform_int_distribution<size_t> point(static_cast<size_t>(loc.lowerAlternatives()), loc.grid().size() - 1);
  long allocations = 0;
  int placed = 0, refined_far = 0;
  for (int i = 0; i < 2000 && (placed < 20 || refined_far < 20); ++i) {
    Eigen::VectorXd q(7);
    for (int j = 0; j < 7; ++j) q[j] = u(rng) * model.positionUpper()[j];
    computeDynamics(model, data, q, Eigen::VectorXd::Zero(7));
    // 15 N along the inward normal at a grid point of links 5-7; the far prior another one
    const auto& s = loc.grid()[point(rng)];
    const auto& o = loc.grid()[point(rng)];
    Eigen::Vector3d p_link, n_link, o_link, o_n;
    loc.surface(s, p_link, n_link);
    loc.surface(o, o_link, o_n);
    const Eigen::Vector3d x = data.pin.oMi[static_cast<size_t>(s.link)].act(p_link);
    if ((data.pin.oMi[static_cast<size_t>(o.link)].act(o_link) - x).norm() < 0.15) continue;
    computeContactKinematics(model, data, ContactPoint{s.link, p_link});
    const Eigen::Vector3d F = -15.0 * (data.pin.oMi[static_cast<size_t>(s.link)].rotation() * n_link);
    const Eigen::VectorXd r = data.J_c.transpose() * F;
    const ContactPoint near{s.link, p_link + 0.015 * Eigen::Vector3d(0.6, 0.0, 0.8)};
    const ContactPoint far{o.link, o_link};
    const int plain = loc.update(data, r, st_plain).evaluated;
    g_allocations = 0;
    g_counting = true;
    const bool from_near = loc.update(data, r, st, &near, 0.05).from_prior;
    const int with_far = loc.update(data, r, st, &far, 0.05).evaluated;
    g_counting = false;
    allocations += g_allocations.load();
    placed += from_near;
    refined_far += with_far > plain;
  }
  EXPECT_GE(placed, 20);
  EXPECT_GE(refined_far, 20);
  EXPECT_EQ(allocations, 0);
}

// The gravity fit (docs/method.md#gravity-fit): fitted once at the end of the tare, then its
// regressor and dg in every cycle.
TEST(RealTimeGravityFit, UpdateMakesNoHeapAllocationInAnyMode) {
  PipelineParams p = PipelineParams::defaults(7);
  p.observer.gravity_fit.load = true;
  p.observer.gravity_fit.scale = true;
  p.observer.velocity = ObserverVelocity::kCentralDifference;
  long allocations = 0;
  int cycles[5];
  bool fitted = false;
  runCountedLoop(p, allocations, cycles, &fitted);
  EXPECT_TRUE(fitted);  // (no load on this plant: the scale alone, near 0)
  expectEveryMode(allocations, cycles);
}

// The null-space extensions, through the kinematic projector (docs/method.md#null-space-projection):
// the posture and joint-limit terms and the 3x3 factorization of J_c J_c^T in every engaged cycle;
// and the contact-retention brake (docs/method.md#retention).
TEST(RealTimeKinematicProjection, UpdateMakesNoHeapAllocationInAnyMode) {
  PipelineParams p = PipelineParams::defaults(7);
  p.control.K_PN.setConstant(5.0);
  p.control.K_JL = 100.0;
  p.control.posture_projection = PostureProjection::kKinematic;
  p.control.retention_stiffness = 5000.0;
  long allocations = 0;
  int cycles[5];
  runCountedLoop(p, allocations, cycles);
  expectEveryMode(allocations, cycles);
}

INSTANTIATE_TEST_SUITE_P(EveryResidualInput, RealTime,
                         ::testing::Combine(::testing::Values(ObserverVelocity::kMeasured, ObserverVelocity::kCentralDifference),
                                            ::testing::Values(ObserverTorque::kMeasured, ObserverTorque::kCommanded)),
                         [](const auto& info) {
                           return std::string(std::get<0>(info.param) == ObserverVelocity::kMeasured ? "measured_dq" : "central_dq") +
                                  (std::get<1>(info.param) == ObserverTorque::kMeasured ? "_measured_tau" : "_commanded_tau");
                         });
