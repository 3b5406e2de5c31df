// hfvc Python bindings (nanobind): the chain's stages with NumPy arrays in and out, the whole
// pipeline, and the scenario runner. Arrays are copied at the boundary (Eigen <-> NumPy);
// nothing here is meant for a hard real-time loop: that is the C++ library's job.
//
// Units and frames are the C++ library's (docs/conventions.md): rad, rad/s, N m, N, m, world
// frame = robot base. Errors: hfvc::ConfigError and std::invalid_argument become ValueError.
#include "hfvc/common/params.hpp"
#include "hfvc/common/validation.hpp"
#include "hfvc/estimator/force_estimator.hpp"
#include "hfvc/frame/task_frame.hpp"
#include "hfvc/controller/hybrid_controller.hpp"
#include "hfvc/model/robot_model.hpp"
#include "hfvc/observer/residual_observer.hpp"
#include "hfvc/pipeline.hpp"
#include "hfvc/supervisor/supervisor.hpp"
#include "hfvc/sim/contact_sampler.hpp"
#include "hfvc/sim/experiment.hpp"
#include "hfvc/sim/human_partner.hpp"
#include "hfvc/sim/result_dir.hpp"
#include "hfvc/sim/scenario.hpp"

#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/map.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <deque>
#include <memory>
#include <span>

namespace nb = nanobind;
using namespace nb::literals;
using namespace hfvc;

namespace {

using Vec = Eigen::VectorXd;
using Mat = Eigen::MatrixXd;

// ---- argument checks: every array argument is checked for dtype, shape and finiteness before
// any C++ code touches it; a failure is a ValueError naming the argument, the expected shape
// and the actual one. Anything numpy.asarray takes (lists, any strides, transposed views) is
// accepted and copied.
[[noreturn]] void argError(const std::string& msg) { throw std::invalid_argument(msg); }

std::string shapeText(const std::vector<Eigen::Index>& shape) {
  std::string t = "(";
  for (std::size_t i = 0; i < shape.size(); ++i) t += std::to_string(shape[i]) + (shape.size() == 1 ? "," : i + 1 < shape.size() ? ", " : "");
  return t + ")";
}

/// arg as a C-contiguous float64 array of exactly `shape`, all finite.
nb::ndarray<const double, nb::c_contig, nb::device::cpu> arrayArg(const char* name, nb::handle arg,
                                                                   const std::vector<Eigen::Index>& shape,
                                                                   bool finite = true) {
  const nb::module_ np = nb::module_::import_("numpy");
  nb::object a;
  try {
    a = np.attr("asarray")(arg);
  } catch (const nb::python_error& e) {
    argError(std::string(name) + ": expected a float array of shape " + shapeText(shape) + " (not convertible: " + e.what() + ")");
  }
  const std::string kind = nb::cast<std::string>(a.attr("dtype").attr("kind"));
  if (kind != "f" && kind != "i" && kind != "u")
    argError(std::string(name) + ": expected a float array of shape " + shapeText(shape) + " (got dtype " +
             nb::cast<std::string>(a.attr("dtype").attr("name")) + ")");
  const auto got_t = nb::cast<std::vector<Eigen::Index>>(a.attr("shape"));
  if (got_t != shape)
    argError(std::string(name) + ": expected shape " + shapeText(shape) + " (got " + shapeText(got_t) + ")");
  nb::object c = np.attr("ascontiguousarray")(a, "dtype"_a = np.attr("float64"));
  auto arr = nb::cast<nb::ndarray<const double, nb::c_contig, nb::device::cpu>>(c);
  for (std::size_t i = 0; finite && i < arr.size(); ++i)
    if (!std::isfinite(arr.data()[i]))
      argError(std::string(name) + ": must be finite (got " + std::to_string(arr.data()[i]) + " at flat index " +
               std::to_string(i) + ")");
  return arr;
}

Vec vecArg(const char* name, nb::handle arg, Eigen::Index n, bool finite = true) {
  const auto a = arrayArg(name, arg, {n}, finite);
  return Eigen::Map<const Vec>(a.data(), n);
}

Mat matArg(const char* name, nb::handle arg, Eigen::Index rows, Eigen::Index cols) {
  const auto a = arrayArg(name, arg, {rows, cols});
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(a.data(), rows, cols);
}

double finiteArg(const char* name, double x) {
  if (!std::isfinite(x)) argError(std::string(name) + ": must be a finite number (got " + std::to_string(x) + ")");
  return x;
}

void requireData(const RobotModel& model, const RobotData& d) {
  if (d.model != &model)
    argError("data: was made for another RobotModel object than model (" + std::to_string(d.M.rows()) +
             " and " + std::to_string(model.n()) + " joints); make it with RobotData(model)");
}

void requireJoints(const char* what, int expected, Eigen::Index got) {
  if (got != expected)
    argError(std::string(what) + ": made for " + std::to_string(expected) + " joints, given data for " + std::to_string(got));
}

/// The period: given explicitly (no stage silently runs at another rate than the caller's loop).
double periodArg(const std::optional<double>& dt) {
  if (!dt) argError("dt: the control period [s] must be given (e.g. dt=1e-3), or a scenario");
  return *dt;
}

/// With a scenario, the arguments it fixes must not be given too (they would be ignored).
void scenarioExcludes(const char* what, bool given) {
  if (given) argError(std::string(what) + ": given together with scenario=, which fixes it; give one or the other");
}

int checkedN(int n, int lo) {
  if (n < lo || n > 1000) argError("n: must be in [" + std::to_string(lo) + ", 1000] joints (got " + std::to_string(n) + ")");
  return n;
}

void requireLink(const char* name, int link, int n) {
  if (link < 1 || link > n)
    argError(std::string(name) + ": must be in [1, " + std::to_string(n) + "] (got " + std::to_string(link) + ")");
}

/// arg as a 1-D float64 vector of any length (per-joint parameters: n is checked by the stage).
Vec anyVecArg(const std::string& name, nb::handle arg) {
  const nb::module_ np = nb::module_::import_("numpy");
  nb::object a;
  try {
    a = np.attr("asarray")(arg);
  } catch (const nb::python_error& e) {
    argError(name + ": expected a 1-D float array (not convertible: " + e.what() + ")");
  }
  const auto shape = nb::cast<std::vector<Eigen::Index>>(a.attr("shape"));
  if (shape.size() != 1) argError(name + ": expected a 1-D float array (got shape " + shapeText(shape) + ")");
  return vecArg(name.c_str(), arg, shape[0], false);
}

/// A parameter's value from Python, checked before any conversion: a ValueError naming the
/// path for a wrong type (a bool is not a number, a number is not a bool).
double numberArg(const std::string& key, nb::handle x) {
  const nb::module_ np = nb::module_::import_("numpy");
  const bool is_bool = nb::isinstance<nb::bool_>(x) || nb::isinstance(x, np.attr("bool_"));
  const bool is_number = nb::isinstance<nb::int_>(x) || nb::isinstance<nb::float_>(x) ||
                         nb::isinstance(x, np.attr("integer")) || nb::isinstance(x, np.attr("floating"));
  if (is_bool || !is_number)
    argError(key + ": must be a number (got " + nb::cast<std::string>(nb::repr(x)) + " of type " +
             nb::cast<std::string>(nb::handle(reinterpret_cast<PyObject*>(Py_TYPE(x.ptr()))).attr("__name__")) + ")");
  return nb::cast<double>(nb::float_(x));
}

bool boolArg(const std::string& key, nb::handle x) {
  const nb::module_ np = nb::module_::import_("numpy");
  if (!nb::isinstance<nb::bool_>(x) && !nb::isinstance(x, np.attr("bool_")))
    argError(key + ": must be True or False (got " + nb::cast<std::string>(nb::repr(x)) + ")");
  return PyObject_IsTrue(x.ptr()) == 1;
}

/// A copy of a vector as a read-only NumPy array: an in-place edit (p.control.K_nu[0] = 1)
/// would change only the copy, so it raises instead; assign the whole attribute.
nb::object readOnly(const Eigen::Ref<const Vec>& v) {
  nb::object a = nb::cast(Vec(v));
  a.attr("setflags")("write"_a = false);
  return a;
}

/// Docstrings outlive the module's definition: nanobind keeps the pointers.
const char* keep(std::string text) {
  static std::deque<std::string> texts;
  texts.push_back(std::move(text));
  return texts.back().c_str();
}

std::string fieldDoc(const FieldSpec& spec, const std::string& type, bool ranged) {
  std::string d = spec.doc;
  d += " [" + type + (spec.unit[0] ? std::string(", ") + spec.unit : std::string()) +
       (ranged ? ", " + spec.range.text() : std::string()) + "]";
  return d;
}

// ---- parameter structs: one Python attribute per described field (common/params.hpp), with
// the field's own checks on assignment (ValueError naming the path, its range and the value)

template <class T>
class BindVisitor {
 public:
  BindVisitor(nb::class_<T>& cls, std::string path) : cls_(cls), path_(std::move(path)) {}

