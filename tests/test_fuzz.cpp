// Property tests and fuzzing at the two boundaries a user feeds: Pipeline::update() and the
// scenario loader.
//
// update(): 10^6 cycles (HFVC_FUZZ_CYCLES overrides) of random and extreme inputs, switched
// between regimes every few hundred cycles so that every mode is visited: plausible states near
// a pushed contact, joint positions at and beyond the limits, fast joints, wild torques,
// degenerate contact points (off the link, link 0 or n+1), NaN and Inf in any field, and
// references with F_d <= 0, NaN or far above the cap. Properties, every cycle: the torque is
// finite; with valid inputs the total torque (with the robot's gravity) is within the limits;
// with invalid inputs it is exactly zero. Run under ASan/UBSan by the sanitizer CI job.
//
// loader: mutations of the shipped scenarios (byte flips, truncations, duplicated and deleted
// lines, random bytes) either load or throw ConfigError; nothing else escapes.
#include "hfvc/common/validation.hpp"
#include "hfvc/pipeline.hpp"
#include "hfvc/sim/scenario.hpp"
#include "support/ideal_plant.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <unistd.h>

using namespace hfvc;

namespace {

const std::string kRoot = HFVC_SOURCE_DIR;

long fuzzCycles() {
  const char* env = std::getenv("HFVC_FUZZ_CYCLES");
  return env ? std::atol(env) : 1000000L;
}

TEST(Fuzz, UpdateNeverGivesANonFiniteOrOutOfLimitTorque) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  const int n = model.n();
  PipelineParams p = PipelineParams::defaults(n);
  p.tare_time = 0.01;
  Pipeline pipe(model, p);
  Measurements m;
  m.resize(n);
  ControlReference ref;
  std::mt19937_64 rng(12345);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double inf = std::numeric_limits<double>::infinity(), nan = std::numeric_limits<double>::quiet_NaN();
  const double specials[] = {nan, inf, -inf, 1e300, -1e300, 0.0};
  const Eigen::VectorXd q_mid = 0.5 * (model.positionLower() + model.positionUpper());
  const Eigen::VectorXd q_half = 0.5 * (model.positionUpper() - model.positionLower());
  const Eigen::VectorXd& lim = model.torqueLimit();
  Eigen::VectorXd q_base = q_mid;

