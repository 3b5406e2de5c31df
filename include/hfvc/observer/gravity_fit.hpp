// hfvc — observer stage: the gravity the model lacks, fitted to the start-up tare
// (docs/method.md#gravity-fit). An extension; off by default.
//
// At rest and untouched, the tare measures b0 = g_used(q0) - g_true(q0): the gravity the model
// lacks at the tare pose (a payload, mass errors), with the opposite sign. Taring removes it at q0
// only. Away from q0 the missing gravity changes, and the change stays in r, where the estimator
// reports it as a force, and on the arm, where nothing compensates it (the null space drifts).
// The fit explains -b0 by
//
//   dg(q) = s g_used(q) + Y_load(q) [m, m c]
//
// a scale s of the gravity model (`scale`) and a point load m at c on the last link (`load`),
// by least squares with a ridge (columns normalized). At one pose, seven equations cannot fix the
// load's offset along gravity, nor separate terms with nearly the same torque pattern: the ridge
// sets what the tare cannot see to zero. The Pipeline then
//   * evaluates the residual with g_used + dg(q) - dg(q0) (zero at q0: no step at the fit), and
//   * adds dg(q) to the command in every mode that commands a torque.
// A fit with |m| > max_mass, a centre |c| > max_com or |s| > max_scale is rejected (someone touched
// the arm during the tare, a torque-sensor offset, or an error not of this form): then dg = 0 and
// the chain is as without the fit; with `scale` too, a load outside max_com is first dropped and
// the scale fitted alone. The centre bound matters most: a constant offset, which the
// tare alone removes at every pose, fits as a light load far away (1 N m on joint 6 of
// experiment 2's pose: 0.51 kg at 2.4 m), whose gravity then changes fast with the pose.
#pragma once

#include "hfvc/common/params.hpp"

#include <Eigen/Core>

namespace hfvc {

struct GravityFitParams {
  bool load = false;       ///< fit a point load on the last link: its mass and first moment
  bool scale = false;      ///< fit a scale of the gravity model (a mass error common to every link)
  double max_mass = 5.0;   ///< [kg] a larger fitted load rejects the fit
  double max_com = 0.3;    ///< [m] a fitted centre farther from the last joint's origin rejects it
  double max_scale = 0.3;  ///< |s| above this rejects the fit
  double ridge = 1e-4;     ///< ridge, relative to the largest squared singular value of the columns

  template <class V>
  static void describe(V& v) {
    using P = GravityFitParams;
    v(&P::load, {"load", "", {}, "fit a point load on the last link (mass, centre) to the start-up tare, and compensate its gravity in the residual and the command"});
    v(&P::scale, {"scale", "", {}, "fit a scale of the gravity model to the tare likewise (a mass error common to every link)"});
    v(&P::max_mass, {"max_mass", "kg", above(0, 100), "a fitted load heavier than this rejects the fit (no compensation)"});
    v(&P::max_com, {"max_com", "m", above(0, 2), "a fitted load centre farther than this from the last joint (|m c| > max_com |m|) rejects the fit"});
    v(&P::max_scale, {"max_scale", "", above(0, 1), "a fitted |scale| above this rejects the fit"});
    v(&P::ridge, {"ridge", "", above(0, 1), "ridge of the fit, relative to its largest squared singular value: what the tare pose cannot see is set to 0"});
  }
  bool enabled() const { return load || scale; }
};

/// What the fit found, and dg at the last evaluated pose. Create with GravityFit::makeState().
struct GravityFitState {
  bool fitted = false;    ///< a fit was accepted: dg is in use
  bool rejected = false;  ///< the last fit was outside the limits, or not finite (dg = 0)
  double scale = 0.0;     ///< s
  double mass = 0.0;      ///< m [kg]
  Eigen::Vector3d moment = Eigen::Vector3d::Zero();  ///< m c [kg m], last link's frame
  Eigen::VectorXd dg;     ///< dg(q) at the last evaluate() [N m]
  Eigen::VectorXd dg0;    ///< dg(q0), at the tare pose [N m]
};

class GravityFit {
 public:
  /// Validates; throws ConfigError naming the key ("observer.gravity_fit.").
  GravityFit(int n, GravityFitParams params);

  const GravityFitParams& params() const { return params_; }
  bool enabled() const { return params_.enabled(); }
  /// A state with nothing fitted (allocates: configuration).
  GravityFitState makeState() const;
  /// Forgets the fit (dg = 0). No allocation.
  void clear(GravityFitState& s) const;

  /// Fits to the tared bias b0 at the tare pose, with g_used(q0) and Y_load(q0) (RobotData).
  /// Accepts or rejects it (s.fitted, s.rejected); sets dg0 and dg to dg(q0). No allocation.
  void fit(GravityFitState& s, const Eigen::Ref<const Eigen::VectorXd>& bias, const Eigen::Ref<const Eigen::VectorXd>& g0,
           const Eigen::Matrix<double, Eigen::Dynamic, 4>& Y0) const;
  /// s.dg = dg(q) from g_used(q) and Y_load(q); zero unless fitted. No allocation.
  void evaluate(GravityFitState& s, const Eigen::Ref<const Eigen::VectorXd>& g,
                const Eigen::Matrix<double, Eigen::Dynamic, 4>& Y) const;

 private:
  int n_;
  GravityFitParams params_;
};

}  // namespace hfvc
