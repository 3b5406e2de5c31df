// The experiment runner: set-up, then one loop of sensors -> pipeline -> plant, with the log
// streamed to sinks and the metrics accumulated row by row (bounded memory).
#include "hfvc/sim/experiment.hpp"

#include "hfvc/common/validation.hpp"

#include <nlohmann/json.hpp>

#include <Eigen/Dense>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <optional>
#include <random>
#include <stdexcept>

namespace hfvc::sim {

void RunResult::writeSummaryJson(const std::string& path) const {
  auto num = [](double v) -> nlohmann::json { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  nlohmann::json j;
  j["scenario"] = scenario_name;
  j["robot_urdf"] = robot_urdf;
  j["duration_s"] = num(duration);
  j["dt_s"] = num(dt);
  j["wall_time_s"] = num(wall_time);
  j["events"] = nlohmann::json::object();
  for (const auto& [k, v] : events) j["events"][k] = num(v);
  j["metrics"] = nlohmann::json::object();
  for (const auto& [k, m] : metrics) j["metrics"][k] = {{"value", num(m.value)}, {"unit", m.unit}, {"description", m.description}};
  std::ofstream out(path);
  if (!out) throw std::runtime_error("summary: cannot write '" + path + "'");
  // invalid UTF-8 in a name is replaced, never an exception
  out << j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
  out.close();
  if (!out) throw std::runtime_error("summary: writing '" + path + "' failed");
}

namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------- one logged cycle
/// Everything a log column or a metric reads at one logged cycle.
struct Sample {
  double t;
  const PipelineOutput& out;
  const RobotReadings& rd;
  const PlantTruth& tr;
  const ResidualObserverState& obs;
  const ControlReference& ref;
  const RobotModel& model;
  bool engaged() const { return out.mode == Mode::kEngaged; }
  double tauRatio() const {
    double ratio = 0;
    for (int i = 0; i < model.n(); ++i) ratio = std::max(ratio, std::abs(out.tau[i] + rd.g_robot[i]) / model.torqueLimit()[i]);
    return ratio;
  }
  double jointMargin() const {
    double margin = std::numeric_limits<double>::infinity();
    for (int i = 0; i < model.n(); ++i)
      margin = std::min({margin, model.positionUpper()[i] - tr.q[i], tr.q[i] - model.positionLower()[i]});
    return margin;
  }
};

/// The log's columns, each declared once with how its value is computed.
struct Column {
  std::string name;
  std::function<double(const Sample&)> value;
};

std::vector<Column> columns(int n) {
  std::vector<Column> c;
  auto add = [&](std::string name, std::function<double(const Sample&)> f) { c.push_back({std::move(name), std::move(f)}); };
  auto joints = [&](const std::string& prefix, std::function<double(const Sample&, int)> f) {
    for (int i = 0; i < n; ++i) add(prefix + std::to_string(i + 1), [f, i](const Sample& s) { return f(s, i); });
  };
  auto xyz = [&](const std::string& prefix, std::function<Eigen::Vector3d(const Sample&)> f) {
    const char* axis[] = {"_x", "_y", "_z"};
    for (int i = 0; i < 3; ++i) add(prefix + axis[i], [f, i](const Sample& s) { return f(s)[i]; });
  };
  auto code = [](auto e) { return static_cast<double>(static_cast<int>(e)); };
  add("t", [](const Sample& s) { return s.t; });
  add("state", [code](const Sample& s) { return code(s.out.mode); });
  joints("q", [](const Sample& s, int i) { return s.rd.q[i]; });
  joints("dq", [](const Sample& s, int i) { return s.rd.dq[i]; });
  joints("tau", [](const Sample& s, int i) { return s.out.tau[i]; });
  joints("r", [](const Sample& s, int i) { return s.obs.r[i]; });
  xyz("Fhat", [](const Sample& s) { return s.out.force.F; });
  xyz("F", [](const Sample& s) { return s.tr.contact_force; });
  xyz("xc", [](const Sample& s) { return s.tr.contact_point; });
  xyz("w", [](const Sample& s) { return Eigen::Vector3d(s.out.R.col(2)); });
  add("nu_u", [](const Sample& s) { return s.engaged() ? s.out.control.nu[0] : kNaN; });
  add("nu_v", [](const Sample& s) { return s.engaged() ? s.out.control.nu[1] : kNaN; });
  add("nud_u", [](const Sample& s) { return s.ref.nu_d[0]; });
  add("nud_v", [](const Sample& s) { return s.ref.nu_d[1]; });
  add("Fhat_norm", [](const Sample& s) { return s.out.force.norm(); });
  add("F_norm", [](const Sample& s) { return s.tr.contact_force.norm(); });
  add("F2_norm", [](const Sample& s) { return s.tr.second_force.norm(); });  // the second hand (0 without one)
  xyz("xc2_dot", [](const Sample& s) { return s.tr.second_velocity; });      // its point's velocity (0 without one)
  add("F_d", [](const Sample& s) { return s.out.F_d; });
  xyz("u", [](const Sample& s) { return Eigen::Vector3d(s.out.R.col(0)); });
  xyz("v", [](const Sample& s) { return Eigen::Vector3d(s.out.R.col(1)); });
  xyz("xc_dot", [](const Sample& s) { return s.tr.contact_velocity; });
  add("nu_true_u", [](const Sample& s) { return s.out.R.col(0).dot(s.tr.contact_velocity); });
  add("nu_true_v", [](const Sample& s) { return s.out.R.col(1).dot(s.tr.contact_velocity); });
  add("rank", [](const Sample& s) { return s.out.force.rank; });
  add("sigma_min", [](const Sample& s) { return s.out.force.sigma_min(); });
  add("contact_valid", [](const Sample& s) { return s.out.contact_available ? 1.0 : 0.0; });
  add("contact_link", [](const Sample& s) { return s.out.contact_available ? s.out.contact.link : 0; });
  add("frame_status", [code](const Sample& s) { return code(s.out.frame_status); });
  add("saturated", [](const Sample& s) { return s.out.torque_saturated ? 1.0 : 0.0; });
  add("tau_ratio", [](const Sample& s) { return s.tauRatio(); });
  add("q_margin", [](const Sample& s) { return s.jointMargin(); });
  add("stop_reason", [code](const Sample& s) { return code(s.out.stop_reason); });
  add("engage_blocker", [code](const Sample& s) { return code(s.out.engage_blocker); });
  add("F_d_capped", [](const Sample& s) { return s.out.F_d_capped ? 1.0 : 0.0; });
  // the contact point the controller uses (world), and the proprioceptive localizer's answer
  xyz("xc_hat", [](const Sample& s) {
    return s.out.contact_available ? s.out.x_c : Eigen::Vector3d::Constant(kNaN);
  });
  add("loc_status", [code](const Sample& s) { return code(s.out.localization.status); });
  add("loc_link", [](const Sample& s) { return s.out.localization.status == LocalizationStatus::kNoForce ? 0 : s.out.localization.contact.link; });
  xyz("loc", [](const Sample& s) {
    return s.out.localization.status == LocalizationStatus::kNoForce || s.out.localization.status == LocalizationStatus::kInvalidInput
               ? Eigen::Vector3d::Constant(kNaN)
               : s.out.localization.point;
  });
  add("loc_fit", [](const Sample& s) { return s.out.localization.fit; });
  add("loc_used", [](const Sample& s) { return s.out.localization_used ? 1.0 : 0.0; });
  add("loc_from_prior", [](const Sample& s) { return s.out.localization.from_prior ? 1.0 : 0.0; });
  add("K_hat", [](const Sample& s) { return s.engaged() ? s.out.control.K_hat : kNaN; });
  add("k_f_scale", [](const Sample& s) { return s.engaged() ? s.out.control.k_f_scale : kNaN; });
  joints("q_true", [](const Sample& s, int i) { return s.tr.q[i]; });
  return c;
}

double rmsOf(double sum_sq, std::size_t count) { return count ? std::sqrt(sum_sq / static_cast<double>(count)) : kNaN; }

// ---------------------------------------------------------------- metrics, row by row
/// Accumulates the metrics from the logged samples as they go by. Memory is bounded: only the
/// contact points of the evaluation window are kept for the path fit, at most kMaxPoints of
/// them (beyond that every other one is dropped and the stride doubles).
class MetricsAccumulator {
 public:
  static constexpr std::size_t kMaxPoints = std::size_t(1) << 20;

  explicit MetricsAccumulator(const Scenario& s) : s_(s), last_fast_(s.human.t_release) {}

  void add(const Sample& x, double t_engage) {
    const double T = x.t;
    const double fn = x.tr.contact_force.norm(), fh = x.out.force.norm();
    // engagement delay: from the start of the last crossing of engage_force (with a located
    // contact) before engagement; earlier spikes that fell back within the dwell do not count
    if (!(T > t_engage)) {
      const bool above = x.out.contact_available && fh > s_.controller.supervisor.engage_force;
      if (above && std::isnan(t_cross_)) t_cross_ = T;
      if (!above) t_cross_ = kNaN;
    }
    const double w0 = t_engage + 1.0, w1 = s_.human.t_extra_push;
    if (T >= w0 && T < w1) {
      ++in_window_;
      if (!x.engaged()) disengaged_ = true;
      const double ef = fn - s_.reference.F_d, ee = fh - fn;
      const double ev = std::hypot(x.out.R.col(0).dot(x.tr.contact_velocity) - x.ref.nu_d[0],
                                   x.out.R.col(1).dot(x.tr.contact_velocity) - x.ref.nu_d[1]);
      ef2_ += ef * ef;
      ee2_ += ee * ee;
      ev2_ += ev * ev;
      if (x.out.contact_available) {
        const double ec = (x.out.x_c - x.tr.contact_point).norm();
        ec2_ += ec * ec;
        ec_max_ = std::max(ec_max_, ec);
        wrong_link_ += x.out.contact.link != s_.touch.link;
        ++with_contact_;
      }
      u_sum_ += Eigen::Vector3d(x.out.R.col(0));
      v_sum_ += Eigen::Vector3d(x.out.R.col(1));
      if (window_index_++ % stride_ == 0) {
        points_.push_back(x.tr.contact_point);
        if (points_.size() >= kMaxPoints) thin();
      }
    }
    if (T >= s_.human.t_release && x.tr.contact_velocity.norm() >= 0.005) last_fast_ = T;
    const double ratio = x.tauRatio(), margin = x.jointMargin();
    if (first_ || max_ratio_ < ratio) max_ratio_ = ratio;
    if (first_ || margin < min_margin_) min_margin_ = margin;
    first_ = false;
  }

  void finish(double t_engage, double t_stop, std::map<std::string, Metric>& m) const {
    m["engage_delay"] = {t_engage - t_cross_, "s", "engagement after |F_hat| last crossed engage_force (with a located contact)"};
    m["window_samples"] = {static_cast<double>(in_window_), "", "logged samples from engagement + 1 s to the extra push"};
    m["disengaged_in_window"] = {disengaged_ ? 1.0 : 0.0, "", "1 if the controller left engagement in the window"};
    m["rms_force_error"] = {rmsOf(ef2_, in_window_), "N", "RMS(|F| - F_d), true force"};
    m["rms_estimate_error"] = {rmsOf(ee2_, in_window_), "N", "RMS(|F_hat| - |F|)"};
    m["rms_velocity_error"] = {rmsOf(ev2_, in_window_), "m/s", "RMS |nu_true - nu_d| in the estimated (u, v) plane"};
    m["rms_contact_point_error"] = {rmsOf(ec2_, with_contact_), "m", "RMS |x_c used - x_c true| over the window's samples with a contact (the localization's error, world)"};
    m["max_contact_point_error"] = {with_contact_ ? ec_max_ : kNaN, "m", "max |x_c used - x_c true|"};
    m["wrong_link_share"] = {with_contact_ ? static_cast<double>(wrong_link_) / static_cast<double>(with_contact_) : kNaN, "",
                             "share of the window's samples with a contact on another link than the touched one"};
    if (in_window_ > 10) pathMetrics(m);
    m["rest_time_after_release"] = {last_fast_ - s_.human.t_release, "s",
                                    "time from the release until the contact speed stays below 5 mm/s"};
    m["stop_delay"] = {t_stop - s_.human.t_release, "s", "from the start of the release to the stop"};
    m["max_torque_ratio"] = {max_ratio_, "", "max_i |tau_i + g_i| / tau_max,i (1 = at the limit)"};
    m["min_joint_margin"] = {min_margin_, "rad", "smallest distance of a true joint position to its limit"};
  }

 private:
  void thin() {
    std::size_t j = 0;
    for (std::size_t i = 0; i < points_.size(); i += 2) points_[j++] = points_[i];
    points_.resize(j);
    stride_ *= 2;
  }

  // The contact path in the plane of the mean estimated (u, v): a line (slope nu_v / nu_u) or
  // a circle (eq. (24)).
  void pathMetrics(std::map<std::string, Metric>& m) const {
    const Eigen::Vector3d u = u_sum_.normalized();
    const Eigen::Vector3d v = (v_sum_ - v_sum_.dot(u) * u).normalized();
    const Eigen::Index n = static_cast<Eigen::Index>(points_.size());
    Eigen::VectorXd U(n), W(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      U[i] = u.dot(points_[i]);
      W[i] = v.dot(points_[i]);
    }
    if (s_.reference.type == ReferenceType::kConstant) {
      // least-squares line v = a + b u  (the paper's slope nu_v / nu_u)
      Eigen::MatrixXd A(n, 2);
      A.col(0).setOnes();
      A.col(1) = U;
      const Eigen::Vector2d ab = A.colPivHouseholderQr().solve(W);
      const double expected = s_.reference.nu_d[1] / s_.reference.nu_d[0];
      m["path_slope"] = {ab[1], "", "slope of the contact path in the (u, v) plane"};
      m["path_slope_expected"] = {expected, "", "nu_d,v / nu_d,u"};
      m["path_slope_error"] = {std::abs(ab[1] - expected), "", "|path_slope - path_slope_expected|"};
      return;
    }
    // Kasa circle fit: u^2 + v^2 + D u + E v + F = 0
    Eigen::MatrixXd A(n, 3);
    A.col(0) = U;
    A.col(1) = W;
    A.col(2).setOnes();
    const Eigen::VectorXd b = -(U.array().square() + W.array().square()).matrix();
    const Eigen::Vector3d def = A.colPivHouseholderQr().solve(b);
    const double cu = -def[0] / 2, cv = -def[1] / 2;
    const double radius = std::sqrt(std::max(cu * cu + cv * cv - def[2], 0.0));
    double angle = 0;
    for (Eigen::Index i = 1; i < n; ++i) {
      const double a0 = std::atan2(W[i - 1] - cv, U[i - 1] - cu), a1 = std::atan2(W[i] - cv, U[i] - cu);
      double da = a1 - a0;
      while (da > M_PI) da -= 2 * M_PI;
      while (da < -M_PI) da += 2 * M_PI;
      angle += da;
    }
    m["circle_radius"] = {radius, "m", "least-squares circle radius of the contact path"};
    m["circle_radius_expected"] = {s_.reference.radius, "m", "rho of eq. (24)"};
    m["circle_radius_error"] = {std::abs(radius - s_.reference.radius), "m", "|circle_radius - circle_radius_expected|"};
    m["circle_laps"] = {std::abs(angle) / (2 * M_PI), "", "laps traced in the window"};
    double rad_rms = 0;
    for (Eigen::Index i = 0; i < n; ++i) rad_rms += std::pow(std::hypot(U[i] - cu, W[i] - cv) - radius, 2);
    m["circle_rms_deviation"] = {std::sqrt(rad_rms / n), "m", "RMS radial deviation from the fitted circle"};
  }

  const Scenario& s_;
  double t_cross_ = kNaN;
  std::size_t in_window_ = 0, window_index_ = 0, stride_ = 1;
  bool disengaged_ = false, first_ = true;
  double ef2_ = 0, ee2_ = 0, ev2_ = 0, ec2_ = 0, ec_max_ = 0;
  std::size_t wrong_link_ = 0, with_contact_ = 0;
  Eigen::Vector3d u_sum_ = Eigen::Vector3d::Zero(), v_sum_ = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> points_;
  double last_fast_, max_ratio_ = 0, min_margin_ = 0;
};

}  // namespace

// ---------------------------------------------------------------- references
void setReference(const ReferenceParams& r, double t, double t_engage, ControlReference& ref) {
  ref.nu_d.setZero();
  ref.dnu_d.setZero();
  if (std::isnan(t_engage)) return;
  const double te = t - t_engage;
  if (r.type == ReferenceType::kConstant) {
    ref.nu_d = r.nu_d;
    return;
  }
  const double omega = 2.0 * M_PI / r.period, rho = r.radius;
  ref.nu_d << omega * rho * std::sin(omega * te), omega * rho * std::cos(omega * te);
  ref.dnu_d << omega * omega * rho * std::cos(omega * te), -omega * omega * rho * std::sin(omega * te);
}


std::vector<std::string> logColumnNames(int n) {
  std::vector<std::string> names;
  for (const auto& c : columns(n)) names.push_back(c.name);
  return names;
}

std::uint64_t logRows(const Scenario& s) {
  const long steps = std::lround(s.duration / s.dt);
  return static_cast<std::uint64_t>(steps / s.log_decimation + 1);
}

namespace {

// ---------------------------------------------------------------- the robot the pipeline talks to
/// The plant with the human on it, and the depth camera with its localizer. measure() reports
/// what a real robot and camera would: readings and a located contact, never the truth.
class SimulatedRobot {
 public:
  SimulatedRobot(const Scenario& s, const RobotModel& model)
      : s_(s), plant_(s.urdf, model, s.plant, s.dt), human_(s.human), camera_(s.camera), localizer_(model, s.localization, s.dt) {
    plant_.setContact(s.touch, [this](double t, const Eigen::Vector3d& x, const Eigen::Vector3d& xd) {
      return human_.force(t, x, xd);
    });
    if (s.human2.touch.link > 0) {
      human2_.emplace(s.human2.params(s.human));
      plant_.setSecondContact(s.human2.touch, [this](double t, const Eigen::Vector3d& x, const Eigen::Vector3d& xd) {
        return human2_->force(t, x, xd);
      });
    }
    plant_.reset(s.q0);
    human_.reset(plant_.truth().contact_point);
    if (human2_) human2_->reset(plant_.truth().second_point);
  }

