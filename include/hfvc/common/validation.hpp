// hfvc — parameter validation helpers used at configuration time (never in the cycle).
// Every error names the parameter, its allowed range and the value it got.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hfvc {

/// Thrown for invalid configuration; what() is "<key>: <expected> (got <value>)".
class ConfigError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

namespace detail {
template <class T>
std::string str(const T& v) {
  std::ostringstream os;
  os.precision(12);
  os << v;
  return os.str();
}
}  // namespace detail

/// "(lo, hi]": an interval as every range error prints it (also Range::text()).
inline std::string rangeText(double lo, double hi, bool lo_open, bool hi_open) {
  return std::string(lo_open ? "(" : "[") + detail::str(lo) + ", " + detail::str(hi) + (hi_open ? ")" : "]");
}

/// The one range message: "<key>: must be a finite number in <range>[ <unit>] (got <value>)".
[[noreturn]] inline void throwRange(const std::string& key, double v, const std::string& range, const std::string& unit) {
  throw ConfigError(key + ": must be a finite number in " + range + (unit.empty() ? "" : " " + unit) + " (got " +
                    detail::str(v) + ")");
}

/// Requires lo < v (lo_open) or lo <= v, and v <= hi (finite); throws ConfigError otherwise.
/// For structs without a describe() (the simulation's); described ones use checkNumber().
inline void requireRange(const std::string& key, double v, double lo, double hi, bool lo_open = true,
                         const std::string& unit = "") {
  const bool ok = std::isfinite(v) && (lo_open ? v > lo : v >= lo) && v <= hi;
  if (!ok) throwRange(key, v, rangeText(lo, hi, lo_open, false), unit);
}

inline void requireSize(const std::string& key, Eigen::Index got, Eigen::Index expected) {
  if (got != expected)
    throw ConfigError(key + ": must have " + std::to_string(expected) + " entries (got " + std::to_string(got) + ")");
}

}  // namespace hfvc
