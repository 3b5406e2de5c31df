#include "hfvc/sim/scenario.hpp"

#include "hfvc/common/validation.hpp"

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>

namespace hfvc::sim {
namespace {

// ---------------------------------------------------------------- schema entries
struct Entry {
  ParamSpec spec;
  std::function<void(const YAML::Node&, Scenario&, int n, const std::string& root)> apply;
};

std::string yamlText(const YAML::Node& v) {
  YAML::Emitter e;
  e << YAML::Flow << v;
  return e.c_str();
}

double toNumber(const std::string& key, const YAML::Node& v) {
  if (!v.IsScalar()) throw ConfigError(key + ": must be a number (got " + yamlText(v) + ")");
  try {
    return v.as<double>();
  } catch (const YAML::Exception&) {
    throw ConfigError(key + ": must be a number (got '" + v.Scalar() + "')");
  }
}

void checkRange(const std::string& key, double x, double lo, double hi, bool lo_open, bool hi_open,
                const std::string& unit) {
  const bool ok = std::isfinite(x) && (lo_open ? x > lo : x >= lo) && (hi_open ? x < hi : x <= hi);
  if (!ok) {
    std::ostringstream os;
    os.precision(12);
    os << key << ": must be in " << (lo_open ? "(" : "[") << lo << ", " << hi << (hi_open ? ")" : "]")
       << (unit.empty() ? "" : " " + unit) << " (got " << x << ")";
    throw ConfigError(os.str());
  }
}

std::string rangeText(double lo, double hi, bool lo_open, bool hi_open) {
  std::ostringstream os;
  os << (lo_open ? "(" : "[") << lo << ", " << hi << (hi_open ? ")" : "]");
  return os.str();
}

struct Schema {
  std::vector<Entry> entries;

