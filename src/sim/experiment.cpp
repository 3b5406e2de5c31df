#include "hfvc/sim/experiment.hpp"

#include "hfvc/common/validation.hpp"

#include <Eigen/Dense>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <stdexcept>

namespace hfvc::sim {

const std::vector<double>& Log::column(const std::string& name) const {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return columns[i];
  throw std::out_of_range("log: no column '" + name + "'");
}

void Log::writeCsv(const std::string& path) const {
  FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw std::runtime_error("log: cannot write '" + path + "'");
  for (std::size_t i = 0; i < names.size(); ++i) std::fprintf(f, "%s%s", i ? "," : "", names[i].c_str());
  std::fputc('\n', f);
  const std::size_t state_col = std::find(names.begin(), names.end(), "state") - names.begin();
  for (std::size_t r = 0; r < rows(); ++r) {
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (i) std::fputc(',', f);
      if (i == state_col)
        std::fputs(toString(static_cast<Mode>(static_cast<int>(columns[i][r]))), f);
      else
        std::fprintf(f, "%.9g", columns[i][r]);
    }
    std::fputc('\n', f);
  }
  std::fclose(f);
}

void Log::writeNpy(const std::string& path) const {
  std::string dict = "{'descr': [";
  for (std::size_t i = 0; i < names.size(); ++i) dict += (i ? ", ('" : "('") + names[i] + "', '<f8')";
  dict += "], 'fortran_order': False, 'shape': (" + std::to_string(rows()) + ",), }";
  // magic, version, header length, then the dict padded with spaces and a newline to 64 bytes
  const bool v2 = dict.size() + 1 + 10 > 65535;
  const std::size_t preamble = v2 ? 12 : 10;
  const std::size_t total = (preamble + dict.size() + 1 + 63) / 64 * 64;
  dict.append(total - preamble - dict.size() - 1, ' ');
  dict.push_back('\n');
  std::string head = "\x93NUMPY";
  head.push_back(static_cast<char>(v2 ? 2 : 1));
  head.push_back('\0');
  const std::size_t len = dict.size();
  for (std::size_t b = 0; b < (v2 ? 4u : 2u); ++b) head.push_back(static_cast<char>((len >> (8 * b)) & 0xff));
  static_assert(sizeof(double) == 8, "float64");
  const std::uint16_t probe = 1;
  if (*reinterpret_cast<const unsigned char*>(&probe) != 1) throw std::runtime_error("log: writeNpy needs a little-endian host");

  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) throw std::runtime_error("log: cannot write '" + path + "'");
  bool ok = std::fwrite(head.data(), 1, head.size(), f) == head.size() &&
            std::fwrite(dict.data(), 1, dict.size(), f) == dict.size();
  // rows are records: transpose the columns in blocks
  const std::size_t nc = names.size(), block = 1024;
  std::vector<double> buf(block * nc);
  for (std::size_t r0 = 0; ok && r0 < rows(); r0 += block) {
    const std::size_t nr = std::min(block, rows() - r0);
    for (std::size_t c = 0; c < nc; ++c)
      for (std::size_t r = 0; r < nr; ++r) buf[r * nc + c] = columns[c][r0 + r];
    ok = std::fwrite(buf.data(), sizeof(double), nr * nc, f) == nr * nc;
  }
  ok = (std::fclose(f) == 0) && ok;
  if (!ok) throw std::runtime_error("log: writing '" + path + "' failed");
}

void RunResult::writeSummaryJson(const std::string& path) const {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("summary: cannot write '" + path + "'");
  out.precision(10);
  auto num = [](double v) {
    std::ostringstream os;
    os.precision(10);
    if (std::isfinite(v)) os << v; else os << "null";
    return os.str();
  };
  out << "{\n  \"scenario\": \"" << scenario_name << "\",\n  \"wall_time_s\": " << num(wall_time) << ",\n  \"events\": {";
  bool first = true;
  for (const auto& [k, v] : events) {
    out << (first ? "\n" : ",\n") << "    \"" << k << "\": " << num(v);
    first = false;
  }
  out << "\n  },\n  \"metrics\": {";
  first = true;
  for (const auto& [k, m] : metrics) {
    out << (first ? "\n" : ",\n") << "    \"" << k << "\": {\"value\": " << num(m.value) << ", \"unit\": \"" << m.unit
        << "\", \"description\": \"" << m.description << "\"}";
    first = false;
  }
  out << "\n  }\n}\n";
}

