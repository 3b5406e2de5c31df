// hfvc simulation — runs one scenario in closed loop: MuJoCo plant, human partner, depth
// camera and localization, and the hfvc pipeline; logs every cycle and computes the metrics.
//
// Only RobotReadings and camera frames reach the controller; ground truth goes to the log.
//
// The log is streamed row by row to LogSinks (files, or memory), and the metrics are
// accumulated as the rows go by, so a run's memory does not grow with its duration
// (docs/simulation.md#memory).
#pragma once

#include "hfvc/sim/scenario.hpp"

#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

namespace hfvc::sim {

/// Receives the log one row at a time: begin(names), row(values) per logged cycle, end().
class LogSink {
 public:
  virtual ~LogSink() = default;
  virtual void begin(const std::vector<std::string>& names) = 0;
  virtual void row(const std::vector<double>& values) = 0;  ///< one value per name
  virtual void end() = 0;  ///< throws std::runtime_error if anything failed to write
};

/// The log in memory: named columns of equal length (one row per logged cycle).
struct Log : LogSink {
  std::vector<std::string> names;
  std::vector<std::vector<double>> columns;
  std::size_t rows() const { return columns.empty() ? 0 : columns.front().size(); }
  const std::vector<double>& column(const std::string& name) const;
  /// Text, one row per line, `%.9g`; the state column as its name (idle, engaged, ...).
  void writeCsv(const std::string& path) const;
  /// NumPy .npy, as NpyLogWriter writes it.
  void writeNpy(const std::string& path) const;

  void begin(const std::vector<std::string>& n) override;
  void row(const std::vector<double>& values) override;
  void end() override {}
};

/// Streams the log to a NumPy .npy file (format 1.0/2.0): a 1-D structured array with one
/// little-endian float64 field per column, in column order; `state` as its integer code
/// (hfvc::Mode). numpy.load reads it, exact to the bit. The header's row count is written at
/// end(); a file that was not ended says 0 rows. Throws std::runtime_error on I/O errors.
class NpyLogWriter : public LogSink {
 public:
  explicit NpyLogWriter(std::string path) : path_(std::move(path)) {}
  ~NpyLogWriter() override;
  NpyLogWriter(const NpyLogWriter&) = delete;  ///< one FILE and its buffer per writer
  NpyLogWriter& operator=(const NpyLogWriter&) = delete;
  void begin(const std::vector<std::string>& names) override;
  void row(const std::vector<double>& values) override;
  void end() override;

 private:
  std::string header(std::uint64_t rows) const;
  std::string path_;
  std::vector<std::string> names_;
  std::vector<char> buffer_;  ///< the stream's buffer (1 MiB: one write(2) per ~1400 rows of 94 columns)
  std::FILE* f_ = nullptr;
  std::uint64_t rows_ = 0;
  bool ok_ = true;
};

/// Streams the log as CSV (as Log::writeCsv).
class CsvLogWriter : public LogSink {
 public:
  explicit CsvLogWriter(std::string path) : path_(std::move(path)) {}
  ~CsvLogWriter() override;
  void begin(const std::vector<std::string>& names) override;
  void row(const std::vector<double>& values) override;
  void end() override;

 private:
  std::string path_;
  std::size_t state_col_ = 0;
  std::FILE* f_ = nullptr;
  bool ok_ = true;
};

/// nu_d and its derivative at time t, timed from engagement at t_engage (eq. (24) for the
/// circle); zero before it (t_engage NaN: not engaged yet). F_d is left alone.
void setReference(const ReferenceParams& r, double t, double t_engage, ControlReference& ref);

/// The log's column names for an n-joint robot, in order (docs/simulation.md#log-format).
std::vector<std::string> logColumnNames(int n);
/// Logged rows of a scenario (duration / dt / log_decimation, + 1).
std::uint64_t logRows(const Scenario& s);

/// One metric with the bound it is checked against (if any).
struct Metric {
  double value = 0.0;
  std::string unit;
  std::string description;
};

struct RunResult {
  Log log;  ///< filled only if RunOptions::keep_log
  std::map<std::string, Metric> metrics;
  std::map<std::string, double> events;  ///< times [s] of first contact, engagement, stop, ...
  std::string scenario_name;
  std::string robot_urdf;                ///< the robot's URDF (absolute), for replaying the log (render_video.py)
  double duration = 0.0;                 ///< [s] simulated
  double dt = 0.0;                       ///< [s] control period
  double wall_time = 0.0;                ///< [s] to simulate
  /// Written with nlohmann::json (names escaped, non-finite values as null).
  void writeSummaryJson(const std::string& path) const;
};

struct RunOptions {
  bool keep_log = true;            ///< also keep the whole log in RunResult::log (memory grows with the run)
  std::vector<LogSink*> sinks;     ///< stream the log to these as well (e.g. NpyLogWriter)
};

/// Runs the scenario. Throws only on configuration errors (before the first step) and on the
/// sinks' I/O errors.
RunResult runExperiment(const Scenario& s, const RunOptions& options = {});

}  // namespace hfvc::sim
