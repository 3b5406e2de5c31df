// Scenarios and the closed-loop experiment runner (MuJoCo plant, human, camera, pipeline).
// The four shipped experiments run in full and are held to experiments/acceptance.yaml, the
// same bounds the main job's table prints.
#include "hfvc/common/validation.hpp"
#include "hfvc/sim/experiment.hpp"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <iterator>
#include <fstream>
#include <set>
#include <sstream>
#include <unistd.h>

using namespace hfvc;
using namespace hfvc::sim;

namespace {

const std::string kRoot = HFVC_SOURCE_DIR;

std::string writeTemp(const std::string& text) {
  char name[] = "/tmp/hfvc_scenario_XXXXXX";
  const int fd = mkstemp(name);
  close(fd);
  std::ofstream(name) << text;
  return name;
}

std::string loadError(const std::string& yaml, const std::vector<std::pair<std::string, std::string>>& sets = {}) {
  const std::string path = writeTemp(yaml);
  try {
    loadScenario(path, sets, kRoot);
  } catch (const ConfigError& e) {
    std::remove(path.c_str());
    return e.what();
  }
  std::remove(path.c_str());
  return "";
}

TEST(Scenario, ShippedExperimentsAreValid) {
  for (const char* s : {"exp1_link6_line", "exp1_link6_line_ideal", "exp2_link7_circle", "exp2_link7_circle_ideal",
                        "panda_link6_line", "exp1_link6_line_proprio", "exp2_link7_circle_proprio"}) {
    const Scenario sc = loadScenario(kRoot + "/experiments/" + s + ".yaml", {}, kRoot);
    EXPECT_EQ(sc.name, s);
  }
  const Scenario e1 = loadScenario(kRoot + "/experiments/exp1_link6_line.yaml", {}, kRoot);
  EXPECT_DOUBLE_EQ(e1.controller.control.k_f, 5.3);  // the paper's parameters
  EXPECT_DOUBLE_EQ(e1.controller.control.K_nu_i[0], 135.0);
  EXPECT_EQ(e1.touch.link, 6);
  const Scenario e2 = loadScenario(kRoot + "/experiments/exp2_link7_circle.yaml", {}, kRoot);
  EXPECT_DOUBLE_EQ(e2.controller.control.k_f, 5.8);
  EXPECT_DOUBLE_EQ(e2.controller.control.K_nu[1], 42.0);
  EXPECT_EQ(e2.reference.type, ReferenceType::kCircle);
}

TEST(Scenario, ErrorsNameTheKeyAndTheAllowedRange) {
  EXPECT_EQ(loadError("controller:\n  control:\n    k_ff: 3\n").rfind("controller.control.k_ff: unknown key", 0), 0u);
  EXPECT_NE(loadError("controller:\n  control:\n    k_f: -1\n").find("controller.control.k_f: must be a finite number in (0, 1000] m/(s^2 N) (got -1)"),
            std::string::npos);
  EXPECT_EQ(loadError("reference:\n  F_d: abc\n").rfind("reference.F_d: must be a number", 0), 0u);
  EXPECT_EQ(loadError("reference:\n  F_d: 0\n").rfind("reference.F_d:", 0), 0u);
  EXPECT_EQ(loadError("human:\n  link: 9\n").rfind("human.link:", 0), 0u);
  EXPECT_EQ(loadError("human:\n  point: [0.5, 0, 0]\n").rfind("human.point:", 0), 0u);
  // the second hand (the two-hands fault): checked only when it is there (human2.link > 0)
  EXPECT_EQ(loadError("human2:\n  link: 9\n").rfind("human2.link: must be in [0, 7] (got 9)", 0), 0u);
  EXPECT_EQ(loadError("human2:\n  link: 4\n  point: [0.5, 0, 0]\n").rfind("human2.point:", 0), 0u);
  EXPECT_EQ(loadError("human2:\n  link: 4\n  point: [0.0, -0.07, 0.1]\n  direction: [0, 0, 0]\n").rfind("human2.direction: must be a finite, non-zero 3-vector (got [0.0", 0), 0u);
  EXPECT_EQ(loadError("human2:\n  link: 4\n  point: [0.0, -0.07, 0.1]\n  t_approach: 9.5\n").rfind("human2.t_approach: the second hand's push must end by human.t_extra_push", 0), 0u);
  // a second hand without a link is a mistake, not ignored; an explicit link 0 turns it off
  EXPECT_EQ(loadError("human2:\n  point: [0.0, -0.07, 0.1]\n"),
            "human2.point: is set, but human2.link is not: give human2.link in [1, 7] (or 0: no second hand)");
  EXPECT_EQ(loadError("human2:\n  link: 0\n  point: [0.0, -0.07, 0.1]\n"), "");
  EXPECT_EQ(loadError("human2:\n  link: 6\n  point: [0.0, -0.065, 0.05]\n").rfind("human2.point: must be at least 0.04", 0), 0u);
  // a bad first-hand timeline is blamed on the first hand's key, not on human2's
  EXPECT_EQ(loadError("human:\n  t_extra_push: 0.5\n", {{"human2.link", "4"}, {"human2.point", "[0.0, -0.07, 0.1]"}}).rfind("human.t_extra_push:", 0), 0u);
  EXPECT_EQ(loadError("reference:\n  nu_d: [0.1]\n").rfind("reference.nu_d: must be a list of 2 numbers", 0), 0u);
  EXPECT_EQ(loadError("plant:\n  true_velocity: maybe\n").rfind("plant.true_velocity: must be true or false", 0), 0u);
  EXPECT_EQ(loadError("robot:\n  q0: [0, 3, 0, 0, 0, 0, 0]\n").rfind("robot.q0[1]:", 0), 0u);
  EXPECT_EQ(loadError("name: t\n", {{"controller.observer.gain", ".nan"}}).rfind("controller.observer.gain[0]: must be a finite number in (0, 10000] 1/s", 0), 0u);
  // a value within its own range that breaks a rule across keys names both
  EXPECT_EQ(loadError("name: t\n", {{"controller.max_desired_force", "90"}}),
            "controller.max_desired_force: must be below controller.supervisor.max_force (got 90 >= 80)");
  EXPECT_EQ(loadError("robot:\n  urdf: models\n").rfind("robot.urdf: must be an existing file", 0), 0u);
  EXPECT_EQ(loadError("[1, 2]").rfind("scenario:", 0), 0u);
}

// The defaults are the structs' own: a scenario that sets no controller key gets exactly
// PipelineParams::defaults(n), field by field, and `hfvc params` shows them (scenarioSchema).
// The camera-free localizer needs collision geometry on its candidate links: a URDF without it
// on link 7, with min_link 7, is an error at load (hfvc validate), naming the key; with the
// camera the geometry is not needed and the same scenario loads.
TEST(Scenario, ALocalizerWithoutGeometryIsAnErrorAtLoad) {
  std::ifstream in(kRoot + "/models/lwr4.urdf");
  std::string urdf((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t link7 = urdf.find("<link name=\"link7\">");
  ASSERT_NE(link7, std::string::npos);
  const size_t a = urdf.find("<collision>", link7), b = urdf.find("</collision>", link7);
  ASSERT_TRUE(a != std::string::npos && b != std::string::npos);
  urdf.erase(a, b + std::string("</collision>").size() - a);
  const std::string path = writeTemp(urdf);
  const std::string yaml = "robot:\n  urdf: " + path + "\n  q0: [0, 0.5, 0, -1.2, 0, 0.6, 0]\n";
  const std::vector<std::pair<std::string, std::string>> proprio = {{"localization.source", "proprioceptive"},
                                                                    {"localization.proprioceptive.min_link", "7"}};
  EXPECT_EQ(loadError(yaml, proprio).rfind("localization.proprioceptive.min_link: links 7..7 have no collision geometry", 0), 0u)
      << loadError(yaml, proprio);
  EXPECT_EQ(loadError(yaml, {{"localization.proprioceptive.min_link", "7"}}), "");
  std::remove(path.c_str());
}

TEST(Scenario, LibraryDefaultsAreTheStructDefaultsEverywhere) {
  const std::string path = ::testing::TempDir() + "/defaults.yaml";
  std::ofstream(path) << "name: defaults\n";
  const Scenario s = loadScenario(path, {}, kRoot);
  EXPECT_EQ(firstDifference(s.controller, PipelineParams::defaults(7)), "");
  EXPECT_EQ(firstDifference(s.localization, LocalizerParams{}), "");
  EXPECT_EQ(s.dt, 1e-3);
  // a changed default reaches the loaded scenario: the schema holds no default of its own
  PipelineParams changed = PipelineParams::defaults(7);
  changed.supervisor.rest_time = 0.07;
  EXPECT_EQ(firstDifference(s.controller, changed), "supervisor.rest_time");
  // every controller key is in the schema, with the struct path as its key
  std::set<std::string> keys;
  for (const auto& spec : scenarioSchema()) keys.insert(spec.key);
  for (const char* k : {"controller.supervisor.rest_time", "controller.supervisor.rest_speed",
                        "controller.supervisor.rest_joint_speed", "controller.supervisor.rearm_time",
                        "controller.supervisor.arm_margin", "controller.estimator.min_singular_value",
                        "controller.control.min_inverse_inertia", "controller.contact_max_distance",
                        "controller.observer.gain", "controller.control.K_nu_i", "controller.hold.brake_gain",
                        "localization.history", "localization.min_link", "dt"})
    EXPECT_TRUE(keys.count(k)) << k;
  // the defaults shown are those values
  for (const auto& spec : scenarioSchema()) {
    if (spec.key == "controller.supervisor.rest_time") EXPECT_EQ(spec.default_value, "0.05");
    if (spec.key == "controller.observer.gain") EXPECT_EQ(spec.default_value, "50");
    if (spec.key == "controller.observer.velocity") EXPECT_EQ(spec.default_value, "measured");
  }
}

// Old keys are errors that name the new key (a file written for an earlier hfvc never runs
// with a silently different configuration).
TEST(Scenario, RenamedKeysNameTheirNewKey) {
  struct Renamed {
    std::string old_key, new_key, value;
  };
  const std::vector<Renamed> renamed = {{"controller.dt", "dt", "0.001"},
                                        {"controller.observer.K_I", "controller.observer.gain", "50"},
                                        {"controller.control.K_i", "controller.control.K_nu_i", "[135, 135]"},
                                        {"controller.hold.K_p", "controller.hold.stiffness", "2500"},
                                        {"controller.hold.K_d", "controller.hold.damping", "100"},
                                        {"controller.hold.K_brake", "controller.hold.brake_gain", "20"},
                                        {"controller.min_engage_sigma", "controller.supervisor.min_engage_sigma", "0.05"}};
  for (const auto& r : renamed) {
    const std::string e = loadError("name: t\n", {{r.old_key, r.value}});
    EXPECT_EQ(e.rfind(r.old_key + ": renamed to " + r.new_key, 0), 0u) << e;
    EXPECT_NO_THROW(loadScenario(kRoot + "/experiments/exp1_link6_line.yaml", {{r.new_key, r.value}}, kRoot)) << r.new_key;
  }
  // nested spelling too
  EXPECT_EQ(loadError("controller:\n  observer: {K_I: 50}\n").rfind("controller.observer.K_I: renamed to controller.observer.gain", 0), 0u);
}

// Mistakes that YAML itself accepts silently are errors naming the key and the lines.
TEST(Scenario, DuplicateAndConflictingKeysAreErrorsWithTheirLines) {
  EXPECT_EQ(loadError("duration: 10\nname: a\nduration: 12\n"), "duration: given twice, on line 1 and on line 3");
  EXPECT_EQ(loadError("reference:\n  F_d: 10\n  F_d: 12\n"), "reference.F_d: given twice, on line 2 and on line 3");
  // a dotted top-level key would silently override the nested one
  EXPECT_EQ(loadError("reference:\n  nu_d: [0.01, 0.02]\nreference.nu_d: [0.02, 0.04]\n"),
            "reference.nu_d: given twice, on line 2 and on line 3");
  EXPECT_EQ(loadError("reference: 5\nreference.F_d: 10\n").rfind("reference.F_d: conflicts with reference (line 1)", 0), 0u);
  EXPECT_EQ(loadError("name: ok\nhuman: {}\n"), "");  // an empty section is no key
  // a section given twice (YAML would merge or drop one of them)
  EXPECT_EQ(loadError("camera:\n  seed: 3\nname: a\ncamera:\n  seed: 7\n"), "camera: given twice, on line 1 and on line 4");
  EXPECT_EQ(loadError("name: a\ncamera: {}\ncamera: {}\n"), "camera: given twice, on line 2 and on line 3");
  // a second YAML document
  EXPECT_NE(loadError("name: a\n---\nduration: 1000\n").find("holds a second YAML document (line 2)"), std::string::npos);
  EXPECT_EQ(loadError("---\nname: a\n...\n"), "");  // one document, with its markers
  EXPECT_EQ(loadError("robot:\n  urdf: [1]\n"), "robot.urdf: must be a file name (got [1])");
}

// An empty map is no key only where it names a section (`human: {}`); for a value, or an unknown
// key, it is an error (it used to be dropped silently: `duration: {}` ran the default 12 s).
TEST(Scenario, AnEmptyMapIsAValueUnlessItNamesASection) {
  EXPECT_EQ(loadError("duration: {}\n"), "duration: must be a number (got {})");
  EXPECT_EQ(loadError("name: a\n", {{"controller.control.k_f", "{}"}}), "controller.control.k_f: must be a number (got {})");
  EXPECT_EQ(loadError("humann: {}\n").rfind("humann: unknown key", 0), 0u) << loadError("humann: {}\n");
  EXPECT_EQ(loadError("name: a\n", {{"controller", "{}"}}), "");
  EXPECT_EQ(loadError("human: {}\nhuman.link: 6\n"), "");
}

TEST(Scenario, AFolderIsNotAScenario) {
  try {
    loadScenario(kRoot + "/experiments", {}, kRoot);
    FAIL() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), "scenario: '" + kRoot + "/experiments' is a folder, not a scenario file");
  }
}

TEST(Scenario, AnEmptyFileIsAnError) {
  for (const char* text : {"", "\n", "# only a comment\n", "{}\n", "~\n"})
    EXPECT_NE(loadError(text).find("is empty"), std::string::npos) << "'" << text << "': " << loadError(text);
}

TEST(Scenario, NameMustBeText) {
  EXPECT_EQ(loadError("name: [a, b]\n"), "name: must be a text (got [a, b])");
  EXPECT_EQ(loadError("name: {a: 1}\n").rfind("name.a: unknown key", 0), 0u);
  EXPECT_EQ(loadError("name: 'a\"b'\n"), "");
}

TEST(Scenario, RemovedKeysSayWhy) {
  EXPECT_EQ(loadError("controller:\n  control:\n    use_frame_rate: true\n")
                .rfind("controller.control.use_frame_rate: removed", 0), 0u);
}

// Every key of the scenario schema, with values it must refuse: the wrong type, NaN, a value
// beyond its documented range, a list of the wrong length. Each must give a ConfigError whose
// message starts with that key (or key[i]) and says what it got. Built from scenarioSchema(), so
// a new key is covered the day it is added.
struct BadValue {
  std::string key, value;
};
void PrintTo(const BadValue& b, std::ostream* os) { *os << b.key << "=" << b.value; }

std::vector<BadValue> badScenarioValues() {
  std::vector<BadValue> v;
  auto beyond = [](const std::string& range) -> std::string {
    // "(lo, hi]", "[lo, hi] each": a value past hi, else below lo
    const auto a = range.find_first_of("(["), c = range.find(','), b = range.find_first_of(")]");
    if (a == std::string::npos || c == std::string::npos || b == std::string::npos) return "";
    const double lo = std::stod(range.substr(a + 1, c - a - 1)), hi = std::stod(range.substr(c + 1, b - c - 1));
    std::ostringstream os;
    os.precision(17);
    if (std::isfinite(hi) && hi < 1e11) os << (hi > 0 ? 2.0 * hi + 1.0 : hi + 1.0);
    else if (std::isfinite(lo)) os << lo - 1.0;
    else return "";
    return os.str();
  };
  for (const ParamSpec& p : scenarioSchema()) {
    const std::string& t = p.type;
    if (t == "number" || t == "integer") {
      v.push_back({p.key, "abc"});
      v.push_back({p.key, t == "number" ? ".nan" : "1.5"});
      if (const std::string b = beyond(p.range); !b.empty()) v.push_back({p.key, b});
    } else if (t == "bool") {
      v.push_back({p.key, "maybe"});
    } else if (t == "string") {
      if (p.range.find(" | ") != std::string::npos) v.push_back({p.key, "bogus"});
      if (p.range == "an existing file") v.push_back({p.key, "/no/such/robot.urdf"});
    } else if (t.rfind("vector", 0) == 0) {
      v.push_back({p.key, "[1, 2, 3, 4, 5, 6, 7, 8, 9]"});
      v.push_back({p.key, "[abc]"});
      if (const std::string b = beyond(p.range); !b.empty()) {
        const int len = t == "vector[2]" ? 2 : t == "vector[3]" ? 3 : 7;
        std::string list = "[";
        for (int i = 0; i < len; ++i) list += (i ? ", " : "") + b;
        v.push_back({p.key, list + "]"});
      }
    } else if (t == "list of links") {
      v.push_back({p.key, "[99]"});
      v.push_back({p.key, "3"});
    }
  }
  return v;
}

struct InvalidScenarioValue : ::testing::TestWithParam<BadValue> {};

TEST_P(InvalidScenarioValue, IsRejectedNamingItsKey) {
  const std::string msg = [&] {
    try {
      loadScenario(kRoot + "/experiments/exp1_link6_line.yaml", {{GetParam().key, GetParam().value}}, kRoot);
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  }();
  ASSERT_FALSE(msg.empty()) << GetParam().key << " = " << GetParam().value << " was accepted";
  const std::string& k = GetParam().key;
  EXPECT_TRUE(msg.rfind(k + ":", 0) == 0 || msg.rfind(k + "[", 0) == 0) << msg;
  EXPECT_NE(msg.find("got"), std::string::npos) << msg;
}

INSTANTIATE_TEST_SUITE_P(EveryScenarioKey, InvalidScenarioValue, ::testing::ValuesIn(badScenarioValues()),
                         [](const ::testing::TestParamInfo<BadValue>& info) {
                           std::string name = info.param.key + "_" + std::to_string(info.index);
                           for (char& c : name)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return name;
                         });

TEST(Scenario, UnknownKeysAreRejectedWhereverTheyAre) {
  for (const char* k : {"controller.control.k_ff", "plant.substep", "faults.nan_dq", "camera.dropout", "bogus"}) {
    const std::string msg = [&] {
      try {
        loadScenario(kRoot + "/experiments/exp1_link6_line.yaml", {{k, "1"}}, kRoot);
      } catch (const ConfigError& e) {
        return std::string(e.what());
      }
      return std::string();
    }();
    EXPECT_EQ(msg.rfind(std::string(k) + ": unknown key", 0), 0u) << msg;
  }
}

TEST(Scenario, SetReachesAnyKeyIncludingLists) {
  const std::string path = kRoot + "/experiments/exp1_link6_line.yaml";
  const Scenario s = loadScenario(path, {{"human.direction", "[0.3,0.9,0.3]"}, {"controller.control.K_N", "7"},
                                         {"reference.F_d", "12"}}, kRoot);
  EXPECT_DOUBLE_EQ(s.human.direction.y(), 0.9);
  EXPECT_DOUBLE_EQ(s.controller.control.K_N[6], 7.0);
  EXPECT_DOUBLE_EQ(s.reference.F_d, 12.0);
}

// The second hand arrives on an arm that may be moving (HumanParams::arrives_late). Here the
// point moves at 5 cm/s along -d (into where a hand would be) until 1.5 s, then stops. A hand
// placed at t = 0 would already be a wall 3 cm away and be pushed before it arrives, and its
// push would start from zero force (a 10 N drop in one step). The late hand gives no force
// before t_approach, is placed where the point is then, and ramps on from what it feels.
TEST(Human, ALateHandIsNotThereBeforeItArrivesAndPushesOnWithoutAJump) {
  HumanParams p;
  p.direction = Eigen::Vector3d::UnitY();
  p.damping = 0.0;
  p.tremor_amplitude = 0.0;
  p.direction_wander = 0.0;
  p.tangential_stiffness = 0.0;
  p.t_approach = 1.0;  // push from 1.4 to 1.7 s
  const Eigen::Vector3d d = p.direction, x0(0.3, 0.1, 0.5);
  auto run = [&](bool late, double& before, double& jump, double& last) {
    HumanParams q = p;
    q.arrives_late = late;
    HumanPartner h(q);
    h.reset(x0);
    before = jump = 0.0;
    double prev = 0.0;
    for (int k = 0; k <= 2000; ++k) {
      const double t = 1e-3 * k;
      const Eigen::Vector3d x = x0 - 0.05 * std::min(t, 1.5) * d, xd = (t < 1.5 ? -0.05 : 0.0) * d;
      const double f = h.force(t, x, xd).norm();
      if (t < p.t_approach) before = std::max(before, f);
      if (t >= p.t_approach) jump = std::max(jump, std::abs(f - prev));
      prev = last = f;
    }
  };
  double before, jump, last;
  run(false, before, jump, last);  // the first hand's model, which assumes an arm at rest
  EXPECT_GT(before, 1.0) << "the test's motion must reach where a hand placed at t = 0 would be";
  EXPECT_GT(jump, 5.0);
  run(true, before, jump, last);
  EXPECT_EQ(before, 0.0);
  // per 1 ms: K (approach speed 1.5 gap / approach_time + point speed) dt = 0.08 N, plus the
  // push ramp's 1.5 push_force / push_time dt = 0.05 N
  EXPECT_LT(jump, 0.2) << "N in one step";
  EXPECT_NEAR(last, p.push_force, 1e-4);  // then it holds what it pressed with (the ramp ends 1 ms short of 1)
}

// Experiment 1, ideal variant, shortened: engages at once, tracks the line with slope 2,
// regulates the force, and stops when the person lets go — within the ideal (10x) bounds.
TEST(Experiment, IdealExperimentOneMeetsItsBounds) {
  const Scenario s = loadScenario(kRoot + "/experiments/exp1_link6_line_ideal.yaml",
                                  {{"human.t_extra_push", "4.0"}, {"human.t_release", "4.5"}, {"duration", "5.5"}}, kRoot);
  const RunResult r = runExperiment(s);
  ASSERT_GT(r.log.rows(), 5000u);
  const auto m = [&](const char* k) { return r.metrics.at(k).value; };
  EXPECT_EQ(m("disengaged_in_window"), 0.0);
  EXPECT_LE(m("engage_delay"), 0.020);
  EXPECT_NEAR(m("path_slope"), 2.0, 0.01);
  EXPECT_LT(m("rms_velocity_error"), 3e-4);
  // the ideal bounds: 10x below the realistic 1.5 N (the human's 0.3 mm tremor alone is ~0.1 N RMS)
  EXPECT_LT(m("rms_force_error"), 0.15);
  EXPECT_LT(m("rms_estimate_error"), 0.15);
  EXPECT_LT(m("rest_time_after_release"), 0.5);
  EXPECT_LE(m("max_torque_ratio"), 1.0);
  EXPECT_GT(m("min_joint_margin"), 0.0);
  // every required log column is there
  for (const char* c : {"t", "state", "q1", "dq7", "tau1", "r7", "Fhat_x", "F_z", "xc_y", "w_x", "nu_u", "nu_v", "nud_u",
                        "nud_v"})
    EXPECT_NO_THROW(r.log.column(c)) << c;
}

// A 5000 N/m hand (10x the design stiffness): with the paper's fixed k_f the force loop
// limit-cycles (the linear loop is unstable, test_contact_stiffness.cpp); with the stiffness-aware
// gain it meets the realistic 1.5 N bound. What is left is mostly the hand's 0.3 mm, 9 Hz tremor,
// 1.06 N RMS at this stiffness, above what the 50 rad/s residual lets the loop follow.
TEST(Experiment, StiffHandIsWithinToleranceOnlyWithTheStiffnessAwareGain) {
  const auto run = [&](const char* enabled) {
    const Scenario s = loadScenario(kRoot + "/experiments/exp1_link6_line.yaml",
                                    {{"human.stiffness", "5000"}, {"controller.control.stiffness.enabled", enabled}},
                                    kRoot);
    return runExperiment(s);
  };
  const RunResult on = run("true"), off = run("false");
  EXPECT_EQ(on.metrics.at("disengaged_in_window").value, 0.0);
  EXPECT_LT(on.metrics.at("rms_force_error").value, 1.5);
  EXPECT_GT(off.metrics.at("rms_force_error").value, 1.5);
  // the estimate went well above the design stiffness; it never uses the hand's true
  // stiffness, only the robot's own signals
  const auto& K_hat = on.log.column("K_hat");
  double K_max = 0;
  for (double k : K_hat)
    if (!std::isnan(k)) K_max = std::max(K_max, k);
  EXPECT_GT(K_max, 1500.0);  // at least 3 K_d: the gain came down by 9x or more
  EXPECT_LT(K_max, 10000.0);
}

// Contact retention (docs/method.md#retention). The person presses with 10 N, following the
// robot as it yields, against F_d = 5 N on a 5000 N/m hand, and then holds still. Without the
// bound the force loop backs away at up to 75.5 mm/s (max_force_speed: 0.1), cannot stop within
// the hand's 2 mm indentation, and loses the contact 0.16 s after engagement; with it (24 mm/s) the
// task runs to the planned release within the realistic bound. The same draw at three seeds.
TEST(Experiment, RetentionKeepsTheContactOfAStiffHandThatStopsFollowing) {
  for (const char* seed : {"1", "2", "3"}) {
    const auto run = [&](const char* K_r) {
      const Scenario s = loadScenario(kRoot + "/experiments/exp1_link6_line.yaml",
                                      {{"human.stiffness", "5000"}, {"reference.F_d", "5"}, {"human.seed", seed},
                                       {"plant.seed", seed}, {"camera.seed", seed},
                                       {"controller.control.retention_stiffness", K_r}},
                                      kRoot);
      return runExperiment(s);
    };
    const RunResult off = run("0"), on = run("5000");
    EXPECT_EQ(off.metrics.at("disengaged_in_window").value, 1.0) << "seed " << seed;
    EXPECT_EQ(on.metrics.at("disengaged_in_window").value, 0.0) << "seed " << seed;
    EXPECT_LT(on.metrics.at("rms_force_error").value, 1.5) << "seed " << seed;
  }
}

// After a push the robot backs away from, the fit drops to 0; the slow release keeps the gain
// low. Without it the gain came back to k_f and the force oscillated at 3.6 N RMS for 1.5 s.
TEST(Experiment, StiffHandStaysWithinToleranceAfterAnExtraPush) {
  const Scenario s = loadScenario(kRoot + "/experiments/exp1_link6_line.yaml",
                                  {{"human.stiffness", "5000"}, {"human.t_extra_push", "4.0"},
                                   {"human.t_release", "8.0"}, {"duration", "9.0"}},
                                  kRoot);
  const RunResult r = runExperiment(s);
  const auto &T = r.log.column("t"), &F = r.log.column("F_norm"), &Fd = r.log.column("F_d"),
             &state = r.log.column("state");
  double sum = 0;
  int count = 0;
  for (std::size_t i = 0; i < T.size(); ++i) {
    if (T[i] < 4.6 || T[i] > 7.9) continue;  // from the end of the push (0.15 s) + 0.45 s
    ASSERT_EQ(state[i], 1.0) << "left engagement at t = " << T[i];
    sum += (F[i] - Fd[i]) * (F[i] - Fd[i]);
    ++count;
  }
  ASSERT_GT(count, 3000);
  EXPECT_LT(std::sqrt(sum / count), 1.5);
}

// log.npy: the NumPy format's header (magic, version 1.0, little-endian length, padded to 64
// bytes, one '<f8' field per column in order, the shape) and the records, bit for bit.
TEST(Log, NpyFileIsTheColumnsBitForBit) {
  Log log;
  log.names = {"t", "state", "x"};
  log.columns = {{0.0, 0.001, 0.002}, {0.0, 1.0, 1.0}, {1.0 / 3.0, -2.5e-300, std::nan("")}};
  char name[] = "/tmp/hfvc_log_XXXXXX";
  close(mkstemp(name));
  log.writeNpy(name);
  std::ifstream f(name, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::remove(name);
  ASSERT_GE(bytes.size(), 10u);
  EXPECT_EQ(bytes.substr(0, 6), "\x93NUMPY");
  EXPECT_EQ(bytes[6], 1);
  EXPECT_EQ(bytes[7], 0);
  const std::size_t hlen = static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
  EXPECT_EQ((10 + hlen) % 64, 0u);
  const std::string header = bytes.substr(10, hlen);
  EXPECT_EQ(header.back(), '\n');
  EXPECT_NE(header.find("'descr': [('t', '<f8'), ('state', '<f8'), ('x', '<f8')]"), std::string::npos) << header;
  EXPECT_NE(header.find("'fortran_order': False"), std::string::npos);
  EXPECT_NE(header.find("'shape': (3,)"), std::string::npos);
  ASSERT_EQ(bytes.size(), 10 + hlen + 3 * 3 * sizeof(double));
  for (std::size_t r = 0; r < 3; ++r)
    for (std::size_t c = 0; c < 3; ++c) {
      double v;
      std::memcpy(&v, bytes.data() + 10 + hlen + (r * 3 + c) * sizeof(double), sizeof(double));
      EXPECT_EQ(std::memcmp(&v, &log.columns[c][r], sizeof(double)), 0) << "row " << r << " column " << c;
    }
}

// The paper's experiments, in full (43.5 s for experiment 2), against the acceptance bounds.
// "+rk4": the same scenario on the reference plant integration (RK4, 4 substeps) instead of the
// shipped semi-implicit Euler, so the verdict does not hang on the cheaper integrator.
struct FullExperiment : ::testing::TestWithParam<std::string> {};

TEST_P(FullExperiment, MeetsTheAcceptanceBounds) {
  std::string name = GetParam();
  std::vector<std::pair<std::string, std::string>> sets;
  if (const auto plus = name.find("+rk4"); plus != std::string::npos) {
    name = name.substr(0, plus);
    sets = {{"plant.integrator", "rk4"}, {"plant.substeps", "4"}};
  }
  const Scenario s = loadScenario(kRoot + "/experiments/" + name + ".yaml", sets, kRoot);
  const RunResult r = runExperiment(s);
  const YAML::Node spec = YAML::LoadFile(kRoot + "/experiments/acceptance.yaml");
  std::set<std::string> tighten;
  for (const auto& t : spec["tighten"]) tighten.insert(t.as<std::string>());
  const bool ideal = name.size() > 6 && name.substr(name.size() - 6) == "_ideal";
  int checked = 0;
  for (const auto& kv : spec["bounds"]) {
    const std::string key = kv.first.as<std::string>();
    const auto it = r.metrics.find(key);
    if (it == r.metrics.end()) continue;  // e.g. the circle metrics on experiment 1
    const double bound = kv.second["value"].as<double>() / (ideal && tighten.count(key) ? 10.0 : 1.0);
    const double v = it->second.value;
    if (kv.second["op"].as<std::string>() == "<=")
      EXPECT_LE(v, bound) << name << ": " << key;
    else
      EXPECT_GE(v, bound) << name << ": " << key;
    RecordProperty(key, std::to_string(v));
    ++checked;
  }
  EXPECT_GE(checked, 9) << "metrics missing from the summary";
}

INSTANTIATE_TEST_SUITE_P(Shipped, FullExperiment,
                         ::testing::Values("exp1_link6_line", "exp1_link6_line_ideal", "exp2_link7_circle",
                                           "exp2_link7_circle_ideal", "exp2_link7_circle+rk4", "panda_link6_line",
                                           "exp1_link6_line_proprio", "exp2_link7_circle_proprio"));

}  // namespace
