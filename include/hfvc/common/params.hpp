// hfvc — one description per parameter (docs/parameters.md#one-description).
//
// Each parameter struct lists its fields once, in a static describe(v):
//
//   template <class V> static void describe(V& v) {
//     v(&SupervisorParams::engage_force, {"engage_force", "N", above(0, 1e3), "engage above this |F_hat|"});
//     v.group(&PipelineParams::supervisor, "supervisor");       // a nested struct
//     v.rule("max_force", [](const SupervisorParams& p, const std::string& at) {  // across fields:
//       return p.max_force > p.engage_force ? "" : "must exceed " + at + "engage_force ...";  // "" = ok
//     });
//   }
//
// and everything else is derived from that list by a visitor: validate() and its messages
// (ValidateVisitor, below), the per-joint defaults (defaultsFor<T>(n)), the scenario's YAML keys
// (src/sim/scenario.cpp), `hfvc params` and docs/parameters.md, and the Python attributes
// (python/src/hfvc_module.cpp). A field's YAML key and Python attribute are its path of names.
// The scalar defaults are the struct's own member initializers; per-joint vectors, whose size
// is only known with the robot, get FieldSpec::per_joint in each entry.
#pragma once

#include "hfvc/common/validation.hpp"

#include <Eigen/Core>

#include <span>
#include <string>
#include <type_traits>

namespace hfvc {

/// Allowed interval of a number (of each entry, for a vector).
struct Range {
  double lo = 0.0, hi = 0.0;
  bool lo_open = false, hi_open = false;
  bool contains(double x) const;
  std::string text() const;  ///< "(0, 1000]"
};
constexpr Range above(double lo, double hi) { return {lo, hi, true, false}; }      ///< (lo, hi]
constexpr Range within(double lo, double hi) { return {lo, hi, false, false}; }    ///< [lo, hi]
constexpr Range between(double lo, double hi) { return {lo, hi, true, true}; }     ///< (lo, hi)
constexpr Range from_below(double lo, double hi) { return {lo, hi, false, true}; } ///< [lo, hi)

/// How a per-joint vector (Eigen::VectorXd) is sized.
struct FieldSpec {
  const char* name;   ///< key inside its struct (the YAML key and the Python attribute)
  const char* unit;   ///< SI unit ("" for a ratio or a choice)
  Range range;        ///< numbers and integers; each entry of a vector; unused for bool and choices
  const char* doc;    ///< one line, with the paper's symbol where there is one
  double per_joint = 0.0;  ///< Eigen::VectorXd fields: the default of every joint's entry
};

/// A named value of an enum parameter ("trapezoid" -> BetaQuadrature::kTrapezoid).
template <class E>
struct Choice {
  const char* name;
  E value;
};

/// The name of an enum value in a choice list ("?" if absent).
template <class E>
const char* choiceName(std::span<const Choice<E>> options, E value) {
  for (const auto& o : options)
    if (o.value == value) return o.name;
  return "?";
}

/// "a | b | c"
template <class E>
std::string choiceList(std::span<const Choice<E>> options) {
  std::string t;
  for (const auto& o : options) t += (t.empty() ? "" : " | ") + std::string(o.name);
  return t;
}

// ---- the checks every entry point uses (validate(), YAML, Python): one message format ----

/// Throws ConfigError "<key>: must be a finite number in <range> <unit> (got <x>)".
void checkNumber(const std::string& key, double x, const FieldSpec& spec);
/// Throws ConfigError "<key>: must be an integer in [lo, hi] (got <x>)".
void checkInteger(const std::string& key, double x, const FieldSpec& spec);
/// Each entry with checkNumber ("<key>[i]"); size n when n >= 0.
void checkVector(const std::string& key, const Eigen::Ref<const Eigen::VectorXd>& x, const FieldSpec& spec,
                 Eigen::Index n);

/// validate() of every described struct: each field against its spec, then the rules.
/// Keys are prefix + the field's path ("controller." + "supervisor.engage_force").
/// n: the robot's joints (per-joint vectors must have n entries).
template <class T>
class ValidateVisitor {
 public:
  ValidateVisitor(const T& obj, std::string prefix, int n) : obj_(obj), prefix_(std::move(prefix)), n_(n) {}