  template <class F>
  void operator()(F T::*m, const FieldSpec& spec) const {
    const std::string key = path_ + spec.name;
    if constexpr (std::is_same_v<F, bool>) {
      cls_.def_prop_rw(
          spec.name, [m](const T& o) { return o.*m; }, [m, key](T& o, nb::handle x) { o.*m = boolArg(key, x); },
          nb::for_setter(nb::arg("value").none()), keep(fieldDoc(spec, "bool", false)));
    } else if constexpr (std::is_arithmetic_v<F>) {
      const bool integral = std::is_integral_v<F>;
      cls_.def_prop_rw(
          spec.name, [m](const T& o) { return o.*m; },
          [m, key, spec](T& o, nb::handle h) {
            const double x = numberArg(key, h);
            if constexpr (std::is_integral_v<F>) checkInteger(key, x, spec);
            else checkNumber(key, x, spec);
            o.*m = static_cast<F>(x);
          },
          nb::for_setter(nb::arg("value").none()), keep(fieldDoc(spec, integral ? "int" : "float", true)));
    } else if constexpr (F::SizeAtCompileTime == Eigen::Dynamic) {
      cls_.def_prop_rw(
          spec.name, [m](const T& o) { return readOnly(o.*m); },
          [m, key, spec](T& o, nb::handle h) {
            const Vec x = anyVecArg(key, h);
            checkVector(key, x, spec, -1);
            o.*m = x;
          },
          keep(fieldDoc(spec, "float array (n,), read-only: assign the whole array", true)));
    } else {
      constexpr int N = F::SizeAtCompileTime;
      cls_.def_prop_rw(
          spec.name, [m](const T& o) { return readOnly(o.*m); },
          [m, key, spec](T& o, nb::handle h) {
            const Vec x = vecArg(key.c_str(), h, N, false);
            checkVector(key, x, spec, N);
            o.*m = x;
          },
          keep(fieldDoc(spec, "float array (" + std::to_string(N) + ",), read-only: assign the whole array", true)));
    }
  }
  template <class E>
  void operator()(E T::*m, const FieldSpec& spec, std::span<const Choice<E>> options) const {
    const std::string key = path_ + spec.name;
    const std::vector<Choice<E>> opts(options.begin(), options.end());
    cls_.def_prop_rw(
        spec.name, [m, opts](const T& o) { return std::string(choiceName(std::span<const Choice<E>>(opts), o.*m)); },
        [m, key, opts](T& o, const std::string& x) {
          for (const auto& c : opts)
            if (x == c.name) {
              o.*m = c.value;
              return;
            }
          argError(key + ": must be one of " + choiceList(std::span<const Choice<E>>(opts)) + " (got '" + x + "')");
        },
        keep(std::string(spec.doc) + " [" + choiceList(options) + "]"));
  }
  template <class S>
  void group(S T::*m, const char* name) const {
    cls_.def_prop_rw(
        name, [m](T& o) -> S& { return o.*m; }, [m](T& o, const S& v) { o.*m = v; }, nb::rv_policy::reference_internal,
        keep("the " + path_ + name + " parameters"));
  }
  template <class Check>
  void rule(const char*, Check) const {}

 private:
  nb::class_<T>& cls_;
  std::string path_;
};

/// A flat {path: value} dict of a described struct (vectors as arrays, choices as names).
template <class T>
class DictVisitor {
 public:
  DictVisitor(const T& obj, std::string path, nb::dict& out) : obj_(obj), path_(std::move(path)), out_(out) {}
  template <class F>
  void operator()(F T::*m, const FieldSpec& spec) const {
    const std::string key = path_ + spec.name;
    if constexpr (std::is_arithmetic_v<F>) out_[key.c_str()] = obj_.*m;
    else out_[key.c_str()] = Vec(obj_.*m);
  }
  template <class E>
  void operator()(E T::*m, const FieldSpec& spec, std::span<const Choice<E>> options) const {
    out_[(path_ + spec.name).c_str()] = std::string(choiceName(options, obj_.*m));
  }
  template <class S>
  void group(S T::*m, const char* name) const {
    DictVisitor<S> sub(obj_.*m, path_ + name + ".", out_);
    S::describe(sub);
  }
  template <class Check>
  void rule(const char*, Check) const {}

 private:
  const T& obj_;
  std::string path_;
  nb::dict& out_;
};

template <class T>
nb::class_<T> bindParams(nb::module_& m, const char* name, const char* path, const char* doc) {
  nb::class_<T> cls(m, name, doc);
  cls.def(nb::init<>(), "The defaults (per-joint vectors empty: see PipelineParams.defaults(n)).");
  BindVisitor<T> v(cls, path);
  T::describe(v);
  cls.def("to_dict", [](const T& o) {
    nb::dict d;
    DictVisitor<T> dv(o, "", d);
    T::describe(dv);
    return d;
  }, "{field path: value}, every field of the description");
  cls.def("__copy__", [](const T& o) { return T(o); });
  cls.def("__deepcopy__", [](const T& o, nb::handle) { return T(o); }, "memo"_a);
  cls.def("__eq__", [](const T& a, nb::handle b) -> nb::object {
    if (!nb::isinstance<T>(b)) return nb::borrow(Py_NotImplemented);
    return nb::bool_(firstDifference(a, nb::cast<const T&>(b)).empty());
  }, nb::arg("other").none());
  cls.attr("__hash__") = nb::none();  // mutable, compared by value: not hashable
  cls.def("__repr__", [name](const T& o) {
    nb::dict d;
    DictVisitor<T> dv(o, "", d);
    T::describe(dv);
    return std::string(name) + "(" + nb::cast<std::string>(nb::repr(d)) + ")";
  });
  return cls;
}

const char* frameStatusName(FrameStatus s) {
  switch (s) {
    case FrameStatus::kOk: return "ok";
    case FrameStatus::kFallback: return "fallback";
    case FrameStatus::kNoFrame: return "no_frame";
  }
  return "unknown";
}

/// The reasons for which an engaged supervisor may be stopped (not none, not the faults').
StopReason stopReasonFrom(const std::string& name) {
  for (StopReason r : {StopReason::kReleased, StopReason::kLawUnusable, StopReason::kOverSpeed, StopReason::kOverForce,
                       StopReason::kJointLimit, StopReason::kCameraTimeout})
    if (name == toString(r)) return r;
  argError("reason: must be one of released | law_unusable | over_speed | over_force | joint_limit | camera_timeout "
           "(got '" + name + "'; faults go through the pipeline)");
}

/// One cycle's PipelineOutput, with the residual it used (a copy: Python keeps it).
struct PyOutput {
  PipelineOutput out;
  Vec residual;
};

std::vector<std::pair<std::string, std::string>> overrides(const std::map<std::string, std::string>& sets) {
  return {sets.begin(), sets.end()};
}

// A pipeline with its own Measurements/ControlReference, for per-cycle calls from Python.
struct PyPipeline {
  std::shared_ptr<const RobotModel> model;
  std::unique_ptr<Pipeline> pipe;
  Measurements meas;
  ControlReference ref;

