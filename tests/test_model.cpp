// Model stage: consistency of the Pinocchio wrapper (docs/conventions.md).
#include "support/ideal_plant.hpp"

#include <console_bridge/console.h>
#include <gtest/gtest.h>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <fstream>
#include <random>
#include <sstream>

using namespace hfvc;

namespace {

struct ModelTest : ::testing::Test {
  RobotModel model = RobotModel::fromUrdf(test::lwr4Urdf());
  RobotData data{model};
  std::mt19937 rng{42};

  Eigen::VectorXd randomQ() {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    Eigen::VectorXd q(model.n());
    for (int i = 0; i < model.n(); ++i) q[i] = 0.9 * u(rng) * model.positionUpper()[i];
    return q;
  }
  Eigen::VectorXd randomV(double scale = 1.0) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    Eigen::VectorXd v(model.n());
    for (int i = 0; i < model.n(); ++i) v[i] = scale * u(rng);
    return v;
  }
  Eigen::Vector3d randomPoint() {
    std::uniform_real_distribution<double> u(-0.08, 0.08);
    return Eigen::Vector3d(u(rng), u(rng), 0.1 + u(rng));
  }
  Eigen::MatrixXd massAt(const Eigen::VectorXd& q) {
    computeDynamics(model, data, q, Eigen::VectorXd::Zero(model.n()));
    return data.M;
  }
  Eigen::Vector3d pointAt(const Eigen::VectorXd& q, const ContactPoint& c) {
    computeDynamics(model, data, q, Eigen::VectorXd::Zero(model.n()));
    computeContactKinematics(model, data, c);
    return data.x_c;
  }
};

TEST_F(ModelTest, LoadsTheLwr4Description) {
  ASSERT_EQ(model.n(), 7);
  const double deg = M_PI / 180.0;
  const double qlim[7] = {170, 120, 170, 120, 170, 120, 170};
  const double tlim[7] = {176, 176, 100, 100, 100, 38, 38};
  const double vlim[7] = {110, 110, 128, 128, 204, 184, 184};
  for (int i = 0; i < 7; ++i) {
    EXPECT_NEAR(model.positionUpper()[i], qlim[i] * deg, 1e-6);
    EXPECT_NEAR(model.positionLower()[i], -qlim[i] * deg, 1e-6);
    EXPECT_DOUBLE_EQ(model.torqueLimit()[i], tlim[i]);
    EXPECT_NEAR(model.velocityLimit()[i], vlim[i] * deg, 1e-6);
    EXPECT_FALSE(model.linkGeometry(i + 1).empty()) << "link " << i + 1 << " has no collision cylinder";
  }
  double moving_mass = 0.0;
  for (std::size_t j = 1; j < model.pinocchio().inertias.size(); ++j) moving_mass += model.pinocchio().inertias[j].mass();
  EXPECT_NEAR(moving_mass, 14.4, 1e-9);  // + 1.6 kg fixed base = 16 kg (docs/model.md)

  // Published kinematics: flange at 0.3105 + 0.4 + 0.39 + 0.078 m above the base at q = 0.
  const Eigen::VectorXd q0 = Eigen::VectorXd::Zero(7);
  EXPECT_NEAR(pointAt(q0, {7, Eigen::Vector3d::Zero()}).z(), 1.1785, 1e-12);
  EXPECT_NEAR(pointAt(q0, {2, Eigen::Vector3d::Zero()}).z(), 0.3105, 1e-12);
  EXPECT_NEAR(pointAt(q0, {4, Eigen::Vector3d::Zero()}).z(), 0.7105, 1e-12);
  EXPECT_NEAR(pointAt(q0, {6, Eigen::Vector3d::Zero()}).z(), 1.1005, 1e-12);
}

// M' - 2C is skew-symmetric, with M' = sum_i dM/dq_i dq_i by central differences.
TEST_F(ModelTest, MdotMinus2CIsSkewSymmetric) {
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd q = randomQ(), dq = randomV(2.0);
    const double h = 1e-6;
    const Eigen::MatrixXd Mdot = (massAt(q + h * dq) - massAt(q - h * dq)) / (2 * h);
    computeDynamics(model, data, q, dq);
    const Eigen::MatrixXd N = Mdot - 2.0 * data.C;
    EXPECT_LT((N + N.transpose()).cwiseAbs().maxCoeff(), 1e-6) << "trial " << trial;
    // and M' = C + C^T (the property the observer relies on)
    EXPECT_LT((Mdot - data.C - data.C.transpose()).cwiseAbs().maxCoeff(), 1e-6);
  }
}