  template <class F>
  void operator()(F T::*member, const FieldSpec& spec) const {
    const F& x = obj_.*member;
    const std::string key = prefix_ + spec.name;
    if constexpr (std::is_same_v<F, bool>) {
      (void)x;
    } else if constexpr (std::is_integral_v<F>) {
      checkInteger(key, static_cast<double>(x), spec);
    } else if constexpr (std::is_floating_point_v<F>) {
      checkNumber(key, x, spec);
    } else {  // Eigen vectors: fixed size, or per joint
      checkVector(key, x, spec, F::SizeAtCompileTime == Eigen::Dynamic ? n_ : F::SizeAtCompileTime);
    }
  }
  template <class E>
  void operator()(E T::*, const FieldSpec&, std::span<const Choice<E>>) const {}  // an enum holds a valid value

  template <class S>
  void group(S T::*member, const char* name) const {
    ValidateVisitor<S> sub(obj_.*member, prefix_ + name + ".", n_);
    S::describe(sub);
  }
  /// A check across fields: `check(obj, prefix)` returns "" or the reason, which is reported
  /// under prefix + key (e.g. "must be below controller.frame.switch_on (got 0.99 >= 0.97)").
  template <class Check>
  void rule(const char* key, Check check) const {
    const std::string why = check(obj_, prefix_);
    if (!why.empty()) throw ConfigError(prefix_ + key + ": " + why);
  }

 private:
  const T& obj_;
  std::string prefix_;
  int n_;
};

/// Validates a described struct; throws ConfigError naming the first bad key.
template <class T>
void validateParams(const T& obj, const std::string& prefix, int n) {
  ValidateVisitor<T> v(obj, prefix, n);
  T::describe(v);
}

/// Sizes every per-joint vector of a described struct to n entries of its FieldSpec::per_joint.
template <class T>
class DefaultsVisitor {
 public:
  DefaultsVisitor(T& obj, int n) : obj_(obj), n_(n) {}
  template <class F>
  void operator()(F T::*member, const FieldSpec& spec) const {
    if constexpr (std::is_same_v<F, Eigen::VectorXd>) (obj_.*member) = Eigen::VectorXd::Constant(n_, spec.per_joint);
  }
  template <class E>
  void operator()(E T::*, const FieldSpec&, std::span<const Choice<E>>) const {}
  template <class S>
  void group(S T::*member, const char*) const {
    DefaultsVisitor<S> sub(obj_.*member, n_);
    S::describe(sub);
  }
  template <class Check>
  void rule(const char*, Check) const {}

 private:
  T& obj_;
  int n_;
};

/// A default-constructed T with its per-joint vectors sized for n joints (n >= 1).
template <class T>
T defaultsFor(int n) {
  if (n < 1 || n > 1000) throw ConfigError("n: must be in [1, 1000] joints (got " + std::to_string(n) + ")");
  T obj{};
  DefaultsVisitor<T> v(obj, n);
  T::describe(v);
  return obj;
}

/// The path of the first field in which two described structs differ ("" if none): exact
/// comparison (vectors entry by entry, sizes included).
template <class T>
class DifferenceVisitor {
 public:
  DifferenceVisitor(const T& a, const T& b, std::string prefix, std::string& first)
      : a_(a), b_(b), prefix_(std::move(prefix)), first_(first) {}
  template <class F>
  void operator()(F T::*m, const FieldSpec& spec) const {
    if (!first_.empty()) return;
    bool same;
    if constexpr (std::is_arithmetic_v<F>) same = a_.*m == b_.*m;
    else same = (a_.*m).size() == (b_.*m).size() && (a_.*m) == (b_.*m);
    if (!same) first_ = prefix_ + spec.name;
  }
  template <class E>
  void operator()(E T::*m, const FieldSpec& spec, std::span<const Choice<E>>) const {
    if (first_.empty() && a_.*m != b_.*m) first_ = prefix_ + spec.name;
  }
  template <class S>
  void group(S T::*m, const char* name) const {
    DifferenceVisitor<S> sub(a_.*m, b_.*m, prefix_ + name + ".", first_);
    S::describe(sub);
  }
  template <class Check>
  void rule(const char*, Check) const {}

 private:
  const T& a_;
  const T& b_;
  std::string prefix_;
  std::string& first_;
};

template <class T>
std::string firstDifference(const T& a, const T& b) {
  std::string first;
  DifferenceVisitor<T> v(a, b, "", first);
  T::describe(v);
  return first;
}

}  // namespace hfvc
