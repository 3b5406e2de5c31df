// Validated parameters: every pipeline parameter rejects out-of-range, zero/negative and
// NaN values with a ConfigError that names the key and its allowed range.
#include "hfvc/common/validation.hpp"
#include "hfvc/pipeline.hpp"
#include "support/ideal_plant.hpp"

#include <gtest/gtest.h>

#include <functional>
#include <span>
#include <limits>

using namespace hfvc;

namespace {

struct BadParam {
  std::string key;  // the name the error message must contain
  std::function<void(PipelineParams&)> apply;
};

void PrintTo(const BadParam& b, std::ostream* os) { *os << b.key; }

const double kNaN = std::numeric_limits<double>::quiet_NaN();

std::vector<BadParam> badParams() {
  std::vector<BadParam> v;
  auto scalar = [&](const std::string& key, std::function<double&(PipelineParams&)> ref, std::vector<double> bad) {
    for (double b : bad) v.push_back({key, [ref, b](PipelineParams& p) { ref(p) = b; }});
  };
  auto vec = [&](const std::string& key, std::function<Eigen::VectorXd&(PipelineParams&)> ref) {
    v.push_back({key, [ref](PipelineParams& p) { ref(p)[2] = -1.0; }});
    v.push_back({key, [ref](PipelineParams& p) { ref(p)[0] = 0.0; }});
    v.push_back({key, [ref](PipelineParams& p) { ref(p)[6] = kNaN; }});
    v.push_back({key, [ref](PipelineParams& p) { ref(p).resize(6); ref(p).setOnes(); }});
  };
  vec("observer.gain", [](PipelineParams& p) -> Eigen::VectorXd& { return p.observer.gain; });
  scalar("estimator.rank_tolerance", [](PipelineParams& p) -> double& { return p.estimator.rank_tolerance; }, {0.0, 2.0, kNaN});
  scalar("estimator.min_singular_value", [](PipelineParams& p) -> double& { return p.estimator.min_singular_value; }, {-1.0, kNaN});
  scalar("frame.min_force", [](PipelineParams& p) -> double& { return p.frame.min_force; }, {0.0, -1.0, kNaN});
  scalar("frame.switch_on", [](PipelineParams& p) -> double& { return p.frame.switch_on; }, {1.0, 0.0, kNaN});
  scalar("frame.switch_off", [](PipelineParams& p) -> double& { return p.frame.switch_off; }, {0.995, 0.0, kNaN});
  scalar("control.k_f", [](PipelineParams& p) -> double& { return p.control.k_f; }, {0.0, -5.3, kNaN, 1e9});
  scalar("control.k_df", [](PipelineParams& p) -> double& { return p.control.k_df; }, {0.0, -1.0, kNaN});
  scalar("control.K_nu[0]", [](PipelineParams& p) -> double& { return p.control.K_nu[0]; }, {0.0, -60.0, kNaN});
  scalar("control.K_nu[1]", [](PipelineParams& p) -> double& { return p.control.K_nu[1]; }, {0.0});
  scalar("control.K_nu_i[0]", [](PipelineParams& p) -> double& { return p.control.K_nu_i[0]; }, {0.0, -135.0, kNaN});
  scalar("control.K_nu_i[1]", [](PipelineParams& p) -> double& { return p.control.K_nu_i[1]; }, {0.0});
  vec("control.K_N", [](PipelineParams& p) -> Eigen::VectorXd& { return p.control.K_N; });
  v.push_back({"control.K_PN", [](PipelineParams& p) { p.control.K_PN = Eigen::VectorXd::Constant(7, -1.0); }});
  v.push_back({"control.K_PN", [](PipelineParams& p) { p.control.K_PN = Eigen::VectorXd::Constant(7, kNaN); }});
  v.push_back({"control.K_PN", [](PipelineParams& p) { p.control.K_PN = Eigen::VectorXd::Constant(6, 1.0); }});
  scalar("control.max_force_speed", [](PipelineParams& p) -> double& { return p.control.max_force_speed; }, {0.0, -0.1, 11.0, kNaN});
  scalar("control.integral_limit", [](PipelineParams& p) -> double& { return p.control.integral_limit; }, {0.0, 100.0, kNaN});
  scalar("control.min_inverse_inertia", [](PipelineParams& p) -> double& { return p.control.min_inverse_inertia; }, {0.0, kNaN});
  scalar("supervisor.engage_force", [](PipelineParams& p) -> double& { return p.supervisor.engage_force; }, {0.0, -5.0, kNaN});
  scalar("supervisor.engage_time", [](PipelineParams& p) -> double& { return p.supervisor.engage_time; }, {-0.1, 5.0, kNaN});
  scalar("supervisor.release_ratio", [](PipelineParams& p) -> double& { return p.supervisor.release_ratio; }, {0.0, 1.0, kNaN});
  scalar("supervisor.arm_margin", [](PipelineParams& p) -> double& { return p.supervisor.arm_margin; }, {-1.0, kNaN});
  scalar("supervisor.arm_time", [](PipelineParams& p) -> double& { return p.supervisor.arm_time; }, {-1.0, 20.0, kNaN});
  scalar("supervisor.release_time", [](PipelineParams& p) -> double& { return p.supervisor.release_time; }, {-1.0, kNaN});
  scalar("supervisor.rest_speed", [](PipelineParams& p) -> double& { return p.supervisor.rest_speed; }, {0.0, kNaN});
  scalar("supervisor.rest_joint_speed", [](PipelineParams& p) -> double& { return p.supervisor.rest_joint_speed; }, {0.0, kNaN});
  scalar("supervisor.rest_time", [](PipelineParams& p) -> double& { return p.supervisor.rest_time; }, {-1.0, kNaN});
  scalar("supervisor.max_brake_time", [](PipelineParams& p) -> double& { return p.supervisor.max_brake_time; }, {0.0, 20.0, kNaN});
  scalar("supervisor.max_contact_speed", [](PipelineParams& p) -> double& { return p.supervisor.max_contact_speed; }, {0.0, -1.0, 20.0, kNaN});
  scalar("supervisor.max_force", [](PipelineParams& p) -> double& { return p.supervisor.max_force; }, {0.0, 4.0, kNaN});
  scalar("supervisor.min_joint_margin", [](PipelineParams& p) -> double& { return p.supervisor.min_joint_margin; }, {-0.1, 2.0, kNaN});
  scalar("supervisor.max_joint_speed_ratio", [](PipelineParams& p) -> double& { return p.supervisor.max_joint_speed_ratio; }, {0.0, 1.5, kNaN});
  scalar("supervisor.camera_timeout", [](PipelineParams& p) -> double& { return p.supervisor.camera_timeout; }, {0.0, -1.0, 100.0, kNaN});
  scalar("max_desired_force", [](PipelineParams& p) -> double& { return p.max_desired_force; }, {0.0, -10.0, 80.0, 200.0, kNaN});
  scalar("supervisor.min_engage_sigma", [](PipelineParams& p) -> double& { return p.supervisor.min_engage_sigma; }, {0.0, -0.1, 2.0, kNaN});
  scalar("supervisor.rearm_time", [](PipelineParams& p) -> double& { return p.supervisor.rearm_time; }, {-1.0, kNaN});
  vec("hold.stiffness", [](PipelineParams& p) -> Eigen::VectorXd& { return p.hold.stiffness; });
  vec("hold.damping", [](PipelineParams& p) -> Eigen::VectorXd& { return p.hold.damping; });
  // 150 > hold.damping (100): the lead would be negative and the brake start at -damping dq (the rule)
  scalar("hold.brake_gain", [](PipelineParams& p) -> double& { return p.hold.brake_gain; }, {0.0, -1.0, 150.0, kNaN});
  scalar("observer.tare_time", [](PipelineParams& p) -> double& { return p.observer.tare_time; }, {-1.0, 100.0, kNaN});
  scalar("contact_max_distance", [](PipelineParams& p) -> double& { return p.contact_max_distance; }, {0.0, 2.0, kNaN});
  return v;
}

struct InvalidParameter : ::testing::TestWithParam<BadParam> {};

TEST_P(InvalidParameter, IsRejectedWithItsNameAndRange) {
  static const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  PipelineParams p = PipelineParams::defaults(7);
  GetParam().apply(p);
  try {
    Pipeline pipe(model, p, 1e-3);
    FAIL() << GetParam().key << " was accepted";
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    const bool names_key = msg.rfind(GetParam().key + ":", 0) == 0 || msg.rfind(GetParam().key + "[", 0) == 0;
    EXPECT_TRUE(names_key) << msg;  // starts with the key (or key[i] for a vector entry)
    EXPECT_NE(msg.find("got"), std::string::npos) << msg;       // says what it got
    EXPECT_TRUE(msg.find("must") != std::string::npos) << msg;  // and what is allowed
  }
}

INSTANTIATE_TEST_SUITE_P(EveryKey, InvalidParameter, ::testing::ValuesIn(badParams()),
                         [](const ::testing::TestParamInfo<BadParam>& info) {
                           std::string name = info.param.key + "_" + std::to_string(info.index);
                           for (char& c : name)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return name;
                         });

TEST(Parameters, DefaultsAreValid) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  EXPECT_NO_THROW(Pipeline(model, PipelineParams::defaults(7), 1e-3));
}