TEST_F(ModelTest, CoriolisPlusGravityEqualsRnea) {
  pinocchio::Data ref(model.pinocchio());
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd q = randomQ(), dq = randomV(2.0);
    computeDynamics(model, data, q, dq);
    const Eigen::VectorXd tau = pinocchio::rnea(model.pinocchio(), ref, q, dq, Eigen::VectorXd::Zero(7));
    EXPECT_LT((data.Cdq + data.g - tau).norm(), 1e-10 * (1.0 + tau.norm()));
    EXPECT_LT((data.p - data.M * dq).norm(), 1e-12);
    // M is symmetric positive definite and its Cholesky factor reproduces it
    EXPECT_LT((data.M - data.M.transpose()).cwiseAbs().maxCoeff(), 1e-15);
    const Eigen::MatrixXd L = data.M_llt.matrixL();
    EXPECT_LT((L * L.transpose() - data.M).norm(), 1e-12);
  }
}

TEST_F(ModelTest, ContactJacobianHasZeroColumnsBeyondTheLink) {
  for (int k = 1; k <= 7; ++k) {
    for (int trial = 0; trial < 10; ++trial) {
      const ContactPoint c{k, randomPoint()};
      computeDynamics(model, data, randomQ(), randomV());
      computeContactKinematics(model, data, c);
      if (k < 7) {
        EXPECT_EQ(data.J_c.rightCols(7 - k).cwiseAbs().maxCoeff(), 0.0) << "link " << k;
      }
      EXPECT_GT(data.J_c.col(k - 1).norm() + (k == 1 ? 1.0 : 0.0), 0.0);
    }
  }
}

TEST_F(ModelTest, ContactJacobianAndJdotQdotMatchFiniteDifferences) {
  for (int k = 1; k <= 7; ++k) {
    for (int trial = 0; trial < 10; ++trial) {
      const ContactPoint c{k, randomPoint()};
      const Eigen::VectorXd q = randomQ(), dq = randomV(1.5);
      computeDynamics(model, data, q, dq);
      computeContactKinematics(model, data, c);
      const Eigen::Matrix<double, 3, Eigen::Dynamic> J = data.J_c;
      const Eigen::Vector3d xdot = data.xdot_c, dJdq = data.dJc_dq, x = data.x_c;

      const double h = 1e-6;
      for (int i = 0; i < 7; ++i) {
        Eigen::VectorXd qp = q, qm = q;
        qp[i] += h;
        qm[i] -= h;
        const Eigen::Vector3d col = (pointAt(qp, c) - pointAt(qm, c)) / (2 * h);
        EXPECT_LT((col - J.col(i)).norm(), 1e-8) << "link " << k << " column " << i;
      }
      EXPECT_LT((xdot - J * dq).norm(), 1e-12);
      // J' dq = d^2/dt^2 x_c(q + t dq) at t = 0 (ddq = 0), by a second central difference.
      const double h2 = 1e-4;
      const Eigen::Vector3d fd = (pointAt(q + h2 * dq, c) - 2.0 * x + pointAt(q - h2 * dq, c)) / (h2 * h2);
      EXPECT_LT((fd - dJdq).norm(), 1e-5 * (1.0 + dJdq.norm())) << "link " << k;
    }
  }
}

// The pipeline asks only for the terms it uses (DynamicsRequest). Every request must give the
// same M, p, C dq and contact kinematics as the full one: C dq by RNEA without gravity equals
// C(q, dq) dq from computeCoriolisMatrix, and the copied zero-ddq accelerations give the same
// J' dq. The tolerance is rounding: the two C dq come from different sums of ~1e2 N m terms.
TEST_F(ModelTest, EveryDynamicsRequestGivesTheSameSharedTerms) {
  RobotData full(model), part(model);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd q = randomQ(), dq = randomV(2.0);
    const ContactPoint c{1 + trial % 7, randomPoint()};
    computeDynamics(model, full, q, dq);
    computeContactKinematics(model, full, c);
    for (const bool cm : {true, false}) {
      for (const bool g : {true, false}) {
        part.g.setConstant(-1.0);  // sentinels: a skipped term keeps its previous value
        part.CTdq.setConstant(-2.0);
        computeDynamics(model, part, q, dq, DynamicsRequest{cm, g});
        computeContactKinematics(model, part, c);
        const std::string what = std::string("coriolis_matrix ") + (cm ? "on" : "off") + ", gravity " + (g ? "on" : "off");
        EXPECT_LT((part.M - full.M).cwiseAbs().maxCoeff(), 1e-12) << what;
        EXPECT_LT((part.p - full.p).cwiseAbs().maxCoeff(), 1e-12) << what;
        EXPECT_LT((part.Cdq - full.Cdq).cwiseAbs().maxCoeff(), 1e-11 * (1.0 + full.Cdq.cwiseAbs().maxCoeff())) << what;
        EXPECT_LT((part.J_c - full.J_c).cwiseAbs().maxCoeff(), 1e-12) << what;
        EXPECT_LT((part.x_c - full.x_c).norm(), 1e-12) << what;
        EXPECT_LT((part.xdot_c - full.xdot_c).norm(), 1e-12) << what;
        EXPECT_LT((part.dJc_dq - full.dJc_dq).norm(), 1e-11 * (1.0 + full.dJc_dq.norm())) << what;
        if (g)
          EXPECT_LT((part.g - full.g).cwiseAbs().maxCoeff(), 1e-12) << what;
        else
          EXPECT_TRUE((part.g.array() == -1.0).all()) << what;
        if (cm)
          EXPECT_LT((part.CTdq - full.CTdq).cwiseAbs().maxCoeff(), 1e-12) << what;
        else
          EXPECT_TRUE((part.CTdq.array() == -2.0).all()) << what;
      }
    }
  }
}

