// hfvc Python bindings (nanobind): the chain's stages with NumPy arrays in and out, the whole
// pipeline, and the scenario runner. Arrays are copied at the boundary (Eigen <-> NumPy);
// nothing here is meant for a hard real-time loop: that is the C++ library's job.
//
// Units and frames are the C++ library's (docs/conventions.md): rad, rad/s, N m, N, m, world
// frame = robot base. Errors: hfvc::ConfigError and std::invalid_argument become ValueError.
#include "hfvc/common/validation.hpp"
#include "hfvc/estimator/force_estimator.hpp"
#include "hfvc/frame/task_frame.hpp"
#include "hfvc/controller/hybrid_controller.hpp"
#include "hfvc/model/robot_model.hpp"
#include "hfvc/observer/residual_observer.hpp"
#include "hfvc/pipeline.hpp"
#include "hfvc/supervisor/supervisor.hpp"
#include "hfvc/sim/experiment.hpp"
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

#include <memory>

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

int checkedN(int n, int lo) {
  if (n < lo || n > 1000) argError("n: must be in [" + std::to_string(lo) + ", 1000] joints (got " + std::to_string(n) + ")");
  return n;
}

void requireLink(const char* name, int link, int n) {
  if (link < 1 || link > n)
    argError(std::string(name) + ": must be in [1, " + std::to_string(n) + "] (got " + std::to_string(link) + ")");
}

std::vector<std::pair<std::string, std::string>> overrides(const std::map<std::string, std::string>& sets) {
  return {sets.begin(), sets.end()};
}

// A pipeline with its own Measurements/ControlReference, for per-cycle calls from Python.
struct PyPipeline {
  std::shared_ptr<const RobotModel> model;
  std::unique_ptr<Pipeline> pipe;
  Measurements meas;
  ControlReference ref;

  PyPipeline(std::shared_ptr<const RobotModel> m, const PipelineParams& p)
      : model(std::move(m)), pipe(std::make_unique<Pipeline>(*model, p)) {
    meas.resize(model->n());
  }

  // Shapes and dtypes are checked here (ValueError). Values are the pipeline's to judge, as in
  // C++: a NaN, an implausible sample or a contact on no link is a fault (mode "fault", zero
  // torque, the stop reason says which), never an exception in the control loop.
  nb::dict update(nb::handle q, nb::handle dq, nb::handle tau_msr, nb::handle g_robot, int contact_link,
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
    const PipelineOutput& o = pipe->update(meas, ref);
    nb::dict d;
    d["tau"] = Vec(o.tau);
    d["mode"] = std::string(toString(o.mode));
    d["stop_reason"] = std::string(toString(o.stop_reason));
    d["engage_blocker"] = std::string(toString(o.engage_blocker));
    d["F_hat"] = Eigen::Vector3d(o.force.F);
    d["sigma"] = Eigen::Vector3d(o.force.sigma);
    d["rank"] = o.force.rank;
    d["R"] = Eigen::Matrix3d(o.R);
    d["frame_status"] = static_cast<int>(o.frame_status);
    d["x_c"] = Eigen::Vector3d(o.x_c);
    d["xdot_c"] = Eigen::Vector3d(o.xdot_c);
    d["nu"] = Eigen::Vector2d(o.control.nu);
    d["K_hat"] = o.control.K_hat;          // estimated contact stiffness [N/m] (engaged only)
    d["k_f_scale"] = o.control.k_f_scale;  // force-gain scale in (0, 1]
    d["residual"] = Vec(pipe->observerState().r);
    d["torque_saturated"] = o.torque_saturated;
    d["F_d"] = o.F_d;
    d["F_d_capped"] = o.F_d_capped;
    d["mode_changed"] = o.mode_changed;
    d["joint_margin"] = o.joint_margin;
    d["contact_available"] = o.contact_available;
    return d;
  }
};

}  // namespace

