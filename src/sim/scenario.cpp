#include "hfvc/sim/scenario.hpp"

#include "hfvc/common/validation.hpp"
#include "hfvc/localization/proprioceptive_localizer.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>

namespace hfvc::sim {
namespace {

// ---------------------------------------------------------------- schema entries
// A key: its row in `hfvc params`, how a YAML value is applied to a Scenario, and how the
// current value is shown (the default column is shown from a default Scenario: the defaults
// are the structs' own, and a key absent from the file leaves the struct's value).
struct Entry {
  ParamSpec spec;
  std::function<void(const YAML::Node&, Scenario&, int n, const std::string& root)> apply;
  std::function<std::string(const Scenario&)> show;
};

std::string yamlText(const YAML::Node& v) {
  YAML::Emitter e;
  e << YAML::Flow << v;
  return e.c_str();
}

std::string numberText(double x) {
  std::ostringstream os;
  os.precision(12);
  os << x;
  return os.str();
}

std::string vectorText(const Eigen::Ref<const Eigen::VectorXd>& x, bool per_joint) {
  if (x.size() == 0) return "0";
  if (per_joint && (x.array() == x[0]).all()) return numberText(x[0]);  // a number for all joints
  std::string t = "[";
  for (Eigen::Index i = 0; i < x.size(); ++i) t += (i ? ", " : "") + numberText(x[i]);
  return t + "]";
}

double toNumber(const std::string& key, const YAML::Node& v) {
  if (!v.IsScalar()) throw ConfigError(key + ": must be a number (got " + yamlText(v) + ")");
  try {
    return v.as<double>();
  } catch (const YAML::Exception&) {
    throw ConfigError(key + ": must be a number (got '" + v.Scalar() + "')");
  }
}

bool toBool(const std::string& key, const YAML::Node& v) {
  bool b = false;
  if (!v.IsScalar() || !YAML::convert<bool>::decode(v, b))
    throw ConfigError(key + ": must be true or false (got " + yamlText(v) + ")");
  return b;
}

/// A vector of `len` numbers, each in spec's range; a per-joint one also takes one number.
Eigen::VectorXd toVector(const std::string& key, const YAML::Node& v, int len, bool per_joint, const FieldSpec& spec) {
  Eigen::VectorXd x(len);
  if (v.IsScalar() && per_joint) {
    x.setConstant(toNumber(key, v));
  } else if (v.IsSequence() && static_cast<int>(v.size()) == len) {
    for (int i = 0; i < len; ++i) x[i] = toNumber(key + "[" + std::to_string(i) + "]", v[i]);
  } else {
    throw ConfigError(key + ": must be a list of " + std::to_string(len) + " numbers" + (per_joint ? " or one number" : "") +
                      " (got " + yamlText(v) + ")");
  }
  checkVector(key, x, spec, len);
  return x;
}

template <class F>
std::string typeName() {
  if constexpr (std::is_same_v<F, bool>) return "bool";
  else if constexpr (std::is_integral_v<F>) return "integer";
  else if constexpr (std::is_floating_point_v<F>) return "number";
  else if constexpr (F::SizeAtCompileTime == Eigen::Dynamic) return "vector[n] (or a number for all joints)";
  else return "vector[" + std::to_string(F::SizeAtCompileTime) + "]";
}

template <class F>
std::string rangeOf(const FieldSpec& spec) {
  if constexpr (std::is_same_v<F, bool>) return "true | false";
  else if constexpr (std::is_arithmetic_v<F>) return spec.range.text();
  else return spec.range.text() + " each";
}

struct Schema {
  std::vector<Entry> entries;
  void add(ParamSpec spec, decltype(Entry::apply) apply, decltype(Entry::show) show) {
    entries.push_back({std::move(spec), std::move(apply), std::move(show)});
  }
};

// One key: its FieldSpec and an accessor. The scenario's own keys call it directly, the
// library's through SchemaBuilder.
template <class F>
void field(Schema& S, const std::string& key, const FieldSpec& spec, std::function<F&(Scenario&)> ref) {
  const std::string k = key;
  S.add({k, typeName<F>(), spec.unit, "", rangeOf<F>(spec), spec.doc},
        [=](const YAML::Node& v, Scenario& s, int n, const std::string&) {
          F& x = ref(s);
          if constexpr (std::is_same_v<F, bool>) {
            x = toBool(k, v);
          } else if constexpr (std::is_integral_v<F>) {
            const double d = toNumber(k, v);
            checkInteger(k, d, spec);
            x = static_cast<F>(d);
          } else if constexpr (std::is_floating_point_v<F>) {
            const double d = toNumber(k, v);
            checkNumber(k, d, spec);
            x = d;
          } else {
            constexpr bool per_joint = F::SizeAtCompileTime == Eigen::Dynamic;
            x = toVector(k, v, per_joint ? n : static_cast<int>(F::SizeAtCompileTime), per_joint, spec);
          }
        },
        [=](const Scenario& s) {
          const F& x = ref(const_cast<Scenario&>(s));
          if constexpr (std::is_same_v<F, bool>) return std::string(x ? "true" : "false");
          else if constexpr (std::is_arithmetic_v<F>) return numberText(static_cast<double>(x));
          else return vectorText(x, F::SizeAtCompileTime == Eigen::Dynamic);
        });
}

template <class E>
void choice(Schema& S, const std::string& key, const char* doc, std::vector<Choice<E>> opts,
            std::function<E&(Scenario&)> ref) {
  S.add({key, "string", "", "", choiceList(std::span<const Choice<E>>(opts)), doc},
        [=](const YAML::Node& v, Scenario& s, int, const std::string&) {
          const std::string x = v.IsScalar() ? v.Scalar() : yamlText(v);
          for (const auto& o : opts)
            if (x == o.name) {
              ref(s) = o.value;
              return;
            }
          throw ConfigError(key + ": must be one of " + choiceList(std::span<const Choice<E>>(opts)) + " (got '" + x + "')");
        },
        [=](const Scenario& s) { return std::string(choiceName(std::span<const Choice<E>>(opts), ref(const_cast<Scenario&>(s)))); });
}

/// Adds one entry per field of a described struct T (common/params.hpp), reached from the
/// Scenario by `get`; keys are prefix + the field's path. Each entry is field() or choice()
/// above, with the accessor composed of `get` and the member.
template <class T>
class SchemaBuilder {
 public:
  using Get = std::function<T&(Scenario&)>;
  SchemaBuilder(Schema& schema, std::string prefix, Get get) : S_(schema), prefix_(std::move(prefix)), get_(std::move(get)) {}