// The period is the constructor's argument, checked there.
TEST(Parameters, ThePeriodIsCheckedByThePipeline) {
  const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  for (double dt : {0.0, -1e-3, 5e-6, 0.5, kNaN}) {
    try {
      Pipeline pipe(model, PipelineParams::defaults(7), dt);
      ADD_FAILURE() << "dt = " << dt << " accepted";
    } catch (const ConfigError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("dt: must be a finite number in [1e-05, 0.1] s (got ", 0), 0u) << e.what();
    }
  }
}

// Every field of the description, generically: a value below and above its range, and NaN,
// are refused with the field's own path; this covers fields no list above names.
template <class T>
struct Walker {
  PipelineParams& root;
  T& obj;
  std::string prefix;
  std::function<void(const std::string&)> check;  // runs validate(), expects an error for the key
  int* fields;

  template <class F>
  void operator()(F T::*m, const FieldSpec& spec) const {
    ++*fields;
    const std::string key = prefix + spec.name;
    if constexpr (std::is_same_v<F, bool>) {
      return;
    } else {
      F& x = obj.*m;
      const F saved = x;
      std::vector<double> bad = {kNaN, spec.range.lo - 1.0, spec.range.hi * 2.0 + 1.0};
      if (spec.range.lo_open) bad.push_back(spec.range.lo);
      for (double b : bad) {
        if constexpr (std::is_arithmetic_v<F>) {
          if (std::is_integral_v<F> && !std::isfinite(b)) continue;
          x = static_cast<F>(b);
        } else {
          x[0] = b;
        }
        check(key);
        x = saved;
      }
    }
  }
  template <class E>
  void operator()(E T::*, const FieldSpec&, std::span<const Choice<E>>) const { ++*fields; }
  template <class S>
  void group(S T::*m, const char* name) const {
    Walker<S> sub{root, obj.*m, prefix + name + ".", check, fields};
    S::describe(sub);
  }
  template <class Check>
  void rule(const char*, Check) const {}
};