NB_MODULE(_hfvc, m) {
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

  // ---- model ----
  nb::class_<RobotModel>(m, "RobotModel", "The robot's constant description (Pinocchio model, limits, geometry).")
      .def_static(
          "from_urdf",
          [](const std::string& path, nb::handle armature) {
            if (armature.is_none()) return std::make_shared<RobotModel>(RobotModel::fromUrdf(path));
            const int n = RobotModel::fromUrdf(path).n();
            return std::make_shared<RobotModel>(RobotModel::fromUrdf(path, vecArg("armature", armature, n)));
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
      },
      "model"_a, "data"_a, "q"_a, "dq"_a, "M, C, g, C dq, C^T dq, p at (q [rad], dq [rad/s]) into data.");
  m.def(
      "compute_contact_kinematics",
      [](const std::shared_ptr<RobotModel>& model, RobotData& d, int link, nb::handle p_link) {
        requireData(*model, d);
        requireLink("link", link, model->n());
        const ContactPoint c{link, vecArg("p_link", p_link, 3)};
        model->validateContact(c, 1.0);
        computeContactKinematics(*model, d, c);
      },
      "model"_a, "data"_a, "link"_a, "p_link"_a, "x_c, xdot_c, J_c, J_c' dq of a point of link k (1..n), after compute_dynamics.");

  // ---- observer (keeps its state) ----
  struct PyObserver {
    ResidualObserver obs;
    ResidualObserverState state;
    PyObserver(int n, const Vec& K_I, double dt) : obs(n, ResidualObserverParams{K_I, dt}), state(obs.makeState()) {}
  };
  nb::class_<PyObserver>(m, "ResidualObserver", "The momentum residual r, eq. (7); keeps its state.")
      .def(
          "__init__",
          [](PyObserver* o, int n, nb::handle K_I, double dt) {
            checkedN(n, 1);  // before K_I's shape, which depends on it
            new (o) PyObserver(n, vecArg("K_I", K_I, n), dt);
          },
          "n"_a, "K_I"_a, "dt"_a = 1e-3, "K_I [1/s] per joint, dt [s].")
      .def(
          "update",
          [](PyObserver& o, nb::handle p, nb::handle tau, nb::handle beta) {
            const int n = o.obs.n();
            const Vec pv = vecArg("p", p, n), tv = vecArg("tau", tau, n), bv = vecArg("beta", beta, n);
            o.obs.update(o.state, pv, tv, bv);
            return Vec(o.state.r);
          },
          "p"_a, "tau"_a, "beta"_a, "One sample: p = M dq, tau over the last sample, beta = C^T dq - g. Returns r.")
      .def("reset", [](PyObserver& o) { o.obs.reset(o.state); })
      .def_prop_ro("r", [](const PyObserver& o) { return Vec(o.state.r); });

  // ---- estimator ----
  nb::class_<ForceEstimator>(m, "ForceEstimator", "F_hat = (J_c^T)^# r, eq. (9).")
      .def("__init__", [](ForceEstimator* e, int n) { new (e) ForceEstimator(checkedN(n, 3)); }, "n"_a)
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
      .def(nb::init<>())
      .def(
          "update",
          [](PyFrame& f, nb::handle F_hat) {
            const Eigen::Vector3d F = vecArg("F_hat", F_hat, 3);
            const FrameStatus s = f.frame.update(f.state, F, f.R);
            return std::make_pair(static_cast<int>(s), Eigen::Matrix3d(f.R));
          },
          "F_hat"_a, "Returns (status: 0 ok, 1 fallback, 2 no frame; R, world <- task).");

  // ---- controller (keeps its state) ----
  struct PyController {
    HybridController ctrl;
    HybridControllerState state;
    HybridControllerDiagnostics diag;
    Vec tau;
    PyController(int n, const HybridControllerParams& p) : ctrl(n, p), tau(Vec::Zero(n)) { ctrl.reset(state, Vec::Zero(n)); }
  };
  nb::class_<PyController>(m, "HybridController", "The hybrid force/velocity law, eqs. (16)-(23) corrected.")
      .def(
          "__init__",
          [](PyController* c, int n, const std::optional<sim::Scenario>& s) {
            checkedN(n, 1);  // before the defaults, which are sized by it
            new (c) PyController(n, (s ? s->controller : PipelineParams::defaults(n)).controllerParams());
          },
          "n"_a, "scenario"_a = nb::none(), "Gains from a scenario's controller.control, else the defaults.")
      .def("reset", [](PyController& c, nb::handle q) { c.ctrl.reset(c.state, vecArg("q", q, c.ctrl.n())); }, "q"_a,
           "Clears the integral; q is the null-space posture reference.")
      .def(
          "compute",
          [](PyController& c, const RobotData& d, nb::handle q, nb::handle dq, nb::handle R, nb::handle F_hat,
             double F_d, nb::handle nu_d, nb::handle dnu_d) -> std::optional<Vec> {
            const int n = c.ctrl.n();
            requireJoints("HybridController", n, d.M.rows());
            const Vec qv = vecArg("q", q, n), dqv = vecArg("dq", dq, n);
            const Eigen::Matrix3d Rm = matArg("R", R, 3, 3);
            const Eigen::Vector3d F = vecArg("F_hat", F_hat, 3);
            ControlReference ref;
            ref.F_d = finiteArg("F_d", F_d);
            ref.nu_d = vecArg("nu_d", nu_d, 2);
            ref.dnu_d = vecArg("dnu_d", dnu_d, 2);
            if (!c.ctrl.compute(d, qv, dqv, Rm, F, ref, c.state, c.tau, c.diag)) return std::nullopt;
            return Vec(c.tau);
          },
          "data"_a, "q"_a, "dq"_a, "R"_a, "F_hat"_a, "F_d"_a, "nu_d"_a, "dnu_d"_a,
          "The joint torque [N m], or None if the contact is singular. data: after compute_dynamics and "
          "compute_contact_kinematics at (q, dq).");

  // ---- supervisor (keeps its state) ----
  struct PySupervisor {
    Supervisor sup;
    SupervisorState state;
  };
  nb::class_<PySupervisor>(m, "Supervisor", "Engage / stop / hold logic, with the safety limits.")
      .def(nb::init<>())
      .def(
          "step",
          [](PySupervisor& s, double force, double F_d, bool can_engage, bool law_ok, double contact_speed,
             double joint_speed, double joint_margin, double joint_speed_ratio, double contact_age) {
            SupervisorInput in;
            in.force = force;
            in.F_d = F_d;
            in.can_engage = can_engage;
            in.law_ok = law_ok;
            in.contact_speed = contact_speed;
            in.joint_speed = joint_speed;
            in.joint_margin = joint_margin;
            in.joint_speed_ratio = joint_speed_ratio;
            in.contact_age = contact_age;
            for (const auto& [name, x] : {std::pair{"force", force}, {"F_d", F_d}, {"contact_speed", contact_speed},
                                          {"joint_speed", joint_speed}, {"joint_margin", joint_margin},
                                          {"joint_speed_ratio", joint_speed_ratio}, {"contact_age", contact_age}})
              finiteArg(name, x);
            // in this order: the mode first, then the stop reason the same step set
            const std::string mode = toString(s.sup.step(s.state, in));
            const std::string reason = toString(s.state.stop_reason);
            return std::make_pair(mode, reason);
          },
          "force"_a, "F_d"_a = 15.0, "can_engage"_a = true, "law_ok"_a = true, "contact_speed"_a = 0.0,
          "joint_speed"_a = 0.0, "joint_margin"_a = 1e9, "joint_speed_ratio"_a = 0.0, "contact_age"_a = 0.0,
          "One period (1 ms by default). Returns (mode, stop_reason).")
      .def("reset", [](PySupervisor& s) { s.sup.reset(s.state); });

  // ---- scenario, pipeline, runner ----
  nb::class_<sim::Scenario>(m, "Scenario", "A loaded, validated scenario (YAML).")
      .def_ro("name", &sim::Scenario::name)
      .def_ro("urdf", &sim::Scenario::urdf)
      .def_ro("duration", &sim::Scenario::duration)
      .def_prop_ro("armature", [](const sim::Scenario& s) { return Vec(s.armature); });
  m.def(
      "load_scenario",
      [](const std::string& path, const std::map<std::string, std::string>& sets, const std::string& root) {
        return sim::loadScenario(path, overrides(sets), root);
      },
      "path"_a, "sets"_a = std::map<std::string, std::string>{}, "repo_root"_a = std::string("."),
      "Loads and validates a scenario; `sets` as the CLI's --set key=value.");

  nb::class_<PyPipeline>(m, "Pipeline", "The whole chain, one update() per control period.")
      .def(
          "__init__",
          [](PyPipeline* p, const std::shared_ptr<RobotModel>& model, const std::optional<sim::Scenario>& s) {
            new (p) PyPipeline(model, s ? s->controller : PipelineParams::defaults(model->n()));
          },
          "model"_a, "scenario"_a = nb::none(), "Controller parameters from a scenario, else the library defaults.")
      .def("update", &PyPipeline::update, "q"_a, "dq"_a, "tau_msr"_a, "g_robot"_a, "contact_link"_a = 0,
           "contact_point"_a = nb::none(), "contact_age"_a = 0.0, "F_d"_a = 15.0,
           "nu_d"_a = Eigen::Vector2d::Zero(), "dnu_d"_a = Eigen::Vector2d::Zero(),
           "One cycle; returns a dict (tau, mode, stop_reason, engage_blocker, F_hat, sigma, rank, R, ...).")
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