  template <class F>
  void operator()(F T::*m, const FieldSpec& spec) const {
    const Get get = get_;
    field<F>(S_, prefix_ + spec.name, spec, [get, m](Scenario& s) -> F& { return get(s).*m; });
  }
  template <class E>
  void operator()(E T::*m, const FieldSpec& spec, std::span<const Choice<E>> options) const {
    const Get get = get_;
    choice<E>(S_, prefix_ + spec.name, spec.doc, {options.begin(), options.end()},
              [get, m](Scenario& s) -> E& { return get(s).*m; });
  }
  template <class Sub>
  void group(Sub T::*m, const char* name) const {
    const Get get = get_;
    // the Pipeline's localization settings sit beside the camera localizer's, under localization.
    std::string at = prefix_ + name + ".";
    if (at == "controller.localization.") at = "localization.";
    SchemaBuilder<Sub> sub(S_, at, [get, m](Scenario& s) -> Sub& { return get(s).*m; });
    Sub::describe(sub);
  }
  template <class Check>
  void rule(const char*, Check) const {}  // checked after loading, by validateParams

 private:
  Schema& S_;
  std::string prefix_;
  Get get_;
};

#define HFVC_REF(T, expr) std::function<T&(Scenario&)>([](Scenario& s) -> T& { return expr; })

using V3 = Eigen::Vector3d;
using VX = Eigen::VectorXd;
constexpr double inf = 1e12;  // no upper bound

// name, duration, dt and the robot
void scenarioKeys(Schema& S) {
  // ---- the scenario
  S.add({"name", "string", "", "", "any", "name printed in tables and figures"},
        [](const YAML::Node& v, Scenario& s, int, const std::string&) {
          if (!v.IsScalar()) throw ConfigError("name: must be a text (got " + yamlText(v) + ")");
          s.name = v.Scalar();
        },
        [](const Scenario& s) { return s.name; });
  field(S, "duration", {"", "s", above(0, 3600), "simulated time"}, HFVC_REF(double, s.duration));
  field(S, "dt", {"", "s", within(1e-5, 0.1), "control period, handed to the Pipeline, the plant and the localizer (the paper: 0.005)"},
        HFVC_REF(double, s.dt));
  S.add({"robot.urdf", "string", "", "", "an existing file", "robot description; a relative path is looked up beside the scenario file, then in the repository (models/...)"},
        [](const YAML::Node& v, Scenario& s, int, const std::string& root) {
          if (!v.IsScalar() || v.Scalar().empty()) throw ConfigError("robot.urdf: must be a file name (got " + yamlText(v) + ")");
          std::filesystem::path p(v.Scalar());
          if (p.is_relative()) p = std::filesystem::path(root) / p;
          if (!std::filesystem::is_regular_file(p))
            throw ConfigError("robot.urdf: must be an existing file (got '" + p.string() + "'" +
                              (std::filesystem::exists(p) ? ", which is not a regular file)" : ", which does not exist)"));
          s.urdf = p.string();
        },
        [](const Scenario& s) { return s.urdf; });
  field(S, "robot.armature", {"", "kg m^2", within(0, 100), "reflected rotor inertia per joint, added to M in both the controller's model and the plant"},
        HFVC_REF(VX, s.armature));
  field(S, "robot.q0", {"", "rad", within(-M_PI, M_PI), "initial joint positions (checked against the joint limits; required unless the robot has 7 joints)"},
        HFVC_REF(VX, s.q0));
}

// the library's parameters, generated from their descriptions (common/params.hpp)
void libraryKeys(Schema& S) {
  // ---- the library's parameters: generated from their descriptions (common/params.hpp)
  {
    SchemaBuilder<PipelineParams> controller(S, "controller.", [](Scenario& s) -> PipelineParams& { return s.controller; });
    PipelineParams::describe(controller);
    SchemaBuilder<LocalizerParams> localization(S, "localization.", [](Scenario& s) -> LocalizerParams& { return s.localization; });
    LocalizerParams::describe(localization);
  }
}

// the desired force and velocity
void referenceKeys(Schema& S) {
  // ---- reference
  field(S, "reference.F_d", {"", "N", above(0, 140), "desired contact force"}, HFVC_REF(double, s.reference.F_d));
  choice<ReferenceType>(S, "reference.type", "nu_d: constant, or the circle of eq. (24)",
                        {{"constant", ReferenceType::kConstant}, {"circle", ReferenceType::kCircle}}, HFVC_REF(ReferenceType, s.reference.type));
  field(S, "reference.nu_d", {"", "m/s", within(-0.25, 0.25), "constant velocity in the (u, v) plane"}, HFVC_REF(Eigen::Vector2d, s.reference.nu_d));
  field(S, "reference.radius", {"", "m", above(0, 1), "circle radius rho, eq. (24)"}, HFVC_REF(double, s.reference.radius));
  field(S, "reference.period", {"", "s", above(0, 1e3), "circle period T, eq. (24)"}, HFVC_REF(double, s.reference.period));
}

// the simulated robot's imperfections
void plantKeys(Schema& S) {
  // ---- plant
  field(S, "plant.substeps", {"", "", within(1, 100), "physics steps per control period"}, HFVC_REF(int, s.plant.substeps));
  choice<Integrator>(S, "plant.integrator", "RK4 (reference), or MuJoCo's semi-implicit Euler with implicit damping (one model evaluation per step)",
                     {{"rk4", Integrator::kRK4}, {"euler", Integrator::kEuler}}, HFVC_REF(Integrator, s.plant.integrator));
  field(S, "plant.viscous", {"", "N m s/rad", within(0, 1e3), "joint viscous friction"}, HFVC_REF(VX, s.plant.viscous));
  field(S, "plant.coulomb", {"", "N m", within(0, 1e3), "joint Coulomb friction"}, HFVC_REF(VX, s.plant.coulomb));
  field(S, "plant.encoder_resolution", {"", "rad", within(0, 0.1), "encoder quantization (0: none)"}, HFVC_REF(double, s.plant.encoder_resolution));
  field(S, "plant.encoder_noise", {"", "rad", within(0, 0.1), "encoder noise std"}, HFVC_REF(double, s.plant.encoder_noise));
  field(S, "plant.true_velocity", {"", "", {}, "report the true dq (ideal) instead of filtered differences"}, HFVC_REF(bool, s.plant.true_velocity));
  field(S, "plant.velocity_cutoff", {"", "Hz", above(0, 1e5), "cut-off of the velocity filter"}, HFVC_REF(double, s.plant.velocity_cutoff));
  field(S, "plant.torque_noise", {"", "N m", within(0, 100), "joint torque sensor noise std"}, HFVC_REF(double, s.plant.torque_noise));
  field(S, "plant.mass_error", {"", "", within(-0.9, 10), "fractional mass/inertia error on mass_error_links"}, HFVC_REF(double, s.plant.mass_error));
  S.add({"plant.mass_error_links", "list of links", "", "", "each in [1, n]", "links that carry mass_error"},
        [](const YAML::Node& v, Scenario& s, int n, const std::string&) {
          if (!v.IsSequence()) throw ConfigError("plant.mass_error_links: must be a list of link indices (got " + yamlText(v) + ")");
          s.plant.mass_error_links.clear();
          for (std::size_t i = 0; i < v.size(); ++i) {
            const std::string key = "plant.mass_error_links[" + std::to_string(i) + "]";
            const double k = toNumber(key, v[i]);
            checkInteger(key, k, {"", "", within(1, n), ""});
            s.plant.mass_error_links.push_back(static_cast<int>(k));
          }
        },
        [](const Scenario& s) {
          std::string t = "[";
          for (std::size_t i = 0; i < s.plant.mass_error_links.size(); ++i) t += (i ? ", " : "") + std::to_string(s.plant.mass_error_links[i]);
          return t + "]";
        });
  field(S, "plant.payload_mass", {"", "kg", within(0, 100), "unknown payload on the last link"}, HFVC_REF(double, s.plant.payload_mass));
  field(S, "plant.payload_com", {"", "m", within(-1, 1), "payload position in the last link's frame"}, HFVC_REF(V3, s.plant.payload_com));
  field(S, "plant.seed", {"", "", within(0, 4294967295.0), "sensor noise seed"}, HFVC_REF(unsigned, s.plant.seed));
}

// the human partner
void humanKeys(Schema& S) {
  // ---- human
  field(S, "human.link", {"", "", within(1, 1000), "link the hand touches"}, HFVC_REF(int, s.touch.link));
  field(S, "human.point", {"", "m", within(-2, 2), "touch point in the link's frame (on its surface)"}, HFVC_REF(V3, s.touch.p_link));
  field(S, "human.slide", {"", "m", within(-0.5, 0.5), "the hand slides on the link by this much (link frame; the end must be on the surface too; fault injection)"}, HFVC_REF(V3, s.slide));
  field(S, "human.slide_start", {"", "s", within(0, 1e6), "start of the slide"}, HFVC_REF(double, s.slide_start));
  field(S, "human.slide_time", {"", "s", above(0, 1e3), "duration of the slide, at constant speed"}, HFVC_REF(double, s.slide_time));
  field(S, "human.direction", {"", "", within(-1e3, 1e3), "push direction (force on the robot), world; normalized"}, HFVC_REF(V3, s.human.direction));
  field(S, "human.stiffness", {"", "N/m", within(50, 1e4), "hand stiffness"}, HFVC_REF(double, s.human.stiffness));
  field(S, "human.damping", {"", "N s/m", within(0, 200), "hand damping"}, HFVC_REF(double, s.human.damping));
  field(S, "human.tangential_stiffness", {"", "N/m", within(0, 1e4), "drag of the lagging hand"}, HFVC_REF(double, s.human.tangential_stiffness));
  field(S, "human.friction", {"", "", within(0, 2), "tangential force cap / normal force"}, HFVC_REF(double, s.human.friction));
  field(S, "human.tangential_lag", {"", "s", above(0, 10), "lag of the hand following the point"}, HFVC_REF(double, s.human.tangential_lag));
  field(S, "human.t_approach", {"", "s", within(0, inf), "the hand starts approaching"}, HFVC_REF(double, s.human.t_approach));
  field(S, "human.approach_time", {"", "s", above(0, 100), "duration of the approach"}, HFVC_REF(double, s.human.approach_time));
  field(S, "human.approach_gap", {"", "m", above(0, 1), "starting gap"}, HFVC_REF(double, s.human.approach_gap));
  field(S, "human.push_force", {"", "N", above(0, 200), "force the hand presses with at the end of the push"}, HFVC_REF(double, s.human.push_force));
  field(S, "human.push_time", {"", "s", above(0, 100), "duration of the push"}, HFVC_REF(double, s.human.push_time));
  field(S, "human.t_extra_push", {"", "s", within(0, inf), "start of the sudden extra push (metrics end here)"}, HFVC_REF(double, s.human.t_extra_push));
  field(S, "human.extra_push_depth", {"", "m", within(0, 0.2), "added indentation"}, HFVC_REF(double, s.human.extra_push_depth));
  field(S, "human.extra_push_time", {"", "s", above(0, 100), "duration of the extra push"}, HFVC_REF(double, s.human.extra_push_time));
  field(S, "human.extra_pushes", {"", "", within(1, 10), "number of extra pushes, each extra_push_depth deeper"}, HFVC_REF(int, s.human.extra_pushes));
  field(S, "human.extra_push_interval", {"", "s", above(0, 100), "between the starts of the extra pushes"}, HFVC_REF(double, s.human.extra_push_interval));
  field(S, "human.t_release", {"", "s", within(0, inf), "start of the release (after the extra push)"}, HFVC_REF(double, s.human.t_release));
  field(S, "human.release_time", {"", "s", above(0, 100), "duration of the withdrawal"}, HFVC_REF(double, s.human.release_time));
  field(S, "human.release_distance", {"", "m", above(0, 1), "withdrawal past the surface"}, HFVC_REF(double, s.human.release_distance));
  field(S, "human.direction_wander", {"", "deg", within(0, 30), "slow wander of the push direction"}, HFVC_REF(double, s.human.direction_wander));
  field(S, "human.wander_frequency", {"", "Hz", within(0, 100), "frequency of the wander"}, HFVC_REF(double, s.human.wander_frequency));
  field(S, "human.tremor_amplitude", {"", "m", within(0, 0.01), "physiological tremor along the push"}, HFVC_REF(double, s.human.tremor_amplitude));
  field(S, "human.tremor_frequency", {"", "Hz", within(0, 100), "tremor frequency"}, HFVC_REF(double, s.human.tremor_frequency));
  field(S, "human.seed", {"", "", within(0, 4294967295.0), "seed of the wander phase"}, HFVC_REF(unsigned, s.human.seed));
  field(S, "human2.link", {"", "", within(0, 1000), "a second hand at the same time (fault injection; the camera sees the first only): its link (0: none)"}, HFVC_REF(int, s.human2.touch.link));
  field(S, "human2.point", {"", "m", within(-2, 2), "the second hand's point in its link's frame (on its surface; at least 0.04 m from human.point on the same link, a fixed distance)"}, HFVC_REF(V3, s.human2.touch.p_link));
  field(S, "human2.direction", {"", "", within(-1e3, 1e3), "the second hand's push direction (force on the robot), world; normalized"}, HFVC_REF(V3, s.human2.direction));
  field(S, "human2.push_force", {"", "N", above(0, 200), "force the second hand presses with"}, HFVC_REF(double, s.human2.push_force));
  field(S, "human2.t_approach", {"", "s", within(0, inf), "the second hand starts approaching (its own default, not human.t_approach); its other timeline, stiffness and tremor are human's (no extra push, seed human.seed + 1)"}, HFVC_REF(double, s.human2.t_approach));
}

// the depth camera
void cameraKeys(Schema& S) {
  // ---- camera
  field(S, "camera.rate", {"", "Hz", above(0, 1000), "frame rate"}, HFVC_REF(double, s.camera.rate));
  field(S, "camera.latency", {"", "s", within(0, 1), "capture-to-delivery delay"}, HFVC_REF(double, s.camera.latency));
  field(S, "camera.position", {"", "m", within(-100, 100), "camera position, world"}, HFVC_REF(V3, s.camera.position));
  field(S, "camera.look_at", {"", "m", within(-100, 100), "point on the optical axis, world"}, HFVC_REF(V3, s.camera.look_at));
  field(S, "camera.noise", {"", "", {}, "Kinect-like depth and lateral noise"}, HFVC_REF(bool, s.camera.noise));
  field(S, "camera.lateral_noise_px", {"", "px", within(0, 100), "lateral noise"}, HFVC_REF(double, s.camera.lateral_noise_px));
  field(S, "camera.seed", {"", "", within(0, 4294967295.0), "camera noise seed"}, HFVC_REF(unsigned, s.camera.seed));
  field(S, "camera.dropout_start", {"", "s", within(0, 1e6), "start of a localization dropout (fault injection)"}, HFVC_REF(double, s.camera.dropout_start));
  field(S, "camera.dropout_duration", {"", "s", within(0, 1e6), "no camera frames for this long (0: none)"}, HFVC_REF(double, s.camera.dropout_duration));
}

// injected faults and the log
void faultKeys(Schema& S) {
  // ---- faults (injected by the runner; docs/safety.md)
  field(S, "faults.period_jitter", {"", "", from_below(0, 0.5), "actual period = dt (1 + U(-j, j))"}, HFVC_REF(double, s.faults.period_jitter));
  field(S, "faults.miss_every", {"", "", within(0, 1e6), "every k-th cycle the controller is skipped (0: never)"}, HFVC_REF(int, s.faults.miss_every));
  field(S, "faults.nan_dq_at", {"", "s", within(-1, 1e6), "dq_1 is NaN for one cycle at this time (< 0: never)"}, HFVC_REF(double, s.faults.nan_dq_at));
  field(S, "faults.seed", {"", "", within(0, 4294967295.0), "jitter seed"}, HFVC_REF(unsigned, s.faults.seed));
  field(S, "log.decimation", {"", "", within(1, 1000), "log every k-th control cycle"}, HFVC_REF(int, s.log_decimation));
}

// the Franka bridge (python/hfvc/franka.py)
void frankaKeys(Schema& S) {
  // ---- franka
  field(S, "franka.handle_link", {"", "", within(0, 1000), "link of the fixed handle the person touches: the contact point the bridge gives the pipeline (0: human.link and human.point)"}, HFVC_REF(int, s.franka.handle.link));
  field(S, "franka.handle_point", {"", "m", within(-2, 2), "the handle's point in its link's frame, on its surface (used when handle_link > 0)"}, HFVC_REF(V3, s.franka.handle.p_link));
  field(S, "franka.collision_torque", {"", "N m", above(0, 1e3), "libfranka's joint collision thresholds (lower = upper, every joint): above them the robot's reflex aborts; pHRC needs them above the interaction torques"}, HFVC_REF(double, s.franka.collision_torque));
  field(S, "franka.collision_force", {"", "N", above(0, 1e3), "libfranka's Cartesian collision thresholds (lower = upper, all six)"}, HFVC_REF(double, s.franka.collision_force));
  field(S, "franka.max_cycle_time", {"", "s", above(0, 0.1), "the bridge's budget from readOnce to writeOnce"}, HFVC_REF(double, s.franka.max_cycle_time));
  field(S, "franka.max_overruns", {"", "", within(1, 1e6), "this many consecutive cycles over max_cycle_time stop the bridge"}, HFVC_REF(int, s.franka.max_overruns));
  field(S, "franka.settle_time", {"", "s", within(0, 60), "after duration, the bridge holds this long, then ends torque control"}, HFVC_REF(double, s.franka.settle_time));
}

Schema buildSchema() {
  Schema S;
  for (auto keys : {scenarioKeys, libraryKeys, referenceKeys, plantKeys, humanKeys, cameraKeys, faultKeys, frankaKeys}) keys(S);
  return S;
}
#undef HFVC_REF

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
// An empty map ({}) is no key, and is listed in `empty` (collectValues keeps it as a value unless
// it names a section, so `duration: {}` or `humann: {}` is an error, and `human: {}` is not).
void flatten(const YAML::Node& node, const std::string& prefix, std::map<std::string, Found>& out,
             std::map<std::string, YAML::Node>& empty) {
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
        if (kv.second.size() == 0) empty[key] = kv.second;
        flatten(kv.second, key, out, empty);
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
      {"controller.dt", "renamed to dt (the period is the Pipeline's constructor argument, not a controller parameter)"},
      {"controller.observer.K_I", "renamed to controller.observer.gain (K_I of eq. (7))"},
      {"controller.control.K_i", "renamed to controller.control.K_nu_i (K_i of eq. (20))"},
      {"controller.hold.K_p", "renamed to controller.hold.stiffness"},
      {"controller.hold.K_d", "renamed to controller.hold.damping"},
      {"controller.hold.K_brake", "renamed to controller.hold.brake_gain"},
      {"controller.min_engage_sigma", "renamed to controller.supervisor.min_engage_sigma"},
  };
  return m;
}

}  // namespace