namespace {

const double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Columns {
  Log& log;
  std::vector<double> row;
  void add(const std::string& name) { log.names.push_back(name); }
  void addVec(const std::string& prefix, int n, int first = 1) {
    for (int i = 0; i < n; ++i) add(prefix + std::to_string(first + i));
  }
  void addXyz(const std::string& prefix) {
    for (const char* c : {"_x", "_y", "_z"}) add(prefix + c);
  }
};

double rms(const std::vector<double>& v) {
  if (v.empty()) return kNaN;
  double s = 0;
  for (double x : v) s += x * x;
  return std::sqrt(s / static_cast<double>(v.size()));
}

}  // namespace

RunResult runExperiment(const Scenario& s) {
  const auto wall0 = std::chrono::steady_clock::now();
  const RobotModel model = RobotModel::fromUrdf(s.urdf, s.armature);
  const int n = model.n();
  MujocoPlant plant(s.urdf, model, s.plant);
  plant.reset(s.q0);
  HumanPartner human(s.human);
  DepthCamera camera(s.camera);
  ContactLocalizer localizer(model, s.localization);
  Pipeline pipe(model, s.controller);

  plant.setContact(s.touch, [&human](double t, const Eigen::Vector3d& x, const Eigen::Vector3d& xd) {
    return human.force(t, x, xd);
  });
  plant.reset(s.q0);
  human.reset(plant.truth().contact_point);

  RunResult res;
  res.scenario_name = s.name;
  Log& log = res.log;
  Columns C{log, {}};
  C.add("t");
  C.add("state");
  C.addVec("q", n);
  C.addVec("dq", n);
  C.addVec("tau", n);
  C.addVec("r", n);
  C.addXyz("Fhat");
  C.addXyz("F");
  C.addXyz("xc");
  C.addXyz("w");
  for (const char* c : {"nu_u", "nu_v", "nud_u", "nud_v", "Fhat_norm", "F_norm", "F_d"}) C.add(c);
  C.addXyz("u");
  C.addXyz("v");
  C.addXyz("xc_dot");
  for (const char* c : {"nu_true_u", "nu_true_v", "rank", "sigma_min", "contact_valid", "contact_link", "frame_status",
                        "saturated", "tau_ratio", "q_margin", "stop_reason", "engage_blocker", "F_d_capped",
                        "K_hat", "k_f_scale"})
    C.add(c);
  C.addVec("q_true", n);
  log.columns.assign(log.names.size(), {});
  const std::size_t expected_rows = static_cast<std::size_t>(s.duration / s.controller.dt / s.log_decimation) + 2;
  for (auto& c : log.columns) c.reserve(expected_rows);

  Measurements meas;
  meas.resize(n);
  ControlReference ref;
  ref.F_d = s.reference.F_d;
  const double dt = s.controller.dt;
  const long steps = std::lround(s.duration / dt);
  double t_engage = kNaN, t_located = kNaN, t_touch = kNaN, t_stop = kNaN, t_hold = kNaN;
  const double omega = 2.0 * M_PI / s.reference.period, rho = s.reference.radius;

  // fault injection (docs/safety.md): period jitter, skipped controller cycles, a NaN in dq
  std::mt19937 fault_rng(s.faults.seed);
  std::uniform_real_distribution<double> jitter(-s.faults.period_jitter, s.faults.period_jitter);
  const long k_nan = s.faults.nan_dq_at >= 0.0 ? std::lround(s.faults.nan_dq_at / dt) : -1;
  double t_fix = kNaN;

  for (long k = 0; k <= steps; ++k) {
    // with jitter the clock is the plant's; otherwise k dt exactly
    const double t = s.faults.period_jitter > 0.0 ? plant.truth().t : k * dt;
    const RobotReadings& rd = plant.readings();
    const PlantTruth& tr = plant.truth();
    meas.q = rd.q;
    meas.dq = rd.dq;
    meas.tau_msr = rd.tau_msr;
    meas.g_robot = rd.g_robot;
    localizer.recordState(t, rd.q);

    // the camera sees the hand touching the robot
    const Eigen::Vector3d d = human.direction(t);
    const bool touching = (human.hand() - tr.contact_point).dot(d) > -s.camera.detect_distance &&
                          t >= s.human.t_approach && t < s.human.t_release;
    CameraFrame frame;
    if (camera.update(t, touching, tr.contact_point, frame)) {
      const LocalizationResult loc = localizer.locate(frame.t_capture, frame.point);
      if (loc.valid) {
        meas.contact = loc.contact;
        meas.contact_valid = true;
        t_fix = t;
        if (std::isnan(t_located)) t_located = t;
      }
    }
    if (std::isnan(t_touch) && tr.contact_force.norm() > 0) t_touch = t;

    // references, timed from engagement (eq. (24) for the circle)
    ref.nu_d.setZero();
    ref.dnu_d.setZero();
    if (!std::isnan(t_engage)) {
      const double te = t - t_engage;
      if (s.reference.type == ReferenceType::kConstant) {
        ref.nu_d = s.reference.nu_d;
      } else {
        ref.nu_d << omega * rho * std::sin(omega * te), omega * rho * std::cos(omega * te);
        ref.dnu_d << omega * omega * rho * std::cos(omega * te), -omega * omega * rho * std::sin(omega * te);
      }
    }
    meas.contact_age = std::isnan(t_fix) ? 0.0 : t - t_fix;
    if (k == k_nan) meas.dq[0] = kNaN;
    const bool missed = s.faults.miss_every > 0 && (k + 1) % s.faults.miss_every == 0 && k > 0;
    const PipelineOutput& out = missed ? pipe.output() : pipe.update(meas, ref);
    if (out.mode == Mode::kEngaged && std::isnan(t_engage)) t_engage = t;
    if (out.mode == Mode::kStopping && std::isnan(t_stop)) t_stop = t;
    if (out.mode == Mode::kHold && std::isnan(t_hold) && !std::isnan(t_stop)) t_hold = t;
    if (out.mode != Mode::kEngaged) {  // the reference is only meaningful while engaged
      ref.nu_d.setZero();
      ref.dnu_d.setZero();
    }

    if (k % s.log_decimation == 0) {
      auto& row = C.row;
      row.clear();
      row.push_back(t);
      row.push_back(static_cast<double>(static_cast<int>(out.mode)));
      for (int i = 0; i < n; ++i) row.push_back(rd.q[i]);
      for (int i = 0; i < n; ++i) row.push_back(rd.dq[i]);
      for (int i = 0; i < n; ++i) row.push_back(out.tau[i]);
      for (int i = 0; i < n; ++i) row.push_back(pipe.observerState().r[i]);
      for (int i = 0; i < 3; ++i) row.push_back(out.force.F[i]);
      for (int i = 0; i < 3; ++i) row.push_back(tr.contact_force[i]);
      for (int i = 0; i < 3; ++i) row.push_back(tr.contact_point[i]);
      for (int i = 0; i < 3; ++i) row.push_back(out.R(i, 2));
      const bool engaged = out.mode == Mode::kEngaged;
      row.push_back(engaged ? out.control.nu[0] : kNaN);
      row.push_back(engaged ? out.control.nu[1] : kNaN);
      row.push_back(ref.nu_d[0]);
      row.push_back(ref.nu_d[1]);
      row.push_back(out.force.norm());
      row.push_back(tr.contact_force.norm());
      row.push_back(out.F_d);
      for (int i = 0; i < 3; ++i) row.push_back(out.R(i, 0));
      for (int i = 0; i < 3; ++i) row.push_back(out.R(i, 1));
      for (int i = 0; i < 3; ++i) row.push_back(tr.contact_velocity[i]);
      row.push_back(out.R.col(0).dot(tr.contact_velocity));
      row.push_back(out.R.col(1).dot(tr.contact_velocity));
      row.push_back(out.force.rank);
      row.push_back(out.force.sigma_min());
      row.push_back(out.contact_available ? 1.0 : 0.0);
      row.push_back(out.contact_available ? out.contact.link : 0);
      row.push_back(static_cast<double>(static_cast<int>(out.frame_status)));
      row.push_back(out.torque_saturated ? 1.0 : 0.0);
      double ratio = 0, margin = std::numeric_limits<double>::infinity();
      for (int i = 0; i < n; ++i) {
        ratio = std::max(ratio, std::abs(out.tau[i] + rd.g_robot[i]) / model.torqueLimit()[i]);
        margin = std::min({margin, model.positionUpper()[i] - tr.q[i], tr.q[i] - model.positionLower()[i]});
      }
      row.push_back(ratio);
      row.push_back(margin);
      row.push_back(static_cast<double>(static_cast<int>(out.stop_reason)));
      row.push_back(static_cast<double>(static_cast<int>(out.engage_blocker)));
      row.push_back(out.F_d_capped ? 1.0 : 0.0);
      row.push_back(engaged ? out.control.K_hat : kNaN);
      row.push_back(engaged ? out.control.k_f_scale : kNaN);
      for (int i = 0; i < n; ++i) row.push_back(tr.q[i]);
      for (std::size_t i = 0; i < row.size(); ++i) log.columns[i].push_back(row[i]);
    }
    if (k < steps) {
      if (s.faults.period_jitter > 0.0)
        plant.step(out.tau, dt * (1.0 + jitter(fault_rng)));
      else
        plant.step(out.tau);
    }
  }
  res.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();

  // ---------------------------------------------------------------- metrics
  res.events = {{"t_touch", t_touch},     {"t_located", t_located}, {"t_engage", t_engage},
                {"t_extra_push", s.human.t_extra_push}, {"t_release", s.human.t_release},
                {"t_stop", t_stop},       {"t_hold", t_hold}};
  const auto& T = log.column("t");
  const auto& state = log.column("state");
  const auto& fn = log.column("F_norm");
  const auto& fh = log.column("Fhat_norm");
  const auto& cv = log.column("contact_valid");
  // engagement delay: from the start of the crossing of engage_force (with a located contact)
  // that led to engagement, i.e. the last one before it; earlier noise spikes above the
  // threshold that fell back within the dwell do not count
  double t_cross = kNaN;
  for (std::size_t i = 0; i < T.size() && !(T[i] > t_engage); ++i) {
    const bool above = cv[i] > 0 && fh[i] > s.controller.supervisor.engage_force;
    if (above && std::isnan(t_cross)) t_cross = T[i];
    if (!above) t_cross = kNaN;
  }
  res.metrics["engage_delay"] = {t_engage - t_cross, "s",
                                 "engagement after |F_hat| last crossed engage_force (with a located contact)"};
  std::vector<double> ef, ee, ev, pu, pv;
  const double w0 = t_engage + 1.0, w1 = s.human.t_extra_push;
  Eigen::Vector3d u_mean = Eigen::Vector3d::Zero(), v_mean = Eigen::Vector3d::Zero();
  const auto &ux = log.column("u_x"), &uy = log.column("u_y"), &uz = log.column("u_z");
  const auto &vx = log.column("v_x"), &vy = log.column("v_y"), &vz = log.column("v_z");
  const auto &nut_u = log.column("nu_true_u"), &nut_v = log.column("nu_true_v");
  const auto &ndu = log.column("nud_u"), &ndv = log.column("nud_v");
  std::size_t in_window = 0;
  bool disengaged_in_window = false;
  for (std::size_t i = 0; i < T.size(); ++i) {
    if (!(T[i] >= w0 && T[i] < w1)) continue;
    ++in_window;
    if (static_cast<int>(state[i]) != static_cast<int>(Mode::kEngaged)) disengaged_in_window = true;
    ef.push_back(fn[i] - s.reference.F_d);
    ee.push_back(fh[i] - fn[i]);
    ev.push_back(std::hypot(nut_u[i] - ndu[i], nut_v[i] - ndv[i]));
    u_mean += Eigen::Vector3d(ux[i], uy[i], uz[i]);
    v_mean += Eigen::Vector3d(vx[i], vy[i], vz[i]);
  }
  res.metrics["window_samples"] = {static_cast<double>(in_window), "", "logged samples from engagement + 1 s to the extra push"};
  res.metrics["disengaged_in_window"] = {disengaged_in_window ? 1.0 : 0.0, "", "1 if the controller left engagement in the window"};
  res.metrics["rms_force_error"] = {rms(ef), "N", "RMS(|F| - F_d), true force"};
  res.metrics["rms_estimate_error"] = {rms(ee), "N", "RMS(|F_hat| - |F|)"};
  res.metrics["rms_velocity_error"] = {rms(ev), "m/s", "RMS |nu_true - nu_d| in the estimated (u, v) plane"};
  if (in_window > 10) {
    u_mean.normalize();
    v_mean = (v_mean - v_mean.dot(u_mean) * u_mean).normalized();
    const auto &px = log.column("xc_x"), &py = log.column("xc_y"), &pz = log.column("xc_z");
    for (std::size_t i = 0; i < T.size(); ++i) {
      if (!(T[i] >= w0 && T[i] < w1)) continue;
      const Eigen::Vector3d p(px[i], py[i], pz[i]);
      pu.push_back(u_mean.dot(p));
      pv.push_back(v_mean.dot(p));
    }
    const Eigen::Index m = static_cast<Eigen::Index>(pu.size());
    const Eigen::Map<const Eigen::VectorXd> U(pu.data(), m), W(pv.data(), m);
    if (s.reference.type == ReferenceType::kConstant) {
      // least-squares line v = a + b u  (the paper's slope nu_v / nu_u)
      Eigen::MatrixXd A(m, 2);
      A.col(0).setOnes();
      A.col(1) = U;
      const Eigen::Vector2d ab = A.colPivHouseholderQr().solve(W);
      res.metrics["path_slope"] = {ab[1], "", "slope of the contact path in the (u, v) plane"};
      res.metrics["path_slope_expected"] = {s.reference.nu_d[1] / s.reference.nu_d[0], "", "nu_d,v / nu_d,u"};
      res.metrics["path_slope_error"] = {std::abs(ab[1] - s.reference.nu_d[1] / s.reference.nu_d[0]), "",
                                         "|path_slope - path_slope_expected|"};
    } else {
      // Kasa circle fit: u^2 + v^2 + D u + E v + F = 0
      Eigen::MatrixXd A(m, 3);
      A.col(0) = U;
      A.col(1) = W;
      A.col(2).setOnes();
      const Eigen::VectorXd b = -(U.array().square() + W.array().square()).matrix();
      const Eigen::Vector3d def = A.colPivHouseholderQr().solve(b);
      const double cu = -def[0] / 2, cv2 = -def[1] / 2;
      const double radius = std::sqrt(std::max(cu * cu + cv2 * cv2 - def[2], 0.0));
      double angle = 0;
      for (Eigen::Index i = 1; i < m; ++i) {
        const double a0 = std::atan2(W[i - 1] - cv2, U[i - 1] - cu), a1 = std::atan2(W[i] - cv2, U[i] - cu);
        double da = a1 - a0;
        while (da > M_PI) da -= 2 * M_PI;
        while (da < -M_PI) da += 2 * M_PI;
        angle += da;
      }
      res.metrics["circle_radius"] = {radius, "m", "least-squares circle radius of the contact path"};
      res.metrics["circle_radius_expected"] = {s.reference.radius, "m", "rho of eq. (24)"};
      res.metrics["circle_radius_error"] = {std::abs(radius - s.reference.radius), "m",
                                            "|circle_radius - circle_radius_expected|"};
      res.metrics["circle_laps"] = {std::abs(angle) / (2 * M_PI), "", "laps traced in the window"};
      double rad_rms = 0;
      for (Eigen::Index i = 0; i < m; ++i) rad_rms += std::pow(std::hypot(U[i] - cu, W[i] - cv2) - radius, 2);
      res.metrics["circle_rms_deviation"] = {std::sqrt(rad_rms / m), "m", "RMS radial deviation from the fitted circle"};
    }
  }
  // stop after the release: time until the contact speed stays below 5 mm/s
  const auto &sx = log.column("xc_dot_x"), &sy = log.column("xc_dot_y"), &sz = log.column("xc_dot_z");
  double last_fast = s.human.t_release;
  for (std::size_t i = 0; i < T.size(); ++i)
    if (T[i] >= s.human.t_release && std::sqrt(sx[i] * sx[i] + sy[i] * sy[i] + sz[i] * sz[i]) >= 0.005) last_fast = T[i];
  res.metrics["rest_time_after_release"] = {last_fast - s.human.t_release, "s",
                                            "time from the release until the contact speed stays below 5 mm/s"};
  res.metrics["stop_delay"] = {t_stop - s.human.t_release, "s", "from the start of the release to the stop"};
  const auto& ratio = log.column("tau_ratio");
  const auto& margin = log.column("q_margin");
  res.metrics["max_torque_ratio"] = {*std::max_element(ratio.begin(), ratio.end()), "",
                                     "max_i |tau_i + g_i| / tau_max,i (1 = at the limit)"};
  res.metrics["min_joint_margin"] = {*std::min_element(margin.begin(), margin.end()), "rad",
                                     "smallest distance of a true joint position to its limit"};
  return res;
}

}  // namespace hfvc::sim