  const long cycles = fuzzCycles();
  long non_finite = 0, beyond = 0, nonzero_invalid = 0, valid_cycles = 0;
  long mode_count[5] = {0, 0, 0, 0, 0};
  int regime = 0;
  for (long k = 0; k < cycles; ++k) {
    if (k % 400 == 0) {
      regime = static_cast<int>(rng() % 6);
      for (int i = 0; i < n; ++i) q_base[i] = q_mid[i] + 0.8 * q_half[i] * u(rng);
      if (rng() % 8 == 0) pipe.reset();
    }
    // a plausible state: near q_base, slow, the torque sensors reading gravity minus a push
    const double scale = regime == 2 ? 10.0 : 0.05;  // regime 2: fast joints
    for (int i = 0; i < n; ++i) {
      m.q[i] = q_base[i] + 0.01 * u(rng);
      m.dq[i] = scale * u(rng);
      m.tau_msr[i] = 20.0 * u(rng);
      m.g_robot[i] = 30.0 * u(rng);
    }
    if (regime == 1)  // at and beyond the position limits
      for (int i = 0; i < n; ++i) m.q[i] = q_mid[i] + q_half[i] * (1.0 + 0.05 * u(rng)) * (u(rng) > 0 ? 1 : -1);
    if (regime == 3)  // wild torques and gravity
      for (int i = 0; i < n; ++i) {
        m.tau_msr[i] = 1e4 * u(rng);
        m.g_robot[i] = 500.0 * u(rng);
      }
    m.contact_valid = rng() % 10 != 0;
    m.contact.link = regime == 4 ? static_cast<int>(rng() % (n + 2)) : 5 + static_cast<int>(rng() % 3);
    m.contact.p_link = Eigen::Vector3d(0.1 * u(rng), 0.1 * u(rng), 0.1 * u(rng));
    if (regime == 4 && rng() % 4 == 0) m.contact.p_link *= 100.0;  // far off the link
    m.contact_age = rng() % 50 == 0 ? 10.0 : 0.02 * (1.0 + u(rng));
    ref.F_d = regime == 5 ? 1e4 * u(rng) : 15.0 + 5.0 * u(rng);
    ref.nu_d = Eigen::Vector2d(0.05 * u(rng), 0.05 * u(rng));
    ref.dnu_d = Eigen::Vector2d(0.05 * u(rng), 0.05 * u(rng));
    // sprinkle non-finite and extreme values into one field, one cycle in 50
    if (rng() % 50 == 0) {
      const double v = specials[rng() % 6];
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
    const bool valid = m.q.allFinite() && m.dq.allFinite() && m.tau_msr.allFinite() && m.g_robot.allFinite() &&
                       (!m.contact_valid || (m.contact.link >= 1 && m.contact.link <= n &&
                                             m.contact.p_link.allFinite() && std::isfinite(m.contact_age) &&
                                             m.contact_age >= 0.0)) &&
                       std::isfinite(ref.F_d) && ref.F_d > 0.0;
    if (valid) {
      ++valid_cycles;
      for (int i = 0; i < n; ++i)
        if (std::abs(out.tau[i] + m.g_robot[i]) > lim[i] * (1.0 + 1e-12)) ++beyond;
    } else if (out.tau.norm() != 0.0) {
      ++nonzero_invalid;
    }
    // leave the latched fault now and then, so the other modes keep being exercised
    if (out.mode == Mode::kFault && rng() % 20 == 0) pipe.reset();
  }
  EXPECT_EQ(non_finite, 0);
  EXPECT_EQ(beyond, 0);
  EXPECT_EQ(nonzero_invalid, 0);
  RecordProperty("cycles", std::to_string(cycles));
  RecordProperty("valid_cycles", std::to_string(valid_cycles));
  for (int i = 0; i < 5; ++i) RecordProperty(std::string("cycles_") + toString(static_cast<Mode>(i)), std::to_string(mode_count[i]));
  // every mode was visited, so every branch of update() ran under the fuzzer
  if (cycles >= 100000)
    for (int i = 0; i < 5; ++i) EXPECT_GT(mode_count[i], 0) << toString(static_cast<Mode>(i));
}

TEST(Fuzz, MutatedScenarioFilesLoadOrThrowConfigError) {
  std::vector<std::string> seeds;
  for (const char* s : {"exp1_link6_line", "exp2_link7_circle"}) {
    std::ifstream f(kRoot + "/experiments/" + s + ".yaml");
    std::stringstream ss;
    ss << f.rdbuf();
    seeds.push_back(ss.str());
  }
  char name[] = "/tmp/hfvc_fuzz_XXXXXX";
  close(mkstemp(name));
  std::mt19937 rng(777);
  int loaded = 0, rejected = 0;
  const int trials = 600;
  for (int trial = 0; trial < trials; ++trial) {
    std::string text = seeds[trial % seeds.size()];
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const std::size_t pos = rng() % text.size();
      switch (rng() % 6) {
        case 0: text[pos] = static_cast<char>(rng() % 256); break;                        // byte flip
        case 1: text.resize(pos); break;                                                   // truncation
        case 2: text.insert(pos, std::string(1 + rng() % 8, static_cast<char>(32 + rng() % 95))); break;
        case 3: {                                                                          // duplicate a line
          const std::size_t a = text.rfind('\n', pos), b = text.find('\n', pos);
          if (a != std::string::npos && b != std::string::npos) text.insert(b, text.substr(a, b - a));
          break;
        }
        case 4: {                                                                          // delete a line
          const std::size_t a = text.rfind('\n', pos), b = text.find('\n', pos);
          if (a != std::string::npos && b != std::string::npos) text.erase(a, b - a);
          break;
        }
        default: text.insert(pos, ": [\n"); break;                                         // broken structure
      }
      if (text.empty()) text = "x";
    }
    std::ofstream(name, std::ios::binary) << text;
    try {
      sim::loadScenario(name, {}, kRoot);
      ++loaded;
    } catch (const ConfigError& e) {
      ++rejected;
      EXPECT_GT(std::string(e.what()).size(), 5u);
    } catch (const std::exception& e) {
      ADD_FAILURE() << "trial " << trial << ": not a ConfigError: " << e.what() << "\n--- file ---\n" << text;
    }
  }
  std::remove(name);
  RecordProperty("loaded", std::to_string(loaded));
  RecordProperty("rejected", std::to_string(rejected));
  EXPECT_GT(rejected, trials / 4) << "the mutations should break most files";
}

}  // namespace