  /// The readings of this cycle, and the camera's latest fix with its age (a fix, once made,
  /// stays reported with a growing age until the next one).
  void measure(double t, Measurements& meas) {
    const RobotReadings& rd = plant_.readings();
    const PlantTruth& tr = plant_.truth();
    meas.q = rd.q;
    meas.dq = rd.dq;
    meas.tau_msr = rd.tau_msr;
    meas.g_robot = rd.g_robot;
    localizer_.recordState(t, rd.q);
    // the camera sees the hand touching the robot
    const Eigen::Vector3d d = human_.direction(t);
    const bool touching = (human_.hand() - tr.contact_point).dot(d) > -s_.camera.detect_distance &&
                          t >= s_.human.t_approach && t < s_.human.t_release;
    CameraFrame frame;
    if (s_.controller.localization.source != ContactSource::kProprioceptive && camera_.update(t, touching, tr.contact_point, frame)) {
      const LocalizationResult loc = localizer_.locate(frame.t_capture, frame.point);
      if (loc.valid) {
        meas.contact = loc.contact;
        meas.contact_valid = true;
        t_fix_ = t;
        if (std::isnan(t_located)) t_located = t;
      }
    }
    meas.contact_age = std::isnan(t_fix_) ? 0.0 : t - t_fix_;
  }

