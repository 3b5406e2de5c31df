// Validated parameters: every pipeline parameter rejects out-of-range, zero/negative and
// NaN values with a ConfigError that names the key and its allowed range.
#include "hfvc/common/validation.hpp"
#include "hfvc/pipeline.hpp"
#include "support/ideal_plant.hpp"

#include <gtest/gtest.h>

#include <functional>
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
  scalar("dt", [](PipelineParams& p) -> double& { return p.dt; }, {0.0, -1e-3, 0.5, kNaN});
  vec("observer.K_I", [](PipelineParams& p) -> Eigen::VectorXd& { return p.observer.K_I; });
  scalar("estimator.rank_tolerance", [](PipelineParams& p) -> double& { return p.estimator.rank_tolerance; }, {0.0, 2.0, kNaN});
  scalar("estimator.min_singular_value", [](PipelineParams& p) -> double& { return p.estimator.min_singular_value; }, {-1.0, kNaN});
  scalar("frame.min_force", [](PipelineParams& p) -> double& { return p.frame.min_force; }, {0.0, -1.0, kNaN});
  scalar("frame.switch_on", [](PipelineParams& p) -> double& { return p.frame.switch_on; }, {1.0, 0.0, kNaN});
  scalar("frame.switch_off", [](PipelineParams& p) -> double& { return p.frame.switch_off; }, {0.995, 0.0, kNaN});
  scalar("control.k_f", [](PipelineParams& p) -> double& { return p.control.k_f; }, {0.0, -5.3, kNaN, 1e9});
  scalar("control.k_df", [](PipelineParams& p) -> double& { return p.control.k_df; }, {0.0, -1.0, kNaN});
  scalar("control.K_nu[0]", [](PipelineParams& p) -> double& { return p.control.K_nu[0]; }, {0.0, -60.0, kNaN});
  scalar("control.K_nu[1]", [](PipelineParams& p) -> double& { return p.control.K_nu[1]; }, {0.0});
  scalar("control.K_i[0]", [](PipelineParams& p) -> double& { return p.control.K_i[0]; }, {0.0, -135.0, kNaN});
  scalar("control.K_i[1]", [](PipelineParams& p) -> double& { return p.control.K_i[1]; }, {0.0});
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
  scalar("min_engage_sigma", [](PipelineParams& p) -> double& { return p.min_engage_sigma; }, {0.0, -0.1, 2.0, kNaN});
  scalar("supervisor.rearm_time", [](PipelineParams& p) -> double& { return p.supervisor.rearm_time; }, {-1.0, kNaN});
  vec("hold.K_p", [](PipelineParams& p) -> Eigen::VectorXd& { return p.hold.K_p; });
  vec("hold.K_d", [](PipelineParams& p) -> Eigen::VectorXd& { return p.hold.K_d; });
  scalar("hold.K_brake", [](PipelineParams& p) -> double& { return p.hold.K_brake; }, {0.0, -1.0, kNaN});
  scalar("tare_time", [](PipelineParams& p) -> double& { return p.tare_time; }, {-1.0, 100.0, kNaN});
  scalar("contact_max_distance", [](PipelineParams& p) -> double& { return p.contact_max_distance; }, {0.0, 2.0, kNaN});
  return v;
}

struct InvalidParameter : ::testing::TestWithParam<BadParam> {};

TEST_P(InvalidParameter, IsRejectedWithItsNameAndRange) {
  static const RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  PipelineParams p = PipelineParams::defaults(7);
  GetParam().apply(p);
  try {
    Pipeline pipe(model, p);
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
  EXPECT_NO_THROW(Pipeline(model, PipelineParams::defaults(7)));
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