TEST(Parameters, EveryDescribedFieldRejectsOutOfRangeValuesUnderItsPath) {
  PipelineParams p = PipelineParams::defaults(7);
  int fields = 0, checked = 0;
  auto check = [&](const std::string& key) {
    ++checked;
    try {
      p.validate(7);
      ADD_FAILURE() << key << ": an out-of-range value was accepted";
    } catch (const ConfigError& e) {
      const std::string msg = e.what();
      EXPECT_TRUE(msg.rfind(key + ":", 0) == 0 || msg.rfind(key + "[0]:", 0) == 0) << key << " -> " << msg;
    }
  };
  Walker<PipelineParams> w{p, p, "", check, &fields};
  PipelineParams::describe(w);
  EXPECT_GE(fields, 57);  // every parameter of the chain is described (57 when written)
  EXPECT_GE(checked, 150);
  EXPECT_NO_THROW(p.validate(7));  // each value was restored
}

// Cross-field rules name the field and the other one.
TEST(Parameters, RulesAcrossFieldsNameBothKeys) {
  PipelineParams p = PipelineParams::defaults(7);
  p.frame.switch_off = 0.995;
  EXPECT_THROW(
      {
        try {
          p.validate(7);
        } catch (const ConfigError& e) {
          EXPECT_STREQ(e.what(), "frame.switch_off: must be below frame.switch_on (got 0.995 >= 0.99)");
          throw;
        }
      },
      ConfigError);
  p = PipelineParams::defaults(7);
  p.max_desired_force = 90.0;
  try {
    validateParams(p, "controller.", 7);
    ADD_FAILURE();
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "controller.max_desired_force: must be below controller.supervisor.max_force (got 90 >= 80)");
  }
  // the gravity fit's dg goes into the residual and the command: one gravity for both, and a tare
  p = PipelineParams::defaults(7);
  p.observer.gravity_fit.load = true;
  EXPECT_NO_THROW(validateParams(p, "controller.", 7));
  p.observer.use_robot_gravity = false;
  try {
    validateParams(p, "controller.", 7);
    ADD_FAILURE();
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(),
                 "controller.observer.gravity_fit: needs the residual's gravity to be the one added to the command: "
                 "controller.observer.use_robot_gravity and controller.robot_compensates_gravity both true or both "
                 "false (got false and true)");
  }
  p.observer.use_robot_gravity = true;
  p.observer.tare_time = 0.0;
  try {
    validateParams(p, "controller.", 7);
    ADD_FAILURE();
  } catch (const ConfigError& e) {
    EXPECT_STREQ(e.what(), "controller.observer.gravity_fit: fits the start-up tare: controller.observer.tare_time must be > 0 (got 0)");
  }
}

TEST(Parameters, UrdfErrorsNameTheFile) {
  try {
    RobotModel::fromUrdf("/nonexistent/robot.urdf");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/robot.urdf"), std::string::npos);
  }
}

}  // namespace