  /// The hand's slide on the link (Scenario::slide), at time t.
  void slide(double t) {
    if (s_.slide.isZero()) return;
    const double a = std::clamp((t - s_.slide_start) / s_.slide_time, 0.0, 1.0);
    plant_.moveContact(s_.touch.p_link + a * s_.slide);
  }
  void apply(const Eigen::VectorXd& tau) { plant_.step(tau); }
  void apply(const Eigen::VectorXd& tau, double period) { plant_.step(tau, period); }
  const RobotReadings& readings() const { return plant_.readings(); }
  const PlantTruth& truth() const { return plant_.truth(); }

  double t_located = kNaN;  ///< [s] the first camera fix (proprioceptive: the first fix used)

 private:
  const Scenario& s_;
  MujocoPlant plant_;
  HumanPartner human_;
  std::optional<HumanPartner> human2_;  ///< the second hand (Scenario::human2), if any
  DepthCamera camera_;
  ContactLocalizer localizer_;
  double t_fix_ = kNaN;
};

// ---------------------------------------------------------------- faults
/// The injected faults (docs/safety.md): period jitter, skipped controller cycles, a NaN in dq.
class FaultInjector {
 public:
  FaultInjector(const FaultParams& f, double dt)
      : f_(f), dt_(dt), rng_(f.seed), jitter_(-f.period_jitter, f.period_jitter),
        k_nan_(f.nan_dq_at >= 0.0 ? std::lround(f.nan_dq_at / dt) : -1) {}
  bool jitters() const { return f_.period_jitter > 0.0; }
  double period() { return dt_ * (1.0 + jitter_(rng_)); }  ///< the actual period of this step
  bool missed(long k) const { return f_.miss_every > 0 && (k + 1) % f_.miss_every == 0 && k > 0; }
  void corrupt(long k, Measurements& meas) const {
    if (k == k_nan_) meas.dq[0] = kNaN;
  }