TEST_F(ModelTest, ContactValidationNamesTheProblem) {
  EXPECT_NO_THROW(model.validateContact({6, Eigen::Vector3d(0.065, 0, 0.04)}));
  try {
    model.validateContact({9, Eigen::Vector3d::Zero()});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("contact.link"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("[1, 7]"), std::string::npos);
  }
  try {
    model.validateContact({6, Eigen::Vector3d(0.5, 0, 0.04)});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("contact.p_link"), std::string::npos);
  }
  EXPECT_THROW(model.validateContact({6, Eigen::Vector3d(NAN, 0, 0)}), std::invalid_argument);
  // distance to the cylinder surface: on the surface 0, outside positive, inside negative
  EXPECT_NEAR(model.distanceToLinkSurface(6, Eigen::Vector3d(0.065, 0, 0.039)), 0.0, 1e-12);
  EXPECT_NEAR(model.distanceToLinkSurface(6, Eigen::Vector3d(0.085, 0, 0.039)), 0.02, 1e-12);
  EXPECT_NEAR(model.distanceToLinkSurface(6, Eigen::Vector3d(0.055, 0, 0.039)), -0.01, 1e-12);
}

}  // namespace

// Y_load [m, m c] is the gravity torque of a point load on the last link: rnea(q, 0, 0) of a
// Pinocchio copy with the load added, minus the model's g(q). It leaves the state of the last
// computeDynamics call alone (its own Pinocchio workspace): the contact kinematics after it are
// bitwise those before it.
TEST_F(ModelTest, LoadGravityRegressorIsTheGravityOfAPointLoad) {
  const int n = model.n();
  pinocchio::Model pm = model.pinocchio();
  pinocchio::Data pd(pm);
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n);
  double worst = 0.0;
  for (int trial = 0; trial < 50; ++trial) {
    const double m = 0.2 + 0.4 * (trial % 3);
    const Eigen::Vector3d c = randomPoint() - Eigen::Vector3d(0, 0, 0.1);
    pinocchio::Model loaded = pm;
    loaded.inertias[static_cast<std::size_t>(n)] += pinocchio::Inertia(m, c, Eigen::Matrix3d::Zero());
    pinocchio::Data ld(loaded);
    const Eigen::VectorXd q = randomQ(), dq = randomV();
    computeDynamics(model, data, q, dq);
    const ContactPoint cp{6, randomPoint()};
    computeContactKinematics(model, data, cp);
    const Eigen::Vector3d xdot = data.xdot_c, acc = data.dJc_dq;
    computeLoadGravityRegressor(model, data, q);
    const Eigen::VectorXd expected = pinocchio::rnea(loaded, ld, q, zero, zero) - data.g;
    Eigen::Vector4d theta;
    theta << m, m * c;
    worst = std::max(worst, (data.Y_load * theta - expected).cwiseAbs().maxCoeff() / expected.cwiseAbs().maxCoeff());
    computeContactKinematics(model, data, cp);
    ASSERT_EQ(data.xdot_c, xdot);
    ASSERT_EQ(data.dJc_dq, acc);
  }
  EXPECT_LT(worst, 1e-12);
  RecordProperty("worst_relative_error", std::to_string(worst));
}

