// hfvc simulation — runs one scenario in closed loop: MuJoCo plant, human partner, depth
// camera and localization, and the hfvc pipeline; logs every cycle and computes the metrics.
//
// Only RobotReadings and camera frames reach the controller; ground truth goes to the log.
#pragma once

#include "hfvc/sim/scenario.hpp"

#include <map>
#include <string>
#include <vector>

namespace hfvc::sim {

/// The log: named columns of equal length (one row per logged cycle).
struct Log {
  std::vector<std::string> names;
  std::vector<std::vector<double>> columns;
  std::size_t rows() const { return columns.empty() ? 0 : columns.front().size(); }
  const std::vector<double>& column(const std::string& name) const;
  /// Text, one row per line, `%.9g`; the state column as its name (idle, engaged, ...).
  void writeCsv(const std::string& path) const;
  /// NumPy .npy (format 1.0/2.0): a 1-D structured array with one little-endian float64 field per
  /// column, in column order; `state` as its integer code (hfvc::Mode). numpy.load reads it,
  /// exact to the bit. About 20x faster to write than CSV. Throws std::runtime_error on I/O.
  void writeNpy(const std::string& path) const;
};

/// One metric with the bound it is checked against (if any).
struct Metric {
  double value = 0.0;
  std::string unit;
  std::string description;
};

struct RunResult {
  Log log;
  std::map<std::string, Metric> metrics;
  std::map<std::string, double> events;  ///< times [s] of first contact, engagement, stop, ...
  std::string scenario_name;
  double wall_time = 0.0;                ///< [s] to simulate
  void writeSummaryJson(const std::string& path) const;
};

/// Runs the scenario. Throws only on configuration errors (before the first step).
RunResult runExperiment(const Scenario& s);

}  // namespace hfvc::sim
