#include "hfvc/common/params.hpp"

#include <cmath>

namespace hfvc {

bool Range::contains(double x) const {
  return std::isfinite(x) && (lo_open ? x > lo : x >= lo) && (hi_open ? x < hi : x <= hi);
}

std::string Range::text() const { return rangeText(lo, hi, lo_open, hi_open); }

void checkNumber(const std::string& key, double x, const FieldSpec& spec) {
  if (!spec.range.contains(x)) throwRange(key, x, spec.range.text(), spec.unit);
}

void checkInteger(const std::string& key, double x, const FieldSpec& spec) {
  if (spec.range.contains(x) && x == std::floor(x)) return;
  throw ConfigError(key + ": must be an integer in " + spec.range.text() + " (got " + detail::str(x) + ")");
}

void checkVector(const std::string& key, const Eigen::Ref<const Eigen::VectorXd>& x, const FieldSpec& spec,
                 Eigen::Index n) {
  if (n >= 0) requireSize(key, x.size(), n);
  for (Eigen::Index i = 0; i < x.size(); ++i) checkNumber(key + "[" + std::to_string(i) + "]", x[i], spec);
}

}  // namespace hfvc