  void number(const std::string& key, const std::string& unit, const std::string& def, double lo, double hi,
              bool lo_open, bool hi_open, const std::string& doc, std::function<double&(Scenario&)> ref) {
    entries.push_back({{key, "number", unit, def, rangeText(lo, hi, lo_open, hi_open), doc},
                       [=](const YAML::Node& v, Scenario& s, int, const std::string&) {
                         const double x = toNumber(key, v);
                         checkRange(key, x, lo, hi, lo_open, hi_open, unit);
                         ref(s) = x;
                       }});
  }
  void integer(const std::string& key, const std::string& def, long lo, long hi, const std::string& doc,
               std::function<void(Scenario&, long)> set) {
    entries.push_back({{key, "integer", "", def, "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]", doc},
                       [=](const YAML::Node& v, Scenario& s, int, const std::string&) {
                         const double x = toNumber(key, v);
                         if (x != std::floor(x) || x < lo || x > hi)
                           throw ConfigError(key + ": must be an integer in [" + std::to_string(lo) + ", " +
                                             std::to_string(hi) + "] (got " + yamlText(v) + ")");
                         set(s, static_cast<long>(x));
                       }});
  }
  void boolean(const std::string& key, const std::string& def, const std::string& doc,
               std::function<bool&(Scenario&)> ref) {
    entries.push_back({{key, "bool", "", def, "true | false", doc},
                       [=](const YAML::Node& v, Scenario& s, int, const std::string&) {
                         bool b = false;
                         if (!v.IsScalar() || !YAML::convert<bool>::decode(v, b))
                           throw ConfigError(key + ": must be true or false (got " + yamlText(v) + ")");
                         ref(s) = b;
                       }});
  }
  void choice(const std::string& key, const std::string& def, std::vector<std::string> options, const std::string& doc,
              std::function<void(Scenario&, const std::string&)> set) {
    std::string opts;
    for (const auto& o : options) opts += (opts.empty() ? "" : " | ") + o;
    entries.push_back({{key, "string", "", def, opts, doc},
                       [=](const YAML::Node& v, Scenario& s, int, const std::string&) {
                         const std::string x = v.IsScalar() ? v.Scalar() : yamlText(v);
                         if (std::find(options.begin(), options.end(), x) == options.end())
                           throw ConfigError(key + ": must be one of " + opts + " (got '" + x + "')");
                         set(s, x);
                       }});
  }
  // A vector of fixed length N (N > 0), or of the robot's n joints (N = 0: a scalar broadcasts).
  void vector(const std::string& key, int N, const std::string& unit, const std::string& def, double lo, double hi,
              bool lo_open, const std::string& doc, std::function<void(Scenario&, const Eigen::VectorXd&)> set) {
    entries.push_back({{key, N > 0 ? "vector[" + std::to_string(N) + "]" : "vector[n] (or a number for all joints)", unit,
                        def, rangeText(lo, hi, lo_open, false) + " each", doc},
                       [=](const YAML::Node& v, Scenario& s, int n, const std::string&) {
                         const int len = N > 0 ? N : n;
                         Eigen::VectorXd x(len);
                         if (v.IsScalar() && N == 0) {
                           x.setConstant(toNumber(key, v));
                         } else if (v.IsSequence() && static_cast<int>(v.size()) == len) {
                           for (int i = 0; i < len; ++i) x[i] = toNumber(key + "[" + std::to_string(i) + "]", v[i]);
                         } else {
                           throw ConfigError(key + ": must be a list of " + std::to_string(len) + " numbers" +
                                             (N == 0 ? " or one number" : "") + " (got " + yamlText(v) + ")");
                         }
                         for (int i = 0; i < len; ++i)
                           checkRange(key + "[" + std::to_string(i) + "]", x[i], lo, hi, lo_open, false, unit);
                         set(s, x);
                       }});
  }
};

Schema buildSchema() {
  Schema S;
  const double inf = 1e12;
  using V = const Eigen::VectorXd&;
  // ---- scenario
  S.entries.push_back({{"name", "string", "", "scenario", "any", "name printed in tables and figures"},
                       [](const YAML::Node& v, Scenario& s, int, const std::string&) {
                         if (!v.IsScalar()) throw ConfigError("name: must be a text (got " + yamlText(v) + ")");
                         s.name = v.Scalar();
                       }});
  S.number("duration", "s", "12", 0.0, 3600.0, true, false, "simulated time", [](Scenario& s) -> double& { return s.duration; });
  S.entries.push_back({{"robot.urdf", "string", "", "models/lwr4.urdf", "an existing file", "robot description (relative to the repository)"},
                       [](const YAML::Node& v, Scenario& s, int, const std::string& root) {
                         if (!v.IsScalar() || v.Scalar().empty())
                           throw ConfigError("robot.urdf: must be a file name (got " + yamlText(v) + ")");
                         std::filesystem::path p(v.Scalar());
                         if (p.is_relative()) p = std::filesystem::path(root) / p;
                         if (!std::filesystem::exists(p))
                           throw ConfigError("robot.urdf: file does not exist (got '" + p.string() + "')");
                         s.urdf = p.string();
                       }});
  S.vector("robot.armature", 0, "kg m^2", "0", 0.0, 100.0, false,
           "reflected rotor inertia per joint, added to M in both the controller's model and the plant",
           [](Scenario& s, V x) { s.armature = x; });
  S.vector("robot.q0", 0, "rad", "[0, 0.6, 0, -1.2, 0, 0.8, 0]", -M_PI, M_PI, false,
           "initial joint positions (checked against the joint limits)", [](Scenario& s, V x) { s.q0 = x; });
  // ---- controller
  S.number("controller.dt", "s", "0.001", 1e-5, 0.1, false, false, "control period (the paper: 0.005)",
           [](Scenario& s) -> double& { return s.controller.dt; });
  S.vector("controller.observer.K_I", 0, "1/s", "50", 0.0, 1e4, true, "residual gains",
           [](Scenario& s, V x) { s.controller.observer.K_I = x; });
  S.choice("controller.observer.quadrature", "trapezoid", {"trapezoid", "adams_moulton3"}, "quadrature of beta = C^T dq - g",
           [](Scenario& s, const std::string& x) {
             s.controller.observer.quadrature = x == "trapezoid" ? BetaQuadrature::kTrapezoid : BetaQuadrature::kAdamsMoulton3;
           });
  S.choice("controller.observer.torque", "measured", {"measured", "commanded"},
           "residual torque input: link-side sensors, or command + gravity compensation",
           [](Scenario& s, const std::string& x) {
             s.controller.observer_torque = x == "measured" ? ObserverTorque::kMeasured : ObserverTorque::kCommanded;
           });
  S.choice("controller.observer.velocity", "measured", {"measured", "central_difference"},
           "residual momentum from the measured dq, or from a lag-free central difference of q (one sample late)",
           [](Scenario& s, const std::string& x) {
             s.controller.observer_velocity =
                 x == "measured" ? ObserverVelocity::kMeasured : ObserverVelocity::kCentralDifference;
           });
  S.boolean("controller.observer.use_robot_gravity", "true", "use the robot's reported gravity vector in the residual",
            [](Scenario& s) -> bool& { return s.controller.use_robot_gravity; });
  S.number("controller.observer.tare_time", "s", "0.2", 0.0, 60.0, false, false, "bias taring at start-up (0: off)",
           [](Scenario& s) -> double& { return s.controller.tare_time; });
  S.number("controller.estimator.rank_tolerance", "", "1e-6", 0.0, 1.0, true, false, "relative singular-value cut",
           [](Scenario& s) -> double& { return s.controller.estimator.rank_tolerance; });
  S.number("controller.frame.min_force", "N", "0.5", 0.0, 1e3, true, false, "no task frame below this |F_hat|",
           [](Scenario& s) -> double& { return s.controller.frame.min_force; });
  S.number("controller.frame.switch_on", "", "0.99", 0.0, 1.0, true, true, "|w_x| above which the fallback axis is used",
           [](Scenario& s) -> double& { return s.controller.frame.switch_on; });
  S.number("controller.frame.switch_off", "", "0.97", 0.0, 1.0, true, true, "|w_x| below which x is used again (< switch_on)",
           [](Scenario& s) -> double& { return s.controller.frame.switch_off; });
  S.number("controller.control.k_f", "m/(s^2 N)", "5.3", 0.0, 1e3, true, false, "force error gain, eq. (19)",
           [](Scenario& s) -> double& { return s.controller.control.k_f; });
  S.number("controller.control.k_df", "1/s", "18.5", 0.0, 1e4, true, false, "damping along the force, eq. (19)",
           [](Scenario& s) -> double& { return s.controller.control.k_df; });
  S.vector("controller.control.K_nu", 2, "1/s", "[60, 60]", 0.0, 1e4, true, "velocity gains, eq. (20)",
           [](Scenario& s, V x) { s.controller.control.K_nu = x; });
  S.vector("controller.control.K_i", 2, "1/s^2", "[135, 135]", 0.0, 1e6, true, "velocity integral gains, eq. (20)",
           [](Scenario& s, V x) { s.controller.control.K_i = x; });
  S.vector("controller.control.K_N", 0, "1/s", "15", 0.0, 1e4, true, "null-space damping, q0'' = -K_N dq",
           [](Scenario& s, V x) { s.controller.control.K_N = x; });
  S.vector("controller.control.K_PN", 0, "1/s^2", "0", 0.0, 1e4, false,
           "null-space posture gains toward q at engagement, q0'' += K_PN (q_N - q) (0: the paper's law)",
           [](Scenario& s, V x) { s.controller.control.K_PN = x; });
  S.number("controller.control.max_force_speed", "m/s", "0.1", 0.0, 10.0, true, false,
           "bound on the force loop's speed target k_f e_f / k_df along the force",
           [](Scenario& s) -> double& { return s.controller.control.max_force_speed; });
  S.number("controller.control.integral_limit", "m", "0.05", 0.0, 10.0, true, false, "anti-windup clamp of int(nu_d - nu)",
           [](Scenario& s) -> double& { return s.controller.control.integral_limit; });
  S.boolean("controller.control.stiffness.enabled", "true",
            "scale k_f down when the estimated contact stiffness exceeds design_stiffness (extension)",
            [](Scenario& s) -> bool& { return s.controller.control.stiffness.enabled; });
  S.number("controller.control.stiffness.design_stiffness", "N/m", "500", 0.0, 1e6, true, false,
           "contact stiffness k_f was tuned for; above it k_f is scaled by (K_d / K_hat)^2",
           [](Scenario& s) -> double& { return s.controller.control.stiffness.design_stiffness; });
  S.number("controller.control.stiffness.highpass", "rad/s", "6", 0.0, 1e3, true, false,
           "high-pass (applied twice) on y_f and |F_hat| before the stiffness fit",
           [](Scenario& s) -> double& { return s.controller.control.stiffness.highpass; });
  S.number("controller.control.stiffness.window", "s", "0.5", 0.0, 100.0, true, false,
           "forgetting time constant of the stiffness fit",
           [](Scenario& s) -> double& { return s.controller.control.stiffness.window; });
  S.number("controller.control.stiffness.min_excitation", "m", "0.0002", 0.0, 0.1, true, false,
           "RMS of the high-passed y_f needed to update the stiffness estimate",
           [](Scenario& s) -> double& { return s.controller.control.stiffness.min_excitation; });
  S.number("controller.control.stiffness.release_time", "s", "10", 0.0, 1e4, true, false,
           "time constant at which the stiffness estimate may fall back",
           [](Scenario& s) -> double& { return s.controller.control.stiffness.release_time; });
  S.number("controller.control.stiffness.attack_time", "s", "0.2", 0.0, 100.0, true, false,
           "time constant at which the stiffness estimate follows a higher fit",
           [](Scenario& s) -> double& { return s.controller.control.stiffness.attack_time; });
  S.number("controller.control.stiffness.max_force_error", "N", "5", 0.0, 1e3, true, false,
           "the stiffness fit is frozen while |F_d - |F_hat|| exceeds this (pushes, releases)",
           [](Scenario& s) -> double& { return s.controller.control.stiffness.max_force_error; });
  S.number("controller.control.k_if", "m/(s^3 N)", "10", 0.0, 1e4, false, false,
           "integral gain of the force loop (extension; 0: the paper's (19)), scaled with k_f by the stiffness schedule",
           [](Scenario& s) -> double& { return s.controller.control.k_if; });
  S.boolean("controller.robot_compensates_gravity", "true", "the robot adds g(q) to the command (LWR4 FRI)",
            [](Scenario& s) -> bool& { return s.controller.robot_compensates_gravity; });
  S.number("controller.supervisor.engage_force", "N", "5", 0.0, 1e3, true, false, "engage above this |F_hat|",
           [](Scenario& s) -> double& { return s.controller.supervisor.engage_force; });
  S.number("controller.supervisor.engage_time", "s", "0.003", 0.0, 1.0, false, false, "dwell above engage_force",
           [](Scenario& s) -> double& { return s.controller.supervisor.engage_time; });
  S.number("controller.supervisor.release_ratio", "", "0.5", 0.0, 1.0, true, true, "stop below release_ratio * F_d",
           [](Scenario& s) -> double& { return s.controller.supervisor.release_ratio; });
  S.number("controller.supervisor.arm_time", "s", "0.05", 0.0, 10.0, false, false,
           "the force must stay above release level + margin this long to arm the release test",
           [](Scenario& s) -> double& { return s.controller.supervisor.arm_time; });
  S.number("controller.supervisor.release_time", "s", "0.003", 0.0, 1.0, false, false, "dwell below the release level",
           [](Scenario& s) -> double& { return s.controller.supervisor.release_time; });
  S.number("controller.supervisor.max_brake_time", "s", "0.3", 0.0, 10.0, true, false,
           "braking hands over to the posture hold after this long",
           [](Scenario& s) -> double& { return s.controller.supervisor.max_brake_time; });
  S.number("controller.supervisor.max_contact_speed", "m/s", "0.25", 0.0, 10.0, true, false,
           "contact-point speed cap while engaged (ISO 10218-1 reduced speed); above it: stop",
           [](Scenario& s) -> double& { return s.controller.supervisor.max_contact_speed; });
  S.number("controller.supervisor.min_joint_margin", "rad", "0.05", 0.0, 1.0, false, false,
           "while engaged, a joint this close to a limit stops the arm",
           [](Scenario& s) -> double& { return s.controller.supervisor.min_joint_margin; });
  S.number("controller.supervisor.max_joint_speed_ratio", "", "0.8", 0.0, 1.0, true, false,
           "while engaged, a joint faster than this share of its velocity limit stops the arm",
           [](Scenario& s) -> double& { return s.controller.supervisor.max_joint_speed_ratio; });
  S.number("controller.supervisor.camera_timeout", "s", "2", 0.0, 60.0, true, false,
           "while engaged, stop after this long without a camera fix (the latched point is kept until then)",
           [](Scenario& s) -> double& { return s.controller.supervisor.camera_timeout; });
  S.number("controller.max_desired_force", "N", "50", 0.0, 1e4, true, false,
           "cap on F_d (below supervisor.max_force; ISO/TS 15066 hand: 140 N)",
           [](Scenario& s) -> double& { return s.controller.max_desired_force; });
  S.number("controller.min_engage_sigma", "m", "0.05", 0.0, 1.0, true, false,
           "smallest singular value of J_c that may engage",
           [](Scenario& s) -> double& { return s.controller.min_engage_sigma; });
  S.number("controller.input_bounds.position_margin", "rad", "0.5", 0.0, 10.0, false, false,
           "a measured q outside the joint limits by more than this is invalid input (kFault, implausible_input)",
           [](Scenario& s) -> double& { return s.controller.input_bounds.position_margin; });
  S.number("controller.input_bounds.velocity_factor", "", "3", 0.0, 100.0, true, false,
           "a measured |dq_i| above this multiple of the joint's velocity limit is invalid input",
           [](Scenario& s) -> double& { return s.controller.input_bounds.velocity_factor; });
  S.number("controller.input_bounds.torque_factor", "", "3", 0.0, 100.0, true, false,
           "a measured |tau_i| or |g_i| above this multiple of the joint's torque limit is invalid input",
           [](Scenario& s) -> double& { return s.controller.input_bounds.torque_factor; });
  S.integer("controller.contact_fixes", "300", 0, 1000000,
            "camera fixes averaged into the contact point (link frame), also while engaged (0: the paper's single fix latched at engagement)",
            [](Scenario& s, long x) { s.controller.contact_fixes = static_cast<int>(x); });
  S.number("controller.contact_gap", "s", "0.2", 0.0, 60.0, true, false,
           "while not engaged, a camera fix after a longer gap starts a new contact mean",
           [](Scenario& s) -> double& { return s.controller.contact_gap; });
  S.number("controller.supervisor.max_force", "N", "80", 0.0, 1e4, true, false,
           "estimated-force safety threshold while engaged; above it: stop (must exceed engage_force)",
           [](Scenario& s) -> double& { return s.controller.supervisor.max_force; });
  S.number("controller.hold.K_brake", "1/s", "20", 0.0, 1e4, true, false, "braking: ddq = -K_brake dq",
           [](Scenario& s) -> double& { return s.controller.hold.K_brake; });
  S.vector("controller.hold.K_p", 0, "1/s^2", "2500", 0.0, 1e5, true, "posture hold stiffness (idle, hold)",
           [](Scenario& s, V x) { s.controller.hold.K_p = x; });
  S.vector("controller.hold.K_d", 0, "1/s", "100", 0.0, 1e4, true, "posture hold damping (idle, hold)",
           [](Scenario& s, V x) { s.controller.hold.K_d = x; });
  // ---- reference
  S.number("reference.F_d", "N", "15", 0.0, 140.0, true, false, "desired contact force",
           [](Scenario& s) -> double& { return s.reference.F_d; });
  S.choice("reference.type", "constant", {"constant", "circle"}, "nu_d: constant, or the circle of eq. (24)",
           [](Scenario& s, const std::string& x) {
             s.reference.type = x == "constant" ? ReferenceType::kConstant : ReferenceType::kCircle;
           });
  S.vector("reference.nu_d", 2, "m/s", "[0.015, 0.03]", -0.25, 0.25, false, "constant velocity in the (u, v) plane",
           [](Scenario& s, V x) { s.reference.nu_d = x; });
  S.number("reference.radius", "m", "0.12", 0.0, 1.0, true, false, "circle radius rho, eq. (24)",
           [](Scenario& s) -> double& { return s.reference.radius; });
  S.number("reference.period", "s", "10", 0.0, 1e3, true, false, "circle period T, eq. (24)",
           [](Scenario& s) -> double& { return s.reference.period; });
  // ---- plant
  S.integer("plant.substeps", "4", 1, 100, "physics steps per control period",
            [](Scenario& s, long x) { s.plant.substeps = static_cast<int>(x); });
  S.choice("plant.integrator", "rk4", {"rk4", "euler"},
           "RK4 (reference), or MuJoCo's semi-implicit Euler with implicit damping (one model evaluation per step)",
           [](Scenario& s, const std::string& x) {
             s.plant.integrator = x == "rk4" ? Integrator::kRK4 : Integrator::kEuler;
           });
  S.vector("plant.viscous", 0, "N m s/rad", "0", 0.0, 1e3, false, "joint viscous friction",
           [](Scenario& s, V x) { s.plant.viscous = x; });
  S.vector("plant.coulomb", 0, "N m", "0", 0.0, 1e3, false, "joint Coulomb friction",
           [](Scenario& s, V x) { s.plant.coulomb = x; });
  S.number("plant.encoder_resolution", "rad", "0", 0.0, 0.1, false, false, "encoder quantization (0: none)",
           [](Scenario& s) -> double& { return s.plant.encoder_resolution; });
  S.number("plant.encoder_noise", "rad", "0", 0.0, 0.1, false, false, "encoder noise std",
           [](Scenario& s) -> double& { return s.plant.encoder_noise; });
  S.boolean("plant.true_velocity", "false", "report the true dq (ideal) instead of filtered differences",
            [](Scenario& s) -> bool& { return s.plant.true_velocity; });
  S.number("plant.velocity_cutoff", "Hz", "100", 0.0, 1e5, true, false, "cut-off of the velocity filter",
           [](Scenario& s) -> double& { return s.plant.velocity_cutoff; });
  S.number("plant.torque_noise", "N m", "0", 0.0, 100.0, false, false, "joint torque sensor noise std",
           [](Scenario& s) -> double& { return s.plant.torque_noise; });
  S.number("plant.mass_error", "", "0", -0.9, 10.0, false, false, "fractional mass/inertia error on mass_error_links",
           [](Scenario& s) -> double& { return s.plant.mass_error; });
  S.entries.push_back({{"plant.mass_error_links", "list of links", "", "[]", "each in [1, n]", "links that carry mass_error"},
                       [](const YAML::Node& v, Scenario& s, int n, const std::string&) {
                         if (!v.IsSequence())
                           throw ConfigError("plant.mass_error_links: must be a list of link indices (got " + yamlText(v) + ")");
                         s.plant.mass_error_links.clear();
                         for (std::size_t i = 0; i < v.size(); ++i) {
                           const double k = toNumber("plant.mass_error_links[" + std::to_string(i) + "]", v[i]);
                           if (k != std::floor(k) || k < 1 || k > n)
                             throw ConfigError("plant.mass_error_links[" + std::to_string(i) + "]: must be a link in [1, " +
                                               std::to_string(n) + "] (got " + yamlText(v[i]) + ")");
                           s.plant.mass_error_links.push_back(static_cast<int>(k));
                         }
                       }});
  S.number("plant.payload_mass", "kg", "0", 0.0, 100.0, false, false, "unknown payload on the last link",
           [](Scenario& s) -> double& { return s.plant.payload_mass; });
  S.vector("plant.payload_com", 3, "m", "[0, 0, 0.05]", -1.0, 1.0, false, "payload position in the last link's frame",
           [](Scenario& s, V x) { s.plant.payload_com = x; });
  S.integer("plant.seed", "1", 0, 4294967295L, "sensor noise seed", [](Scenario& s, long x) { s.plant.seed = static_cast<unsigned>(x); });
  // ---- human
  S.integer("human.link", "6", 1, 1000, "link the hand touches", [](Scenario& s, long x) { s.touch.link = static_cast<int>(x); });
  S.vector("human.point", 3, "m", "[0, -0.065, 0.04]", -2.0, 2.0, false, "touch point in the link's frame (on its surface)",
           [](Scenario& s, V x) { s.touch.p_link = x; });
  S.vector("human.direction", 3, "", "[0, 1, 0]", -1e3, 1e3, false, "push direction (force on the robot), world; normalized",
           [](Scenario& s, V x) { s.human.direction = x; });
  S.number("human.stiffness", "N/m", "500", 50.0, 1e4, false, false, "hand stiffness",
           [](Scenario& s) -> double& { return s.human.stiffness; });
  S.number("human.damping", "N s/m", "10", 0.0, 200.0, false, false, "hand damping",
           [](Scenario& s) -> double& { return s.human.damping; });
  S.number("human.tangential_stiffness", "N/m", "50", 0.0, 1e4, false, false, "drag of the lagging hand",
           [](Scenario& s) -> double& { return s.human.tangential_stiffness; });
  S.number("human.friction", "", "0.5", 0.0, 2.0, false, false, "tangential force cap / normal force",
           [](Scenario& s) -> double& { return s.human.friction; });
  S.number("human.tangential_lag", "s", "0.1", 0.0, 10.0, true, false, "lag of the hand following the point",
           [](Scenario& s) -> double& { return s.human.tangential_lag; });
  S.number("human.t_approach", "s", "0.3", 0.0, inf, false, false, "the hand starts approaching",
           [](Scenario& s) -> double& { return s.human.t_approach; });
  S.number("human.approach_time", "s", "0.4", 0.0, 100.0, true, false, "duration of the approach",
           [](Scenario& s) -> double& { return s.human.approach_time; });
  S.number("human.approach_gap", "m", "0.03", 0.0, 1.0, true, false, "starting gap",
           [](Scenario& s) -> double& { return s.human.approach_gap; });
  S.number("human.push_force", "N", "10", 0.0, 200.0, true, false, "force the hand presses with at the end of the push",
           [](Scenario& s) -> double& { return s.human.push_force; });
  S.number("human.push_time", "s", "0.3", 0.0, 100.0, true, false, "duration of the push",
           [](Scenario& s) -> double& { return s.human.push_time; });
  S.number("human.t_extra_push", "s", "10", 0.0, inf, false, false, "start of the sudden extra push (metrics end here)",
           [](Scenario& s) -> double& { return s.human.t_extra_push; });
  S.number("human.extra_push_depth", "m", "0.03", 0.0, 0.2, false, false, "added indentation",
           [](Scenario& s) -> double& { return s.human.extra_push_depth; });
  S.number("human.extra_push_time", "s", "0.15", 0.0, 100.0, true, false, "duration of the extra push",
           [](Scenario& s) -> double& { return s.human.extra_push_time; });
  S.integer("human.extra_pushes", "1", 1, 10, "number of extra pushes, each extra_push_depth deeper",
            [](Scenario& s, long x) { s.human.extra_pushes = static_cast<int>(x); });
  S.number("human.extra_push_interval", "s", "0.5", 0.0, 100.0, true, false, "between the starts of the extra pushes",
           [](Scenario& s) -> double& { return s.human.extra_push_interval; });
  S.number("human.t_release", "s", "11", 0.0, inf, false, false, "start of the release (after the extra push)",
           [](Scenario& s) -> double& { return s.human.t_release; });
  S.number("human.release_time", "s", "0.05", 0.0, 100.0, true, false, "duration of the withdrawal",
           [](Scenario& s) -> double& { return s.human.release_time; });
  S.number("human.release_distance", "m", "0.1", 0.0, 1.0, true, false, "withdrawal past the surface",
           [](Scenario& s) -> double& { return s.human.release_distance; });
  S.number("human.direction_wander", "deg", "2", 0.0, 30.0, false, false, "slow wander of the push direction",
           [](Scenario& s) -> double& { return s.human.direction_wander; });
  S.number("human.wander_frequency", "Hz", "0.15", 0.0, 100.0, false, false, "frequency of the wander",
           [](Scenario& s) -> double& { return s.human.wander_frequency; });
  S.number("human.tremor_amplitude", "m", "0.0003", 0.0, 0.01, false, false, "physiological tremor along the push",
           [](Scenario& s) -> double& { return s.human.tremor_amplitude; });
  S.number("human.tremor_frequency", "Hz", "9", 0.0, 100.0, false, false, "tremor frequency",
           [](Scenario& s) -> double& { return s.human.tremor_frequency; });
  S.integer("human.seed", "2", 0, 4294967295L, "seed of the wander phase", [](Scenario& s, long x) { s.human.seed = static_cast<unsigned>(x); });
  // ---- camera
  S.number("camera.rate", "Hz", "30", 0.0, 1000.0, true, false, "frame rate",
           [](Scenario& s) -> double& { return s.camera.rate; });
  S.number("camera.latency", "s", "0.05", 0.0, 1.0, false, false, "capture-to-delivery delay",
           [](Scenario& s) -> double& { return s.camera.latency; });
  S.vector("camera.position", 3, "m", "[3.2, 0, 1.0]", -100.0, 100.0, false, "camera position, world",
           [](Scenario& s, V x) { s.camera.position = x; });
  S.vector("camera.look_at", 3, "m", "[0, 0, 0.8]", -100.0, 100.0, false, "point on the optical axis, world",
           [](Scenario& s, V x) { s.camera.look_at = x; });
  S.boolean("camera.noise", "true", "Kinect-like depth and lateral noise", [](Scenario& s) -> bool& { return s.camera.noise; });
  S.number("camera.lateral_noise_px", "px", "0.8", 0.0, 100.0, false, false, "lateral noise",
           [](Scenario& s) -> double& { return s.camera.lateral_noise_px; });
  S.integer("camera.seed", "3", 0, 4294967295L, "camera noise seed", [](Scenario& s, long x) { s.camera.seed = static_cast<unsigned>(x); });
  S.number("camera.dropout_start", "s", "0", 0.0, 1e6, false, false, "start of a localization dropout (fault injection)",
           [](Scenario& s) -> double& { return s.camera.dropout_start; });
  S.number("camera.dropout_duration", "s", "0", 0.0, 1e6, false, false, "no camera frames for this long (0: none)",
           [](Scenario& s) -> double& { return s.camera.dropout_duration; });
  // ---- faults (injected by the runner; docs/safety.md)
  S.number("faults.period_jitter", "", "0", 0.0, 0.5, false, true, "actual period = dt (1 + U(-j, j))",
           [](Scenario& s) -> double& { return s.faults.period_jitter; });
  S.integer("faults.miss_every", "0", 0, 1000000, "every k-th cycle the controller is skipped (0: never)",
            [](Scenario& s, long x) { s.faults.miss_every = static_cast<int>(x); });
  S.number("faults.nan_dq_at", "s", "-1", -1.0, 1e6, false, false, "dq_1 is NaN for one cycle at this time (< 0: never)",
           [](Scenario& s) -> double& { return s.faults.nan_dq_at; });
  S.integer("faults.seed", "4", 0, 4294967295L, "jitter seed", [](Scenario& s, long x) { s.faults.seed = static_cast<unsigned>(x); });
  S.number("localization.max_distance", "m", "0.05", 0.0, 1.0, true, false, "reject camera points farther from the robot",
           [](Scenario& s) -> double& { return s.localization.max_distance; });
  S.integer("log.decimation", "1", 1, 1000, "log every k-th control cycle", [](Scenario& s, long x) { s.log_decimation = static_cast<int>(x); });
  return S;
}

const Schema& schema() {
  static const Schema s = buildSchema();
  return s;
}

/// A key as found in the file, with the line it is on (1-based).
struct Found {
  YAML::Node node;
  int line = 0;
};

// Flattens nested maps to dotted keys. A key given twice, literally (two `duration:`) or as a
// nested and a dotted spelling (`reference: {nu_d: ...}` and `reference.nu_d:`), is an error
// naming the key and both lines: YAML itself would keep only one of them, silently.
void flatten(const YAML::Node& node, const std::string& prefix, std::map<std::string, Found>& out) {
  if (node.IsMap()) {
    std::map<std::string, int> here;  // keys of this map and their lines: a section given twice too
    for (const auto& kv : node) {
      if (kv.first.IsScalar()) {
        const std::string k = kv.first.Scalar();
        const int line = kv.first.Mark().line + 1;
        if (const auto it = here.find(k); it != here.end())
          throw ConfigError((prefix.empty() ? k : prefix + "." + k) + ": given twice, on line " +
                            std::to_string(it->second) + " and on line " + std::to_string(line));
        here[k] = line;
      }
      if (!kv.first.IsScalar()) throw ConfigError((prefix.empty() ? "" : prefix + ": ") + "a key must be a name (got " + yamlText(kv.first) + ")");
      const std::string k = kv.first.Scalar();
      const std::string key = prefix.empty() ? k : prefix + "." + k;
      const int line = kv.first.Mark().line + 1;
      if (kv.second.IsMap()) {
        flatten(kv.second, key, out);
        continue;
      }
      if (const auto it = out.find(key); it != out.end())
        throw ConfigError(key + ": given twice, on line " + std::to_string(it->second.line) + " and on line " +
                          std::to_string(line));
      // a nested spelling of a key that is also given as a whole section, or vice versa
      for (const auto& [other, f] : out)
        if (other.rfind(key + ".", 0) == 0 || key.rfind(other + ".", 0) == 0)
          throw ConfigError(key + ": conflicts with " + other + " (line " + std::to_string(f.line) + ") on line " +
                            std::to_string(line));
      out[key] = {kv.second, line};
    }
  } else if (!prefix.empty()) {
    out[prefix] = {node, node.Mark().line + 1};
  }
}

// Keys that existed once, with what replaced them.
const std::map<std::string, std::string>& removedKeys() {
  static const std::map<std::string, std::string> m = {
      {"controller.control.use_frame_rate",
       "removed: the R_t' term of a noisy frame stopped the arm, and is neglected as in the paper (docs/method.md#frame-rate)"},
  };
  return m;
}

}  // namespace

const std::vector<ParamSpec>& scenarioSchema() {
  static const std::vector<ParamSpec> specs = [] {
    std::vector<ParamSpec> v;
    for (const auto& e : schema().entries) v.push_back(e.spec);
    return v;
  }();
  return specs;
}

Scenario loadScenario(const std::string& yaml_path, const std::vector<std::pair<std::string, std::string>>& overrides,
                      const std::string& repo_root) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(yaml_path);
    // a second document would be ignored by LoadFile: refuse it (a '---' or '...' line after
    // content; yaml-cpp's LoadAll is not used, it can exhaust memory on broken input)
    std::ifstream in(yaml_path);
    std::string line;
    bool content = false, ended = false;
    int number = 0;
    while (std::getline(in, line)) {
      ++number;
      auto starts = [&](const char* m) {
        return line.rfind(m, 0) == 0 && (line.size() == 3 || line[3] == ' ' || line[3] == '\t' || line[3] == '\r');
      };
      const auto first = line.find_first_not_of(" \t\r");
      const bool blank = first == std::string::npos || line[first] == '#';
      if ((starts("---") && content) || (ended && !blank && !starts("...")))
        throw ConfigError("scenario: '" + yaml_path + "' holds a second YAML document (line " + std::to_string(number) +
                          "); a scenario is one document");
      if (starts("...")) ended = true;
      else if (!blank && !starts("---")) content = true;
    }
  } catch (const YAML::BadFile&) {
    throw ConfigError("scenario: cannot open '" + yaml_path + "'");
  } catch (const YAML::Exception& e) {
    throw ConfigError("scenario: '" + yaml_path + "' is not valid YAML: " + e.what());
  }
  if (!root || root.IsNull() || (root.IsMap() && root.size() == 0))
    throw ConfigError("scenario: '" + yaml_path + "' is empty; a scenario names at least its robot and its task "
                      "(start from one in experiments/)");
  if (!root.IsMap()) throw ConfigError("scenario: '" + yaml_path + "' must be a mapping of keys");
  std::map<std::string, Found> found;
  flatten(root, "", found);
  std::map<std::string, YAML::Node> values;
  for (const auto& [key, f] : found) values[key] = f.node;
  for (const auto& [key, text] : overrides) {
    try {
      values[key] = YAML::Load(text);
    } catch (const YAML::Exception& e) {
      throw ConfigError(key + ": --set value is not valid YAML ('" + text + "')");
    }
  }
  std::set<std::string> known;
  for (const auto& e : schema().entries) known.insert(e.spec.key);
  for (const auto& [key, node] : values) {
    (void)node;
    if (const auto r = removedKeys().find(key); r != removedKeys().end()) throw ConfigError(key + ": " + r->second);
    if (!known.count(key)) {
      std::string hint;
      const std::string section = key.substr(0, key.rfind('.') == std::string::npos ? 0 : key.rfind('.'));
      for (const auto& k : known)
        if (!section.empty() && k.rfind(section + ".", 0) == 0) hint += (hint.empty() ? "" : ", ") + k.substr(section.size() + 1);
      throw ConfigError(key + ": unknown key" + (hint.empty() ? "" : " (keys under '" + section + "': " + hint + ")"));
    }
  }

  Scenario s;
  s.controller = PipelineParams::defaults(7);
  auto nodeFor = [&](const Entry& e) { return values.count(e.spec.key) ? values[e.spec.key] : YAML::Load(e.spec.default_value); };
  // the robot first: vectors of n depend on it
  int n = 7;
  for (const auto& e : schema().entries)
    if (e.spec.key == "robot.urdf") e.apply(nodeFor(e), s, n, repo_root);
  const RobotModel model = RobotModel::fromUrdf(s.urdf);
  n = model.n();
  s.controller = PipelineParams::defaults(n);
  for (const auto& e : schema().entries) e.apply(nodeFor(e), s, n, repo_root);

  // cross-checks that need the robot or several keys
  for (int i = 0; i < n; ++i)
    if (s.q0[i] < model.positionLower()[i] || s.q0[i] > model.positionUpper()[i])
      throw ConfigError("robot.q0[" + std::to_string(i) + "]: must be within the joint limits [" +
                        std::to_string(model.positionLower()[i]) + ", " + std::to_string(model.positionUpper()[i]) +
                        "] rad (got " + std::to_string(s.q0[i]) + ")");
  if (s.touch.link > n)
    throw ConfigError("human.link: must be in [1, " + std::to_string(n) + "] (got " + std::to_string(s.touch.link) + ")");
  try {
    model.validateContact(s.touch, 0.01);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(std::string("human.point: ") + e.what());
  }
  if (s.controller.frame.switch_off >= s.controller.frame.switch_on)
    throw ConfigError("controller.frame.switch_off: must be below controller.frame.switch_on (got " +
                      std::to_string(s.controller.frame.switch_off) + " >= " + std::to_string(s.controller.frame.switch_on) + ")");
  const auto& h = s.human;
  if (h.t_extra_push < h.t_approach + h.approach_time + h.push_time)
    throw ConfigError("human.t_extra_push: must come after the push ends at t_approach + approach_time + push_time = " +
                      std::to_string(h.t_approach + h.approach_time + h.push_time) + " s (got " + std::to_string(h.t_extra_push) + ")");
  if (h.t_release <= h.t_extra_push)
    throw ConfigError("human.t_release: must be after human.t_extra_push = " + std::to_string(h.t_extra_push) +
                      " s (got " + std::to_string(h.t_release) + ")");
  if (h.t_extra_push + (h.extra_pushes - 1) * h.extra_push_interval >= h.t_release)
    throw ConfigError("human.extra_pushes: the last extra push starts at " +
                      std::to_string(h.t_extra_push + (h.extra_pushes - 1) * h.extra_push_interval) +
                      " s, after human.t_release = " + std::to_string(h.t_release) + " s");
  if (s.reference.F_d > s.controller.max_desired_force)
    throw ConfigError("reference.F_d: must be in (0, " + std::to_string(s.controller.max_desired_force) +
                      "] N, the cap controller.max_desired_force (got " + std::to_string(s.reference.F_d) + ")");
  if (s.duration <= h.t_release)
    throw ConfigError("duration: must be longer than human.t_release = " + std::to_string(h.t_release) + " s (got " +
                      std::to_string(s.duration) + ")");
  s.plant.control_dt = s.controller.dt;
  s.localization.dt = s.controller.dt;
  // the stages' own checks (same ranges; names are the stage keys)
  s.controller.validate(n);
  s.plant.validate(n);
  s.human.validate();
  s.camera.validate();
  s.localization.validate(n);
  return s;
}

}  // namespace hfvc::sim