 private:
  const FaultParams& f_;
  double dt_;
  std::mt19937 rng_;
  std::uniform_real_distribution<double> jitter_;
  long k_nan_;
};

// ---------------------------------------------------------------- events
struct Events {
  double t_touch = kNaN, t_engage = kNaN, t_stop = kNaN, t_hold = kNaN;
  void observe(double t, const PipelineOutput& out, const PlantTruth& tr) {
    if (std::isnan(t_touch) && tr.contact_force.norm() > 0) t_touch = t;
    if (out.mode == Mode::kEngaged && std::isnan(t_engage)) t_engage = t;
    if (out.mode == Mode::kStopping && std::isnan(t_stop)) t_stop = t;
    if (out.mode == Mode::kHold && std::isnan(t_hold) && !std::isnan(t_stop)) t_hold = t;
  }
};

// ---------------------------------------------------------------- log
/// The columns (declared once, in columns(n)) streamed to the sinks, and to memory if kept.
class Recorder {
 public:
  Recorder(int n, const Scenario& s, const RunOptions& options, Log& memory) : cols_(columns(n)), sinks_(options.sinks) {
    std::vector<std::string> names;
    for (const auto& c : cols_) names.push_back(c.name);
    if (options.keep_log) {
      sinks_.push_back(&memory);
      memory.begin(names);
      for (auto& c : memory.columns) c.reserve(logRows(s) + 1);
    }
    for (LogSink* k : options.sinks) k->begin(names);
    row_.resize(cols_.size());
  }
  void record(const Sample& x) {
    for (std::size_t i = 0; i < cols_.size(); ++i) row_[i] = cols_[i].value(x);
    for (LogSink* k : sinks_) k->row(row_);
  }
  void end() {
    for (LogSink* k : sinks_) k->end();
  }

