#include "hfvc/frame/task_frame.hpp"

#include "hfvc/common/validation.hpp"

#include <cmath>

namespace hfvc {

Eigen::Matrix3d taskFrameFromReference(const Eigen::Vector3d& w, const Eigen::Vector3d& a) {
  const double aw = a.dot(w);
  Eigen::Vector3d v = a - aw * w;
  v /= std::sqrt(std::max(1.0 - aw * aw, 0.0));
  // One re-orthogonalization step keeps v.w at round-off level even when a.w is large.
  v -= v.dot(w) * w;
  v.normalize();
  Eigen::Matrix3d R;
  R.col(0) = v.cross(w);
  R.col(1) = v;
  R.col(2) = w;
  return R;
}

TaskFrame::TaskFrame(TaskFrameParams params) : params_(params) { params_.validate(); }

FrameStatus TaskFrame::update(TaskFrameState& s, const Eigen::Vector3d& F_hat, Eigen::Matrix3d& R) const {
  const double f = F_hat.norm();
  if (!(f >= params_.min_force) || !std::isfinite(f)) return FrameStatus::kNoFrame;
  const Eigen::Vector3d w = F_hat / f;
  const double wx = std::abs(w.x());
  if (s.fallback && wx < params_.switch_off) s.fallback = false;
  if (!s.fallback && wx > params_.switch_on) s.fallback = true;
  if (!s.fallback) {
    R = taskFrameFromReference(w, Eigen::Vector3d::UnitX());
    return FrameStatus::kOk;
  }
  const double sgn = w.x() >= 0.0 ? 1.0 : -1.0;
  R = taskFrameFromReference(w, Eigen::Vector3d(0.0, -sgn, 0.0));
  return FrameStatus::kFallback;
}

}  // namespace hfvc