HumanParams SecondHand::params(const HumanParams& first) const {
  HumanParams p = first;
  p.direction = direction;
  p.push_force = push_force;
  p.t_approach = t_approach;
  p.extra_push_depth = 0.0;
  p.seed = first.seed + 1;
  p.arrives_late = true;
  return p;
}

/// The scenario before the file is applied: every struct's own defaults, per-joint vectors
/// sized for n joints.
Scenario defaultScenario(int n, const std::string& urdf) {
  Scenario s;
  s.urdf = urdf;
  s.controller = PipelineParams::defaults(n);
  s.armature = Eigen::VectorXd::Zero(n);
  if (n == 7) s.q0 = (Eigen::VectorXd(7) << 0, 0.6, 0, -1.2, 0, 0.8, 0).finished();
  return s;
}

const std::vector<ParamSpec>& scenarioSchema() {
  static const std::vector<ParamSpec> specs = [] {
    const Scenario d = defaultScenario(7, "models/lwr4.urdf");  // the defaults shown: the LWR4's
    std::vector<ParamSpec> v;
    for (const auto& e : schema().entries) {
      v.push_back(e.spec);
      v.back().default_value = e.show(d);
    }
    return v;
  }();
  return specs;
}

namespace {

// The file as one YAML mapping: not empty, one document (LoadFile would ignore a second one:
// a '---' or '...' line after content; yaml-cpp's LoadAll is not used, it can exhaust memory
// on broken input).
YAML::Node readDocument(const std::string& yaml_path) {
  YAML::Node root;
  std::error_code ec;
  if (std::filesystem::is_directory(yaml_path, ec))
    throw ConfigError("scenario: '" + yaml_path + "' is a folder, not a scenario file");
  try {
    root = YAML::LoadFile(yaml_path);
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
  } catch (const ConfigError&) {
    throw;
  } catch (const std::exception& e) {  // an unreadable file (a device, an I/O error)
    throw ConfigError("scenario: cannot read '" + yaml_path + "': " + e.what());
  }
  if (!root || root.IsNull() || (root.IsMap() && root.size() == 0))
    throw ConfigError("scenario: '" + yaml_path + "' is empty; a scenario names at least its robot and its task "
                      "(start from one in experiments/)");
  if (!root.IsMap()) throw ConfigError("scenario: '" + yaml_path + "' must be a mapping of keys");
  return root;
}

// A key under which the schema has keys (controller, controller.observer, ...).
bool isSection(const std::string& key) {
  for (const auto& e : schema().entries)
    if (e.spec.key.rfind(key + ".", 0) == 0) return true;
  return false;
}

// Dotted key -> value: the file's keys, then the --set overrides on top.
std::map<std::string, YAML::Node> collectValues(const YAML::Node& root,
                                                const std::vector<std::pair<std::string, std::string>>& overrides) {
  std::map<std::string, Found> found;
  std::map<std::string, YAML::Node> empty;
  flatten(root, "", found, empty);
  std::map<std::string, YAML::Node> values;
  for (const auto& [key, f] : found) values[key] = f.node;
  for (const auto& [key, text] : overrides) {
    YAML::Node node;
    try {
      node = YAML::Load(text);
    } catch (const YAML::Exception& e) {
      throw ConfigError(key + ": --set value is not valid YAML ('" + text + "')");
    }
    if (node.IsMap() && node.size() == 0) {  // {}: no key if it names a section, else a value
      if (!isSection(key)) values[key] = node;
    } else if (node.IsMap()) {  // a section: --set controller.observer={gain: 40} sets controller.observer.gain
      std::map<std::string, Found> nested;
      flatten(node, key, nested, empty);
      for (const auto& [k, f] : nested) values[k] = f.node;
    } else {
      values[key] = node;
    }
  }
  // an empty map that is not a section is a value ({}): its key's checks name it
  for (const auto& [key, node] : empty)
    if (!isSection(key) && !values.count(key)) values[key] = node;
  return values;
}

// Every key is known: a removed one names its replacement, an unknown one the keys beside it.
void checkKnown(const std::map<std::string, YAML::Node>& values) {
  std::set<std::string> known;
  for (const auto& e : schema().entries) known.insert(e.spec.key);
  for (const auto& [key, node] : values) {
    (void)node;
    if (const auto r = removedKeys().find(key); r != removedKeys().end()) throw ConfigError(key + ": " + r->second);
    if (!known.count(key)) {
      const auto inside = std::find_if(known.begin(), known.end(), [&](const std::string& k) { return k.rfind(key + ".", 0) == 0; });
      if (inside != known.end())
        throw ConfigError(key + ": is a section, not a value: give its keys (e.g. " + *inside + "; docs/parameters.md)");
      std::string hint;
      const std::string section = key.substr(0, key.rfind('.') == std::string::npos ? 0 : key.rfind('.'));
      for (const auto& k : known)
        if (!section.empty() && k.rfind(section + ".", 0) == 0) hint += (hint.empty() ? "" : ", ") + k.substr(section.size() + 1);
      throw ConfigError(key + ": unknown key" + (hint.empty() ? "" : " (keys under '" + section + "': " + hint + ")"));
    }
  }

}

// Checks that need the robot or several keys (the library's own rules: validateParams).
void crossChecks(const Scenario& s, const RobotModel& model) {
  const int n = model.n();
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
  if (!s.slide.isZero()) {
    try {
      model.validateContact({s.touch.link, s.touch.p_link + s.slide}, 0.01);
    } catch (const std::invalid_argument& e) {
      throw ConfigError(std::string("human.slide: the end of the slide is off the link: ") + e.what());
    }
  }
  if (s.franka.handle.link > 0) {
    if (s.franka.handle.link > n)
      throw ConfigError("franka.handle_link: must be in [1, " + std::to_string(n) + "] (got " +
                        std::to_string(s.franka.handle.link) + ")");
    try {
      model.validateContact(s.franka.handle, 0.01);
    } catch (const std::invalid_argument& e) {
      throw ConfigError(std::string("franka.handle_point: ") + e.what());
    }
  }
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
  // the second hand, after the first hand's timeline is known to be valid
  if (s.human2.touch.link > 0) {
    if (s.human2.touch.link > n)
      throw ConfigError("human2.link: must be in [0, " + std::to_string(n) + "] (got " + std::to_string(s.human2.touch.link) + ")");
    try {
      model.validateContact(s.human2.touch, 0.01);
    } catch (const std::invalid_argument& e) {
      throw ConfigError(std::string("human2.point: ") + e.what());
    }
    // two hands closer than the localizer's default ambiguity_distance on one link act as one
    // push (nearer alternatives are the same contact)
    const double min_distance = ProprioceptiveLocalizerParams{}.ambiguity_distance;  // [m]
    if (s.human2.touch.link == s.touch.link && (s.human2.touch.p_link - s.touch.p_link).norm() < min_distance)
      throw ConfigError("human2.point: must be at least " + std::to_string(min_distance) +
                        " m from human.point on the same link, else the two hands are one push (got " +
                        std::to_string((s.human2.touch.p_link - s.touch.p_link).norm()) + " m)");
    if (s.human2.t_approach + h.approach_time + h.push_time > h.t_extra_push)
      throw ConfigError("human2.t_approach: the second hand's push must end by human.t_extra_push = " + std::to_string(h.t_extra_push) +
                        " s, so at most " + std::to_string(h.t_extra_push - h.approach_time - h.push_time) + " s (got " +
                        std::to_string(s.human2.t_approach) + ")");
  }
  if (s.reference.F_d > s.controller.max_desired_force)
    throw ConfigError("reference.F_d: must be in (0, " + std::to_string(s.controller.max_desired_force) +
                      "] N, the cap controller.max_desired_force (got " + std::to_string(s.reference.F_d) + ")");
  if (s.duration <= h.t_release)
    throw ConfigError("duration: must be longer than human.t_release = " + std::to_string(h.t_release) + " s (got " +
                      std::to_string(s.duration) + ")");
}

RobotModel parseRobot(const std::string& urdf) {
  try {
    return RobotModel::fromUrdf(urdf);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(std::string("robot.urdf: ") + e.what());
  }
}

}  // namespace