 private:
  std::vector<Column> cols_;
  std::vector<LogSink*> sinks_;
  std::vector<double> row_;
};

}  // namespace

// ---------------------------------------------------------------- run
RunResult runExperiment(const Scenario& s, const RunOptions& options) {
  const auto wall0 = std::chrono::steady_clock::now();
  if (!s.model) throw ConfigError("scenario: has no robot model (load it with loadScenario)");
  const RobotModel& model = *s.model;  // parsed once, at load
  SimulatedRobot robot(s, model);
  Pipeline pipe(model, s.controller, s.dt);
  FaultInjector faults(s.faults, s.dt);
  RunResult res;
  res.scenario_name = s.name;
  res.robot_urdf = s.urdf;
  res.duration = s.duration;
  res.dt = s.dt;
  Recorder log(model.n(), s, options, res.log);
  MetricsAccumulator metrics(s);
  Measurements meas;
  meas.resize(model.n());
  ControlReference ref;
  ref.F_d = s.reference.F_d;
  Events ev;
  const long steps = std::lround(s.duration / s.dt);
  for (long k = 0; k <= steps; ++k) {
    // with jitter the clock is the plant's; otherwise k dt exactly
    const double t = faults.jitters() ? robot.truth().t : k * s.dt;
    robot.measure(t, meas);
    setReference(s.reference, t, ev.t_engage, ref);
    faults.corrupt(k, meas);
    const PipelineOutput& out = faults.missed(k) ? pipe.output() : pipe.update(meas, ref);
    ev.observe(t, out, robot.truth());
    if (out.localization_used && std::isnan(robot.t_located)) robot.t_located = t;
    if (out.mode != Mode::kEngaged) {  // the reference is only meaningful while engaged
      ref.nu_d.setZero();
      ref.dnu_d.setZero();
    }
    if (k % s.log_decimation == 0) {
      const Sample x{t, out, robot.readings(), robot.truth(), pipe.observerState(), ref, model};
      log.record(x);
      metrics.add(x, ev.t_engage);
    }
    robot.slide(t);
    if (k < steps) faults.jitters() ? robot.apply(out.tau, faults.period()) : robot.apply(out.tau);
  }
  log.end();
  res.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  res.events = {{"t_touch", ev.t_touch},   {"t_located", robot.t_located},         {"t_engage", ev.t_engage},
                {"t_extra_push", s.human.t_extra_push}, {"t_release", s.human.t_release},
                {"t_stop", ev.t_stop},     {"t_hold", ev.t_hold}};
  metrics.finish(ev.t_engage, ev.t_stop, res.metrics);
  return res;
}

}  // namespace hfvc::sim