  PyPipeline(std::shared_ptr<const RobotModel> m, const PipelineParams& p, double dt)
      : model(std::move(m)), pipe(std::make_unique<Pipeline>(*model, p, dt)) {
    meas.resize(model->n());
  }

  // Shapes and dtypes are checked here (ValueError). Values are the pipeline's to judge, as in
  // C++: a NaN, an implausible sample or a contact on no link is a fault (mode "fault", zero
  // torque, the stop reason says which), never an exception in the control loop.
  PyOutput update(nb::handle q, nb::handle dq, nb::handle tau_msr, nb::handle g_robot, int contact_link,
                  nb::handle contact_point, double contact_age, double F_d, nb::handle nu_d, nb::handle dnu_d) {
    const int n = model->n();
    meas.q = vecArg("q", q, n, false);
    meas.dq = vecArg("dq", dq, n, false);
    meas.tau_msr = vecArg("tau_msr", tau_msr, n, false);
    meas.g_robot = vecArg("g_robot", g_robot, n, false);
    meas.contact_valid = !contact_point.is_none();
    if (meas.contact_valid) meas.contact = ContactPoint{contact_link, vecArg("contact_point", contact_point, 3, false)};
    meas.contact_age = contact_age;
    ref.F_d = F_d;
    ref.nu_d = vecArg("nu_d", nu_d, 2, false);
    ref.dnu_d = vecArg("dnu_d", dnu_d, 2, false);
    return PyOutput{pipe->update(meas, ref), pipe->observerState().r};
  }
};


// the model stage: RobotModel, RobotData, compute_*
void bindModel(nb::module_& m) {
  // ---- model ----
  nb::class_<RobotModel>(m, "RobotModel", "The robot's constant description (Pinocchio model, limits, geometry).")
      .def_static(
          "from_urdf",
          [](const std::string& path, nb::handle armature) {
            RobotModel parsed = RobotModel::fromUrdf(path);  // the file is read once
            if (armature.is_none()) return std::make_shared<RobotModel>(std::move(parsed));
            return std::make_shared<RobotModel>(parsed.withArmature(vecArg("armature", armature, parsed.n())));
          },
          "urdf_path"_a, "armature"_a = nb::none(), "Loads a serial chain; armature [kg m^2] per joint.")
      .def_prop_ro("n", &RobotModel::n)
      .def_prop_ro("position_lower", [](const RobotModel& r) { return Vec(r.positionLower()); })
      .def_prop_ro("position_upper", [](const RobotModel& r) { return Vec(r.positionUpper()); })
      .def_prop_ro("velocity_limit", [](const RobotModel& r) { return Vec(r.velocityLimit()); })
      .def_prop_ro("torque_limit", [](const RobotModel& r) { return Vec(r.torqueLimit()); })
      .def("link_name", &RobotModel::linkName, "k"_a);

  nb::class_<RobotData>(m, "RobotData", "Per-cycle buffers; filled by compute_dynamics and compute_contact_kinematics.")
      .def("__init__", [](RobotData* d, const std::shared_ptr<RobotModel>& model) { new (d) RobotData(*model); },
           "model"_a, nb::keep_alive<1, 2>())
      .def_prop_ro("M", [](const RobotData& d) { return Mat(d.M); })
      .def_prop_ro("C", [](const RobotData& d) { return Mat(d.C); })
      .def_prop_ro("g", [](const RobotData& d) { return Vec(d.g); })
      .def_prop_ro("Cdq", [](const RobotData& d) { return Vec(d.Cdq); })
      .def_prop_ro("CTdq", [](const RobotData& d) { return Vec(d.CTdq); })
      .def_prop_ro("p", [](const RobotData& d) { return Vec(d.p); })
      .def_prop_ro("J_c", [](const RobotData& d) { return Mat(d.J_c); })
      .def_prop_ro("x_c", [](const RobotData& d) { return Eigen::Vector3d(d.x_c); })
      .def_prop_ro("xdot_c", [](const RobotData& d) { return Eigen::Vector3d(d.xdot_c); })
      .def_prop_ro("dJc_dq", [](const RobotData& d) { return Eigen::Vector3d(d.dJc_dq); });

  m.def(
      "compute_dynamics",
      [](const std::shared_ptr<RobotModel>& model, RobotData& d, nb::handle q, nb::handle dq) {
        requireData(*model, d);
        const Vec qv = vecArg("q", q, model->n()), dqv = vecArg("dq", dq, model->n());
        computeDynamics(*model, d, qv, dqv);
        // finite but absurd states (|dq| ~ 1e155 squares past the double range) overflow
        if (!d.M.allFinite() || !d.Cdq.allFinite() || !d.CTdq.allFinite() || !d.g.allFinite() || !d.p.allFinite()) {
          d.kinematics_ready = false;
          argError("compute_dynamics: the dynamics overflow at this state (max |q| = " +
                   detail::str(qv.cwiseAbs().maxCoeff()) + " rad, max |dq| = " + detail::str(dqv.cwiseAbs().maxCoeff()) +
                   " rad/s): give a physical q and dq");
        }
      },
      "model"_a, "data"_a, "q"_a, "dq"_a, "M, C, g, C dq, C^T dq, p at (q [rad], dq [rad/s]) into data.");
  m.def(
      "compute_contact_kinematics",
      [](const std::shared_ptr<RobotModel>& model, RobotData& d, int link, nb::handle p_link) {
        requireData(*model, d);
        requireLink("link", link, model->n());
        const ContactPoint c{link, vecArg("p_link", p_link, 3)};
        model->validateContact(c, 1.0);
        if (!d.kinematics_ready)
          argError("compute_contact_kinematics: call compute_dynamics(model, data, q, dq) first: it computes the "
                   "kinematics this reads");
        computeContactKinematics(*model, d, c);
        if (!d.J_c.allFinite() || !d.x_c.allFinite() || !d.xdot_c.allFinite() || !d.dJc_dq.allFinite())
          argError("compute_contact_kinematics: the point's velocity or acceleration overflows at the state of "
                   "compute_dynamics: give it a physical q and dq");
      },
      "model"_a, "data"_a, "link"_a, "p_link"_a, "x_c, xdot_c, J_c, J_c' dq of a point of link k (1..n), after compute_dynamics.");
  m.def(
      "sample_contact",
      [](const std::shared_ptr<RobotModel>& model, nb::handle q, int link, std::uint32_t seed, double min_force,
         double max_force, double max_angle_deg) -> nb::object {
        const Vec qv = vecArg("q", q, model->n());
        requireLink("link", link, model->n());
        if (!(min_force > 0 && min_force <= 1e4))
          argError("min_force: must be in (0, 1e4] N (got " + std::to_string(min_force) + ")");
        if (!(max_force >= min_force && max_force <= 1e4))
          argError("max_force: must be in [min_force, 1e4] N (got " + std::to_string(max_force) + ")");
        if (!(max_angle_deg >= 0 && max_angle_deg < 90))
          argError("max_angle_deg: must be in [0, 90) deg (got " + std::to_string(max_angle_deg) + ")");
        RobotData d(*model);
        computeDynamics(*model, d, qv, Vec::Zero(model->n()));
        sim::ContactSamplerParams p;
        p.min_force = min_force;
        p.max_force = max_force;
        p.max_angle = max_angle_deg * 3.14159265358979323846 / 180.0;
        std::mt19937 rng(seed);
        sim::ContactSample c;
        if (!sim::sampleContact(*model, d, link, p, rng, c)) return nb::none();
        nb::dict out;
        out["link"] = c.contact.link;
        out["point_link"] = Eigen::Vector3d(c.contact.p_link);
        out["point"] = Eigen::Vector3d(c.point);
        out["normal"] = Eigen::Vector3d(c.normal);
        out["force"] = Eigen::Vector3d(c.force);
        return out;
      },
      "model"_a, "q"_a, "link"_a, "seed"_a, "min_force"_a = 5.0, "max_force"_a = 30.0, "max_angle_deg"_a = 30.0,
      "A random physical contact on link k at posture q (sim::sampleContact): a point uniform over the link's "
      "collision surface that a hand can reach, and a push within max_angle_deg of the inward normal. Returns "
      "{link, point_link [m, link frame], point [m, world], normal (outward, world), force [N, world]}, or None "
      "if no reachable point was found in 1000 draws. The same seed gives the same contact.");
}

// the parameter structs
void bindParameters(nb::module_& m) {
  // ---- parameters: every field of every struct, from its description ----
  bindParams<ContactStiffnessParams>(m, "ContactStiffnessParams", "control.stiffness.",
                                     "Stiffness-aware force gain (docs/method.md#stiffness).");
  bindParams<FrictionModelParams>(m, "FrictionModelParams", "observer.friction.",
                                  "Joint friction subtracted from the residual's torque (docs/method.md#friction).");
  bindParams<GravityFitParams>(m, "GravityFitParams", "observer.gravity_fit.",
                               "The gravity the model lacks, fitted to the start-up tare (docs/method.md#gravity-fit).");
  bindParams<ResidualObserverParams>(m, "ResidualObserverParams", "observer.", "The momentum residual, eq. (7), and its inputs.");
  bindParams<ForceEstimatorParams>(m, "ForceEstimatorParams", "estimator.", "F_hat = (J_c^T)^# r, eq. (9).");
  bindParams<TaskFrameParams>(m, "TaskFrameParams", "frame.", "The task frame, eqs. (10)-(15) corrected.");
  bindParams<HybridControllerParams>(m, "HybridControllerParams", "control.", "The hybrid law, eqs. (16)-(23) corrected.");
  bindParams<SupervisorParams>(m, "SupervisorParams", "supervisor.", "Engage, stop and hold thresholds, and the safety limits.");
  bindParams<HoldParams>(m, "HoldParams", "hold.", "Joint-space hold and brake outside engagement.");
  bindParams<InputBounds>(m, "InputBounds", "input_bounds.", "Plausibility bounds on the measurements.");
  bindParams<ProprioceptiveLocalizerParams>(m, "ProprioceptiveLocalizerParams", "localization.proprioceptive.",
                                            "Camera-free contact localization from the residual (docs/method.md#proprioceptive).");
  bindParams<ContactLocalizationParams>(m, "ContactLocalizationParams", "localization.",
                                        "Where the contact point comes from: camera, proprioceptive or fused.");
  bindParams<PipelineParams>(m, "PipelineParams", "",
                             "Every parameter of the chain (docs/parameters.md): attributes are the struct paths, e.g. "
                             "p.supervisor.rest_time; assigning checks the field's range.")
      .def_static("defaults", &PipelineParams::defaults, "n"_a,
                  "The defaults (the paper's experiment 1), per-joint vectors sized for n joints.")
      .def("validate", [](const PipelineParams& p, int n) { p.validate(checkedN(n, 1)); }, "n"_a,
           "Checks every field and rule for an n-joint robot; ValueError naming the first bad key.");
}

// the residual observer
void bindObserver(nb::module_& m) {
  // ---- observer (keeps its state) ----
  struct PyObserver {
    ResidualObserver obs;
    ResidualObserverState state;
    PyObserver(int n, const ResidualObserverParams& p, double dt) : obs(n, p, dt), state(obs.makeState()) {}
  };
  nb::class_<PyObserver>(m, "ResidualObserver", "The momentum residual r, eq. (7); keeps its state.")
      .def(
          "__init__",
          [](PyObserver* o, int n, nb::handle gain, const std::optional<double>& dt,
             const std::optional<ResidualObserverParams>& params) {
            checkedN(n, 1);  // before the gain's shape, which depends on it
            if (params && !gain.is_none()) argError("gain: give the gain or params, not both");
            ResidualObserverParams p = params ? *params : defaultsFor<ResidualObserverParams>(n);
            if (!params) p.gain = vecArg("gain", gain, n);
            new (o) PyObserver(n, p, periodArg(dt));
          },
          "n"_a, "gain"_a = nb::none(), "dt"_a = nb::none(), "params"_a = nb::none(),
          "gain: K_I [1/s] per joint (the other parameters their defaults, tare_time 0.2 s included), or params: "
          "a ResidualObserverParams; dt [s].")
      .def(
          "update",
          [](PyObserver& o, nb::handle p, nb::handle tau, nb::handle beta) {
            const int n = o.obs.n();
            const Vec pv = vecArg("p", p, n), tv = vecArg("tau", tau, n), bv = vecArg("beta", beta, n);
            // the inputs are finite (vecArg); a refusal here is an overflow of the residual
            if (!o.obs.update(o.state, pv, tv, bv))
              argError("p, tau, beta: this sample makes the residual overflow (not finite); the observer was cleared "
                       "(r = 0, its tare restarts), as ResidualObserver::update does");
            return Vec(o.state.r);
          },
          "p"_a, "tau"_a, "beta"_a,
          "One sample: p = M dq, tau over the last sample, beta = C^T dq - g. Returns r. A sample that makes r "
          "overflow raises ValueError and clears the observer.")
      .def("reset", [](PyObserver& o) { o.obs.reset(o.state); })
      .def_prop_ro("r", [](const PyObserver& o) { return Vec(o.state.r); })
      .def_prop_ro("ready", [](const PyObserver& o) { return o.obs.ready(o.state); }, "the start-up tare is done");

}

// the estimator and the task frame
void bindEstimatorAndFrame(nb::module_& m) {
  // ---- estimator ----
  nb::class_<ForceEstimator>(m, "ForceEstimator", "F_hat = (J_c^T)^# r, eq. (9).")
      .def("__init__", [](ForceEstimator* e, int n, const std::optional<ForceEstimatorParams>& p) {
             new (e) ForceEstimator(checkedN(n, 3), p ? *p : ForceEstimatorParams{});
           }, "n"_a, "params"_a = nb::none())
      .def(
          "estimate",
          [](ForceEstimator& e, nb::handle J_c, nb::handle r) {
            const Mat J = matArg("J_c", J_c, 3, e.n());
            const Vec rv = vecArg("r", r, e.n());
            ForceEstimate out;
            e.estimate(J, rv, out);
            nb::dict d;
            d["F"] = Eigen::Vector3d(out.F);
            d["sigma"] = Eigen::Vector3d(out.sigma);
            d["rank"] = out.rank;
            return d;
          },
          "J_c"_a, "r"_a);

  // ---- frame (keeps its hysteresis state) ----
  struct PyFrame {
    TaskFrame frame;
    TaskFrameState state;
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  };
  nb::class_<PyFrame>(m, "TaskFrame", "The contact task frame R_t = [u v w], w along F_hat; keeps its state.")
      .def("__init__", [](PyFrame* f, const std::optional<TaskFrameParams>& p) { new (f) PyFrame{TaskFrame(p ? *p : TaskFrameParams{}), {}}; },
           "params"_a = nb::none())
      .def(
          "update",
          [](PyFrame& f, nb::handle F_hat) {
            const Eigen::Vector3d F = vecArg("F_hat", F_hat, 3);
            const FrameStatus s = f.frame.update(f.state, F, f.R);
            return std::make_pair(std::string(frameStatusName(s)), Eigen::Matrix3d(f.R));
          },
          "F_hat"_a, "Returns (status: 'ok', 'fallback' or 'no_frame'; R, world <- task).");

}

// the hybrid law
void bindController(nb::module_& m) {
  // ---- controller (keeps its state) ----
  struct PyController {
    HybridController ctrl;
    HybridControllerState state;
    HybridControllerDiagnostics diag;
    Vec tau;
    PyController(int n, const HybridControllerParams& p, double dt, double rate, bool g, const Vec& lo = {},
                 const Vec& hi = {})
        : ctrl(n, p, dt, rate, g, lo, hi), tau(Vec::Zero(n)) {
      ctrl.reset(state, Vec::Zero(n));
    }
  };
  nb::class_<PyController>(m, "HybridController", "The hybrid force/velocity law, eqs. (16)-(23) corrected.")
      .def(
          "__init__",
          [](PyController* c, int n, const std::optional<HybridControllerParams>& params, const std::optional<double>& dt,
             const std::optional<double>& observer_rate, const std::optional<bool>& include_gravity,
             const std::optional<sim::Scenario>& s, nb::handle q_lower, nb::handle q_upper) {
            checkedN(n, 1);  // before the defaults, which are sized by it
            if (s) {
              scenarioExcludes("params", params.has_value());
              scenarioExcludes("dt", dt.has_value());
              scenarioExcludes("observer_rate", observer_rate.has_value());
              scenarioExcludes("include_gravity", include_gravity.has_value());
              scenarioExcludes("q_lower", !q_lower.is_none());
              scenarioExcludes("q_upper", !q_upper.is_none());
              new (c) PyController(n, s->controller.control, s->dt, s->controller.observer.gain.minCoeff(),
                                   !s->controller.robot_compensates_gravity, s->model->positionLower(),
                                   s->model->positionUpper());
              return;
            }
            if (!observer_rate) argError("observer_rate: the residual's gain K_I [1/s] must be given (the lag of F_hat), or a scenario");
            if (q_lower.is_none() != q_upper.is_none()) argError("q_lower, q_upper: give both joint limits [rad], or neither");
            const Vec lo = q_lower.is_none() ? Vec() : vecArg("q_lower", q_lower, n);
            const Vec hi = q_upper.is_none() ? Vec() : vecArg("q_upper", q_upper, n);
            new (c) PyController(n, params ? *params : defaultsFor<HybridControllerParams>(n), periodArg(dt), *observer_rate,
                                 include_gravity.value_or(false), lo, hi);
          },
          "n"_a, "params"_a = nb::none(), "dt"_a = nb::none(), "observer_rate"_a = nb::none(),
          "include_gravity"_a = nb::none(), "scenario"_a = nb::none(), "q_lower"_a = nb::none(), "q_upper"_a = nb::none(),
          "params: HybridControllerParams (else the defaults); dt [s]; observer_rate [1/s]: the residual's gain K_I, "
          "the lag of F_hat; include_gravity: add g(q) (false: the robot compensates it); q_lower, q_upper [rad]: the "
          "joint limits, required when params.K_JL > 0. A scenario gives all six as the pipeline would.")
      .def("reset", [](PyController& c, nb::handle q) { c.ctrl.reset(c.state, vecArg("q", q, c.ctrl.n())); }, "q"_a,
           "Clears the integral; q is the null-space posture reference.")
      .def(
          "compute",
          [](PyController& c, const RobotData& d, nb::handle q, nb::handle dq, nb::handle R, nb::handle F_hat,
             double F_d, nb::handle nu_d, nb::handle dnu_d, bool hold_integral) -> std::optional<Vec> {
            const int n = c.ctrl.n();
            requireJoints("HybridController", n, d.M.rows());
            const Vec qv = vecArg("q", q, n), dqv = vecArg("dq", dq, n);
            const Eigen::Matrix3d Rm = matArg("R", R, 3, 3);
            const Eigen::Vector3d F = vecArg("F_hat", F_hat, 3);
            ControlReference ref;
            ref.F_d = finiteArg("F_d", F_d);
            ref.nu_d = vecArg("nu_d", nu_d, 2);
            ref.dnu_d = vecArg("dnu_d", dnu_d, 2);
            if (!c.ctrl.compute(d, qv, dqv, Rm, F, ref, hold_integral, c.state, c.tau, c.diag)) return std::nullopt;
            return Vec(c.tau);
          },
          "data"_a, "q"_a, "dq"_a, "R"_a, "F_hat"_a, "F_d"_a, "nu_d"_a, "dnu_d"_a, "hold_integral"_a = false,
          "The joint torque [N m], or None if the law gives none: the contact is singular (J_c's inverse "
          "inertia below min_inverse_inertia), or the torque overflows (inputs so large that it is not finite; the "
          "state is then reset). data: after compute_dynamics and "
          "compute_contact_kinematics at (q, dq). hold_integral: anti-windup (the last torque was clipped).");

}

// the supervisor
void bindSupervisor(nb::module_& m) {
  // ---- supervisor (keeps its state) ----
  struct PySupervisor {
    Supervisor sup;
    SupervisorState state;
  };
  nb::class_<PySupervisor>(m, "Supervisor", "Engage / stop / hold logic, with the safety limits.")
      .def(
          "__init__",
          [](PySupervisor* s, const std::optional<SupervisorParams>& params, const std::optional<double>& dt) {
            new (s) PySupervisor{Supervisor(params ? *params : SupervisorParams{}, periodArg(dt)), {}};
          },
          "params"_a = nb::none(), "dt"_a = nb::none(), "params: SupervisorParams (else the defaults); dt [s], required.")
      .def(
          "step",
          [](PySupervisor& s, double force, double F_d, bool observer_ready, bool contact_available, int rank,
             double sigma_min, bool frame_ok, double contact_speed, double joint_speed, double joint_margin,
             double joint_speed_ratio, double contact_age, double misfit) {
            SupervisorInput in;
            in.force = force;
            in.F_d = F_d;
            in.engage = {observer_ready, contact_available, rank, sigma_min, frame_ok};
            in.contact_speed = contact_speed;
            in.joint_speed = joint_speed;
            in.joint_margin = joint_margin;
            in.joint_speed_ratio = joint_speed_ratio;
            in.contact_age = contact_age;
            in.misfit = misfit;
            // finite, and the physical ranges (a negative speed or singular value is a caller's bug);
            // joint_margin may be negative (beyond a limit)
            struct Arg {
              const char* name;
              double x;
              bool non_negative;
            };
            for (const Arg& a : {Arg{"force", force, true}, Arg{"F_d", F_d, false}, Arg{"sigma_min", sigma_min, true},
                                 Arg{"contact_speed", contact_speed, true}, Arg{"joint_speed", joint_speed, true},
                                 Arg{"joint_margin", joint_margin, false},
                                 Arg{"joint_speed_ratio", joint_speed_ratio, true}, Arg{"contact_age", contact_age, true},
                                 Arg{"misfit", misfit, false}}) {
              finiteArg(a.name, a.x);
              if (a.non_negative && a.x < 0.0) argError(std::string(a.name) + ": must be >= 0 (got " + detail::str(a.x) + ")");
            }
            if (rank < 0 || rank > 3)
              argError("rank: must be an integer in [0, 3] (got " + std::to_string(rank) + ")");
            if (!(F_d > 0.0)) argError("F_d: must be > 0 N (got " + detail::str(F_d) + ")");
            // in this order: the mode first, then the stop reason the same step set
            const std::string mode = toString(s.sup.step(s.state, in));
            const std::string reason = toString(s.state.stop_reason);
            return std::make_pair(mode, reason);
          },
          "force"_a, "F_d"_a = 15.0, "observer_ready"_a = true, "contact_available"_a = true, "rank"_a = 3,
          "sigma_min"_a = 1.0, "frame_ok"_a = true, "contact_speed"_a = 0.0, "joint_speed"_a = 0.0,
          "joint_margin"_a = 1e9, "joint_speed_ratio"_a = 0.0, "contact_age"_a = 0.0, "misfit"_a = -1.0,
          "One period (dt). The engage conditions (observer_ready ... frame_ok, contact_age, joint_margin) are "
          "checked in one place; engage_blocker says which failed. misfit [N m]: the camera-free localizer's fit "
          "this cycle (< 0: none). Returns (mode, stop_reason).")
      .def(
          "stop", [](PySupervisor& s, const std::string& reason) { s.sup.stop(s.state, stopReasonFrom(reason)); },
          "reason"_a = std::string("law_unusable"), "engaged -> stopping now, without a step (the law cannot run)")
      .def_prop_ro("mode", [](const PySupervisor& s) { return std::string(toString(s.state.mode)); })
      .def_prop_ro("engage_blocker", [](const PySupervisor& s) { return std::string(toString(s.state.engage_blocker)); })
      .def("reset", [](PySupervisor& s) { s.sup.reset(s.state); });
}

// the scenario and the runner
void bindScenario(nb::module_& m) {
  // ---- scenario, pipeline, runner ----
  nb::class_<sim::Scenario>(m, "Scenario", "A loaded, validated scenario (YAML).")
      .def_ro("name", &sim::Scenario::name)
      .def_ro("urdf", &sim::Scenario::urdf)
      .def_ro("duration", &sim::Scenario::duration)
      .def_ro("dt", &sim::Scenario::dt, "control period [s]")
      .def_prop_rw(
          "controller", [](sim::Scenario& s) -> PipelineParams& { return s.controller; },
          [](sim::Scenario& s, const PipelineParams& p) { s.controller = p; }, nb::rv_policy::reference_internal,
          "its PipelineParams, in place: s.controller.supervisor.rest_time = 0.08 changes what run_scenario(s) "
          "runs (checked again when the pipeline is built)")
      .def_prop_ro("model", [](const sim::Scenario& s) { return std::const_pointer_cast<RobotModel>(s.model); },
                   "its RobotModel (parsed once at load, with the armature)")
      .def_prop_ro("armature", [](const sim::Scenario& s) { return Vec(s.armature); })
      .def_prop_ro("q0", [](const sim::Scenario& s) { return Vec(s.q0); }, "initial joint positions [rad]")
      .def_prop_ro("touch_link", [](const sim::Scenario& s) { return s.touch.link; }, "human.link (the simulated hand's; ground truth)")
      .def_prop_ro("human2_link", [](const sim::Scenario& s) { return s.human2.touch.link; },
                   "human2.link: the second hand's link (0: no second hand; `hfvc run` only)")
      .def_prop_ro("touch_point", [](const sim::Scenario& s) { return Eigen::Vector3d(s.touch.p_link); },
                   "human.point [m, link frame] (ground truth)")
      .def_prop_ro("touch_direction", [](const sim::Scenario& s) { return Eigen::Vector3d(s.human.direction.normalized()); },
                   "human.direction, normalized: the push direction [world] before its wander (ground truth)")
      .def_prop_ro("human_times", [](const sim::Scenario& s) {
            const auto& h = s.human;
            return std::map<std::string, double>{{"t_approach", h.t_approach}, {"approach_time", h.approach_time},
                                                 {"push_time", h.push_time}, {"t_extra_push", h.t_extra_push},
                                                 {"t_release", h.t_release}, {"release_time", h.release_time}};
          }, "the human timeline [s]: t_approach, approach_time, push_time, t_extra_push, t_release, release_time")
      .def_prop_ro("reference_F_d", [](const sim::Scenario& s) { return s.reference.F_d; }, "reference.F_d [N]")
      .def_prop_ro("reference_type", [](const sim::Scenario& s) {
            return std::string(s.reference.type == sim::ReferenceType::kConstant ? "constant" : "circle"); })
      .def_prop_ro("reference_nu_d", [](const sim::Scenario& s) { return Eigen::Vector2d(s.reference.nu_d); })
      .def_prop_ro("reference_radius", [](const sim::Scenario& s) { return s.reference.radius; })
      .def(
          "reference_at",
          [](const sim::Scenario& s, double t, double t_engage) {
            ControlReference ref;
            ref.F_d = s.reference.F_d;
            sim::setReference(s.reference, t, t_engage, ref);
            return std::make_pair(Eigen::Vector2d(ref.nu_d), Eigen::Vector2d(ref.dnu_d));
          },
          "t"_a, "t_engage"_a, "(nu_d, dnu_d) at t [s], timed from engagement at t_engage (NaN: not engaged: zero), "
          "as hfvc run computes them; F_d is reference_F_d")
      .def_prop_ro("franka", [](const sim::Scenario& s) {
            const auto& f = s.franka;
            nb::dict d;
            d["handle_link"] = f.handle.link > 0 ? f.handle.link : s.touch.link;
            d["handle_point"] = Eigen::Vector3d(f.handle.link > 0 ? f.handle.p_link : s.touch.p_link);
            d["collision_torque"] = f.collision_torque;
            d["collision_force"] = f.collision_force;
            d["max_cycle_time"] = f.max_cycle_time;
            d["max_overruns"] = f.max_overruns;
            d["settle_time"] = f.settle_time;
            return d;
          }, "the franka.* keys (a copy; handle_link/handle_point resolved to human.* when franka.handle_link is 0)");

  struct PyResultDir {
    std::unique_ptr<sim::ResultDir> dir;
  };
  nb::class_<PyResultDir>(m, "ResultDir",
                          "An output folder written as hfvc run writes its own (docs/simulation.md#output-folder): "
                          "files go into `staging`; commit() swaps them into place atomically, replacing only an "
                          "earlier hfvc result; close() without commit() removes the staging folder.")
      .def(
          "__init__",
          [](PyResultDir* d, const std::string& path) {
            try {
              new (d) PyResultDir{std::make_unique<sim::ResultDir>(path)};
            } catch (const sim::ResultDirError& e) {
              argError(e.what());
            }
          },
          "path"_a)
      .def_prop_ro("staging", [](const PyResultDir& d) { return d.dir ? d.dir->staging().string() : std::string(); })
      .def_prop_ro("target", [](const PyResultDir& d) { return d.dir ? d.dir->target().string() : std::string(); })
      .def("commit",
           [](PyResultDir& d) {
             if (!d.dir) argError("ResultDir: already closed");
             try {
               d.dir->commit();
             } catch (const sim::ResultDirError& e) {
               argError(e.what());
             }
           })
      .def("close", [](PyResultDir& d) { d.dir.reset(); }, "removes the staging folder unless committed");

  nb::class_<sim::HumanPartner>(m, "HumanPartner",
                                "The simulated person's hand (the same model as hfvc run's): a compliant, unilateral "
                                "contact on a link point with the scenario's timeline. For simulators only.")
      .def("__init__", [](sim::HumanPartner* h, const sim::Scenario& s) { new (h) sim::HumanPartner(s.human); },
           "scenario"_a, "the scenario's human.* parameters")
      .def("reset",
           [](sim::HumanPartner& h, nb::handle x0) {
             const Vec x = vecArg("x0", x0, 3);
             if (!x.allFinite()) argError("x0: must be finite");
             h.reset(Eigen::Vector3d(x));
           },
           "x0"_a, "the hand starts relative to the contact point's world position x0 [m] at t = 0")
      .def(
          "force",
          [](sim::HumanPartner& h, double t, nb::handle x, nb::handle xd) {
            const Vec xv = vecArg("x", x, 3), xdv = vecArg("xd", xd, 3);
            if (!std::isfinite(t) || !xv.allFinite() || !xdv.allFinite())
              argError("HumanPartner.force: t, x and xd must be finite");
            // a finite but absurd point gives no force (it is away from the hand) yet moves the hand
            // there: the calls after it would push with ~1e185 N
            if (xv.cwiseAbs().maxCoeff() > 1e3 || xdv.cwiseAbs().maxCoeff() > 1e3 || std::abs(t) > 1e9)
              argError("HumanPartner.force: |x| and |xd| must be <= 1e3 m and m/s, |t| <= 1e9 s (got max |x| = " +
                       detail::str(xv.cwiseAbs().maxCoeff()) + ", max |xd| = " + detail::str(xdv.cwiseAbs().maxCoeff()) +
                       ", t = " + detail::str(t) + ")");
            // on a copy: force() advances the hand's state, which a refused call must leave as it was
            sim::HumanPartner next = h;
            const Eigen::Vector3d f = next.force(t, Eigen::Vector3d(xv), Eigen::Vector3d(xdv));
            // finite but absurd inputs (|x| ~ 1e308 times the stiffness) overflow
            if (!f.allFinite())
              argError("HumanPartner.force: the force overflows at t = " + detail::str(t) + " s, max |x| = " +
                       detail::str(xv.cwiseAbs().maxCoeff()) + " m, max |xd| = " + detail::str(xdv.cwiseAbs().maxCoeff()) +
                       " m/s: give a physical time and point");
            h = next;
            return f;
          },
          "t"_a, "x"_a, "xd"_a,
          "force on the robot [N, world] at time t [s] (non-decreasing) for the point at x [m] moving at xd [m/s]")
      .def("direction", [](const sim::HumanPartner& h, double t) { return Eigen::Vector3d(h.direction(t)); }, "t"_a)
      .def_prop_ro("hand", [](const sim::HumanPartner& h) { return Eigen::Vector3d(h.hand()); },
                   "hand surface point at the last force() call [m, world]");
  m.def("log_column_names", [](int n) { checkedN(n, 1); return sim::logColumnNames(n); }, "n"_a,
        "the columns of hfvc run's log (log.npy / log.csv), in order, for n joints");
  m.def(
      "enum_names",
      []() {
        // (each name function gives `past_last` for the first code past the last one)
        auto names = [](auto to_string, auto first, const char* past_last = "unknown") {
          std::vector<std::string> v;
          for (int i = 0;; ++i) {
            const std::string s = to_string(static_cast<decltype(first)>(i));
            if (s == past_last) break;
            v.push_back(s);
          }
          return v;
        };
        std::map<std::string, std::vector<std::string>> d;
        d["mode"] = names([](Mode x) { return toString(x); }, Mode::kIdle);
        d["stop_reason"] = names([](StopReason x) { return toString(x); }, StopReason::kNone);
        d["engage_blocker"] = names([](EngageBlocker x) { return toString(x); }, EngageBlocker::kNone);
        d["frame_status"] = names([](FrameStatus x) { return frameStatusName(x); }, FrameStatus::kOk);
        d["loc_status"] = names([](LocalizationStatus x) { return localizationStatusName(x); }, LocalizationStatus::kValid, "?");
        return d;
      },
      "the names of the log's coded columns, by code: {mode, stop_reason, engage_blocker, frame_status, loc_status}");
  m.def(
      "load_scenario",
      [](const std::string& path, const std::map<std::string, std::string>& sets, const std::string& root) {
        return sim::loadScenario(path, overrides(sets), root);
      },
      "path"_a, "sets"_a = std::map<std::string, std::string>{}, "repo_root"_a = std::string("."),
      "Loads and validates a scenario; `sets` as the CLI's --set key=value.");
  m.def(
      "scenario_params",
      []() {
        std::vector<std::map<std::string, std::string>> rows;
        for (const auto& p : sim::scenarioSchema())
          rows.push_back({{"key", p.key}, {"type", p.type}, {"unit", p.unit}, {"default", p.default_value},
                          {"range", p.range}, {"description", p.description}});
        return rows;
      },
      "Every scenario key with its type, unit, default, range and description (as `hfvc params`).");

}

// the pipeline, its output, and the scenario runner
void bindPipelineClass(nb::module_& m) {
  nb::class_<PyOutput>(m, "PipelineOutput", "Everything the pipeline computed in one cycle (a copy).")
      .def_prop_ro("tau", [](const PyOutput& o) { return Vec(o.out.tau); }, "commanded torque [N m] (without g if the robot adds it)")
      .def_prop_ro("mode", [](const PyOutput& o) { return std::string(toString(o.out.mode)); })
      .def_prop_ro("mode_changed", [](const PyOutput& o) { return o.out.mode_changed; })
      .def_prop_ro("stop_reason", [](const PyOutput& o) { return std::string(toString(o.out.stop_reason)); })
      .def_prop_ro("engage_blocker", [](const PyOutput& o) { return std::string(toString(o.out.engage_blocker)); })
      .def_prop_ro("frame_status", [](const PyOutput& o) { return std::string(frameStatusName(o.out.frame_status)); })
      .def_prop_ro("F_hat", [](const PyOutput& o) { return Eigen::Vector3d(o.out.force.F); }, "estimated force [N, world]")
      .def_prop_ro("sigma", [](const PyOutput& o) { return Eigen::Vector3d(o.out.force.sigma); }, "singular values of J_c [m]")
      .def_prop_ro("rank", [](const PyOutput& o) { return o.out.force.rank; })
      .def_prop_ro("R", [](const PyOutput& o) { return Eigen::Matrix3d(o.out.R); }, "task frame (world <- task)")
      .def_prop_ro("contact_available", [](const PyOutput& o) { return o.out.contact_available; })
      .def_prop_ro("contact_link", [](const PyOutput& o) { return o.out.contact.link; })
      .def_prop_ro("contact_point", [](const PyOutput& o) { return Eigen::Vector3d(o.out.contact.p_link); }, "[m, link frame]")
      .def_prop_ro("x_c", [](const PyOutput& o) { return Eigen::Vector3d(o.out.x_c); }, "[m, world]")
      .def_prop_ro("xdot_c", [](const PyOutput& o) { return Eigen::Vector3d(o.out.xdot_c); }, "[m/s, world]")
      .def_prop_ro("a_c", [](const PyOutput& o) { return Eigen::Vector3d(o.out.control.a_c); }, "task-frame acceleration command [m/s^2] (the law's: valid while engaged, else its last value)")
      .def_prop_ro("tx_dot", [](const PyOutput& o) { return Eigen::Vector3d(o.out.control.tx_dot); }, "contact velocity, task frame [m/s] (valid while engaged)")
      .def_prop_ro("nu", [](const PyOutput& o) { return Eigen::Vector2d(o.out.control.nu); }, "(u, v) velocity [m/s] (valid while engaged)")
      .def_prop_ro("e_f", [](const PyOutput& o) { return o.out.control.e_f; }, "F_d - |F_hat| [N] (valid while engaged)")
      .def_prop_ro("lambda_min", [](const PyOutput& o) { return o.out.control.lambda_min; }, "[1/kg] (valid while engaged)")
      .def_prop_ro("windup", [](const PyOutput& o) { return o.out.control.windup; })
      .def_prop_ro("force_speed_limited", [](const PyOutput& o) { return o.out.control.force_speed_limited; })
      .def_prop_ro("K_hat", [](const PyOutput& o) { return o.out.control.K_hat; }, "estimated contact stiffness [N/m] (engaged)")
      .def_prop_ro("k_f_scale", [](const PyOutput& o) { return o.out.control.k_f_scale; }, "force-gain scale in (0, 1] (valid while engaged)")
      .def_prop_ro("torque_saturated", [](const PyOutput& o) { return o.out.torque_saturated; })
      .def_prop_ro("F_d", [](const PyOutput& o) { return o.out.F_d; }, "desired force used, after the cap [N]")
      .def_prop_ro("F_d_capped", [](const PyOutput& o) { return o.out.F_d_capped; })
      .def_prop_ro("joint_margin", [](const PyOutput& o) { return o.out.joint_margin; }, "[rad]")
      .def_prop_ro("residual", [](const PyOutput& o) { return o.residual; }, "r [N m]")
      .def_prop_ro(
          "localization",
          [](const PyOutput& o) {
            const ProprioceptiveFix& f = o.out.localization;
            nb::dict d;
            d["status"] = std::string(localizationStatusName(f.status));
            d["link"] = f.contact.link;
            d["point_link"] = Eigen::Vector3d(f.contact.p_link);
            d["point"] = Eigen::Vector3d(f.point);
            d["normal"] = Eigen::Vector3d(f.normal);
            d["F"] = Eigen::Vector3d(f.F);
            d["fit"] = f.fit;
            d["residual_norm"] = f.residual_norm;
            d["alternative_fit"] = f.alternative_fit;
            d["tracked"] = f.tracked;
            d["best_fit"] = f.best_fit;
            d["from_prior"] = f.from_prior;
            return d;
          },
          "the proprioceptive localizer's answer this cycle (localization.source proprioceptive or fused; else "
          "status 'no_force' and zeros): {status, link, point_link [m, link frame], point [m, world], normal, "
          "F [N, world], fit and residual_norm [N m], alternative_fit [N m], tracked (the previous valid fix was kept: localization.proprioceptive.tracking), best_fit [N m] (the best single push this cycle; the misfit stop uses it), from_prior (fused: the camera's fix placed the push)}")
      .def_prop_ro("localization_used", [](const PyOutput& o) { return o.out.localization_used; },
                   "its fix went into the contact mean this cycle (fused: inside the gate)");

  nb::class_<PyPipeline>(m, "Pipeline", "The whole chain, one update() per control period.")
      .def(
          "__init__",
          [](PyPipeline* p, const std::shared_ptr<RobotModel>& model, const std::optional<PipelineParams>& params,
             const std::optional<double>& dt, const std::optional<sim::Scenario>& s) {
            if (s) {
              scenarioExcludes("params", params.has_value());
              scenarioExcludes("dt", dt.has_value());
              if (model && model.get() != s->model.get())
                argError("model: not the scenario's robot model; omit it or give scenario.model (the scenario's URDF "
                         "with its armature)");
              new (p) PyPipeline(std::const_pointer_cast<RobotModel>(s->model), s->controller, s->dt);
              return;
            }
            if (!model) argError("model: a RobotModel must be given, or a scenario");
            new (p) PyPipeline(model, params ? *params : PipelineParams::defaults(model->n()), periodArg(dt));
          },
          "model"_a.none() = nb::none(), "params"_a = nb::none(), "dt"_a = nb::none(), "scenario"_a = nb::none(),
          "model: a RobotModel; params: PipelineParams (else PipelineParams.defaults(model.n)); dt: the control "
          "period [s], required. Or scenario=: its model, parameters and period.")
      .def("update", &PyPipeline::update, "q"_a, "dq"_a, "tau_msr"_a, "g_robot"_a, "contact_link"_a = 0,
           "contact_point"_a = nb::none(), "contact_age"_a = 0.0, "F_d"_a = 15.0,
           "nu_d"_a = Eigen::Vector2d::Zero(), "dnu_d"_a = Eigen::Vector2d::Zero(),
           "One cycle; returns a PipelineOutput (tau, mode, stop_reason, engage_blocker, F_hat, ...).")
      .def("copy_params", [](const PyPipeline& p) { return p.pipe->params(); },
           "a copy of its PipelineParams (the pipeline's own are fixed at construction)")
      .def_prop_ro("dt", [](const PyPipeline& p) { return p.pipe->dt(); })
      .def_prop_ro(
          "gravity_fit",
          [](const PyPipeline& p) {
            const GravityFitState& f = p.pipe->gravityFit();
            nb::dict d;
            d["fitted"] = f.fitted;
            d["rejected"] = f.rejected;
            d["scale"] = f.scale;
            d["mass"] = f.mass;
            d["moment"] = Eigen::Vector3d(f.moment);
            d["dg"] = Vec(f.dg);
            d["dg0"] = Vec(f.dg0);
            return d;
          },
          "the gravity fit to the start-up tare (observer.gravity_fit): fitted, rejected, scale, mass [kg], moment "
          "m c [kg m], dg at the last pose and dg0 at the tare pose [N m]")
      .def("reset", [](PyPipeline& p) { p.pipe->reset(); });

  m.def(
      "run_scenario",
      [](const sim::Scenario& s) {
        sim::RunResult r;
        {
          nb::gil_scoped_release release;
          r = sim::runExperiment(s);
        }
        nb::dict log;
        for (std::size_t i = 0; i < r.log.names.size(); ++i) {
          const auto& c = r.log.columns[i];
          log[r.log.names[i].c_str()] = Vec(Eigen::Map<const Vec>(c.data(), static_cast<Eigen::Index>(c.size())));
        }
        nb::dict metrics, events;
        for (const auto& [k, v] : r.metrics) metrics[k.c_str()] = v.value;
        for (const auto& [k, v] : r.events) events[k.c_str()] = v;
        nb::dict out;
        out["log"] = log;
        out["metrics"] = metrics;
        out["events"] = events;
        out["wall_time"] = r.wall_time;
        out["name"] = r.scenario_name;
        return out;
      },
      "scenario"_a, "Runs the closed-loop simulation; returns {log: {column: array}, metrics, events, wall_time}.");
}

}  // namespace

NB_MODULE(_hfvc, m) {
  // the source tree this module was built from: the CLI's repository root (robot.urdf's models/)
  m.attr("source_dir") = HFVC_SOURCE_DIR;
  m.doc() = "hfvc: hybrid force/velocity control for physical human-robot collaboration (C++ core)";
  nb::register_exception_translator([](const std::exception_ptr& p, void*) {
    try {
      std::rethrow_exception(p);
    } catch (const ConfigError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const std::invalid_argument& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });

  bindModel(m);
  bindParameters(m);
  bindObserver(m);
  bindEstimatorAndFrame(m);
  bindController(m);
  bindSupervisor(m);
  bindScenario(m);
  bindPipelineClass(m);
}
