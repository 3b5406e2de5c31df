// hfvc — frame stage: the contact task frame, paper eqs. (10)-(15), corrected.
//
// R_t = [u v w] with w = F_hat / |F_hat| (z_t along the force the human applies on the robot).
// Construction (Gram-Schmidt, docs/method.md#task-frame): with a reference world axis a,
//   v = (a - (a.w) w) / sqrt(1 - (a.w)^2),   u = v x w,   det R_t = +1.
// With a = x_0 this is the paper's construction (the printed (13)/(15) are garbled):
//   v = [sqrt(1-w_x^2), -w_x w_y / sqrt(1-w_x^2), -w_x w_z / sqrt(1-w_x^2)],
//   u = [0, -w_z, w_y] / sqrt(1-w_x^2).
// Case 3 of the paper (w_x = 0) is regular. Only |w_x| -> 1 is singular (case 1): there the
// frame switches to the fallback reference a = -sign(w_x) y_0, which reproduces the paper's
// case-1 matrix exactly at w = +-x_0, and switches back with hysteresis:
//   x -> fallback when |w_x| > switch_on,  fallback -> x when |w_x| < switch_off.
// So no division is ever by less than sqrt(1 - switch_on^2), and the frame cannot chatter.
#pragma once

#include "hfvc/common/params.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace hfvc {

struct TaskFrameParams {
  double min_force = 0.5;    ///< [N]
  double switch_on = 0.99;
  double switch_off = 0.97;

  template <class V>
  static void describe(V& v) {
    using P = TaskFrameParams;
    v(&P::min_force, {"min_force", "N", above(0, 1e3), "no task frame below this |F_hat|"});
    v(&P::switch_on, {"switch_on", "", between(0, 1), "|w_x| above which the fallback axis is used"});
    v(&P::switch_off, {"switch_off", "", between(0, 1), "|w_x| below which the x axis is used again (below switch_on)"});
    v.rule("switch_off", [](const P& p, const std::string& at) {
      return p.switch_off < p.switch_on ? std::string()
                                        : "must be below " + at + "switch_on (got " + detail::str(p.switch_off) +
                                              " >= " + detail::str(p.switch_on) + ")";
    });
  }
  void validate() const { validateParams(*this, "frame.", -1); }
};

enum class FrameStatus {
  kOk,       ///< frame built from the x_0 reference (the paper's)
  kFallback, ///< frame built from the fallback reference (near |w_x| = 1)
  kNoFrame,  ///< |F_hat| < min_force: no frame; R is left unchanged
};

/// Which reference axis the frame currently uses (the hysteresis memory).
struct TaskFrameState {
  bool fallback = false;
};

/// Pure construction from a unit vector w and a reference unit vector a not parallel to w.
/// Returns R = [u v w] with v along a's component orthogonal to w.
Eigen::Matrix3d taskFrameFromReference(const Eigen::Vector3d& w, const Eigen::Vector3d& a);

class TaskFrame {
 public:
  explicit TaskFrame(TaskFrameParams params = {});  ///< validates; throws ConfigError

  /// Builds R (world <- task) from F_hat [N, world]. Updates the hysteresis state. When the
  /// status is kNoFrame, R is not written. No allocation.
  FrameStatus update(TaskFrameState& s, const Eigen::Vector3d& F_hat, Eigen::Matrix3d& R) const;

  const TaskFrameParams& params() const { return params_; }

 private:
  TaskFrameParams params_;
};

}  // namespace hfvc