namespace {

// The LWR4's URDF with its first occurrence of `from` replaced by `to`, in a temporary file.
std::string editedUrdf(const std::string& from, const std::string& to) {
  std::ifstream in(test::lwr4Urdf());
  std::stringstream ss;
  ss << in.rdbuf();
  std::string text = ss.str();
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  text.replace(at, from.size(), to);
  const std::string path = ::testing::TempDir() + "hfvc_edited_" + std::to_string(std::hash<std::string>{}(to)) + ".urdf";
  std::ofstream(path) << text;
  return path;
}

std::string loadError(const std::string& path) {
  try {
    RobotModel::fromUrdf(path);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

}  // namespace

// Physical parameters that load but compute nonsense are errors naming the link and the value
// (found in review: mass="-2.7" loaded, and g reached 1e30).
TEST(ModelPhysics, BadInertiasAndLimitsAreNamedErrors) {
  EXPECT_NE(loadError(editedUrdf("<mass value=\"2.7\"/>", "<mass value=\"-2.7\"/>")).find("mass must be finite and >= 0 kg (got -2.7)"),
            std::string::npos);
  EXPECT_NE(loadError(editedUrdf("lower=\"-2.094395\" upper=\"2.094395\"", "lower=\"2.1\" upper=\"-2.1\""))
                .find("lower position limit must be below the upper (got [2.1, -2.1])"),
            std::string::npos);
  EXPECT_NE(loadError(editedUrdf("effort=\"176\"", "effort=\"0\"")).find("effort limit must be > 0 (got 0)"), std::string::npos);
  EXPECT_EQ(loadError(editedUrdf("velocity=\"1.919862\"", "velocity=\"0\"")), "");  // not given: no speed cap
  EXPECT_NE(loadError(editedUrdf("ixx=\"0.0123075\"", "ixx=\"-0.0123075\"")).find("inertia must be positive semi-definite"),
            std::string::npos);
  EXPECT_EQ(loadError(test::lwr4Urdf()), "");
}

// A value urdfdom cannot read is an error naming it, not a default (found in review: urdfdom
// logs `mass [nan] is not a float` and goes on, and the link loaded with zero mass and inertia).
// A fatal parse error carries urdfdom's reason. The caller's console_bridge handler is in place
// after each load, good or bad, and still gets what is logged; console_bridge's saved previous
// handler (restorePreviousOutputHandler swaps the two) is hfvc's, which is never destroyed.
TEST(ModelPhysics, AValueTheUrdfParserCannotReadIsANamedError) {
  struct Recorder : console_bridge::OutputHandler {
    std::vector<std::string> lines;
    void log(const std::string& text, console_bridge::LogLevel, const char*, int) override { lines.push_back(text); }
  } mine;
  console_bridge::OutputHandler* const before = console_bridge::getOutputHandler();
  console_bridge::useOutputHandler(&mine);
  for (const char* bad : {"nan", "abc", "1e400", "2.7kg"}) {
    const std::string error = loadError(editedUrdf("<mass value=\"2.7\"/>", std::string("<mass value=\"") + bad + "\"/>"));
    EXPECT_NE(error.find(std::string("mass [") + bad + "] is not a float"), std::string::npos) << error;
    EXPECT_NE(error.find("link1"), std::string::npos) << error;
    EXPECT_NE(error.find("hfvc refuses a URDF that urdfdom reports an error in"), std::string::npos) << error;
  }
  const std::string axis = loadError(editedUrdf("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"0 zero 1\"/>"));
  EXPECT_NE(axis.find("cannot parse URDF"), std::string::npos) << axis;
  EXPECT_NE(axis.find("Malformed axis element for joint [a1]"), std::string::npos) << axis;
  EXPECT_EQ(loadError(test::lwr4Urdf()), "");
  EXPECT_EQ(console_bridge::getOutputHandler(), &mine);
  EXPECT_TRUE(mine.lines.empty());  // the parse errors went into the exceptions, not to the caller
  CONSOLE_BRIDGE_logError("after the loads");
  ASSERT_EQ(mine.lines.size(), 1u);
  EXPECT_EQ(mine.lines[0], "after the loads");
  console_bridge::restorePreviousOutputHandler();  // now hfvc's handler: it must be alive
  EXPECT_NE(console_bridge::getOutputHandler(), &mine);
  CONSOLE_BRIDGE_logWarn("hfvc test: printed by hfvc's handler outside a parse");
  console_bridge::restorePreviousOutputHandler();
  EXPECT_EQ(console_bridge::getOutputHandler(), &mine);
  console_bridge::noOutputHandler();  // a caller with no handler keeps none
  EXPECT_NE(loadError(editedUrdf("<mass value=\"2.7\"/>", "<mass value=\"nan\"/>")).find("is not a float"), std::string::npos);
  EXPECT_EQ(console_bridge::getOutputHandler(), nullptr);
  console_bridge::useOutputHandler(before);
  EXPECT_NE(loadError(editedUrdf("<mass value=\"2.7\"/>", "<mass value=\"nan\"/>")).find("is not a float"), std::string::npos);
  EXPECT_EQ(console_bridge::getOutputHandler(), before);
}