Scenario loadScenario(const std::string& yaml_path, const std::vector<std::pair<std::string, std::string>>& overrides,
                      const std::string& repo_root) {
  std::map<std::string, YAML::Node> values = collectValues(readDocument(yaml_path), overrides);
  checkKnown(values);
  // a relative robot.urdf beside the scenario file is that file (a user's own robot); otherwise
  // it is the repository's (models/...), as for every entry point
  if (const auto it = values.find("robot.urdf"); it != values.end() && it->second.IsScalar() && !it->second.Scalar().empty()) {
    std::error_code ec;
    const std::filesystem::path p(it->second.Scalar());
    const std::filesystem::path beside = std::filesystem::path(yaml_path).parent_path() / p;
    if (p.is_relative() && std::filesystem::is_regular_file(beside, ec))
      it->second = YAML::Node(std::filesystem::absolute(beside, ec).lexically_normal().string());
  }
  // the robot first: the defaults of per-joint vectors depend on its n
  Scenario s;
  s.urdf = (std::filesystem::path(repo_root) / "models/lwr4.urdf").string();
  for (const auto& e : schema().entries)
    if (e.spec.key == "robot.urdf" && values.count(e.spec.key)) e.apply(values[e.spec.key], s, 7, repo_root);
  const RobotModel model = parseRobot(s.urdf);  // the one parse of the file
  const int n = model.n();
  s = defaultScenario(n, s.urdf);
  for (const auto& e : schema().entries)
    if (values.count(e.spec.key)) e.apply(values[e.spec.key], s, n, repo_root);
  if (s.q0.size() != n)
    throw ConfigError("robot.q0: must be given, " + std::to_string(n) + " joint positions for this robot (" +
                      std::to_string(n) + " joints; the default posture is the 7-joint LWR4's)");

  // a human2 key without human2.link is a mistake (the hand would silently not be there); an
  // explicit human2.link: 0 turns the second hand off, with its other keys left in place
  if (!values.count("human2.link"))
    for (const auto& [key, value] : values)
      if (key.rfind("human2.", 0) == 0)
        throw ConfigError(key + ": is set, but human2.link is not: give human2.link in [1, " + std::to_string(n) +
                          "] (or 0: no second hand)");
  crossChecks(s, model);
  s.model = std::make_shared<const RobotModel>(model.withArmature(s.armature));
  // the library's cross-field rules, under the YAML keys
  validateParams(s.controller, "controller.", n);
  Supervisor::checkPeriod(s.controller.supervisor, s.dt, "controller.supervisor.");  // (they need dt)
  // the stages' own checks (same ranges; names are the stage keys)
  s.plant.validate(n);
  s.human.validate();
  if (s.human2.touch.link > 0) s.human2.params(s.human).validate("human2.");
  s.camera.validate();
  s.localization.validate(n);
  if (s.controller.localization.source != ContactSource::kCamera) {
    s.controller.localization.proprioceptive.validate(n, "localization.proprioceptive.");
    // and what needs the model: the candidate links must have collision geometry (hfvc validate
    // reports it, not only the run's Pipeline)
    ProprioceptiveLocalizer(*s.model, s.controller.localization.proprioceptive);
  }
  return s;
}

}  // namespace hfvc::sim
