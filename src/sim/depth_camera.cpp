#include "hfvc/sim/depth_camera.hpp"

#include "hfvc/common/validation.hpp"

#include <cmath>

namespace hfvc::sim {

void CameraParams::validate() const {
  requireRange("camera.rate", rate, 0.0, 1000.0, true, "Hz");
  requireRange("camera.latency", latency, 0.0, 1.0, false, "s");
  if (!position.allFinite() || !look_at.allFinite() || (look_at - position).norm() < 1e-6)
    throw ConfigError("camera.position, camera.look_at: must be finite and distinct points");
  requireRange("camera.axial_a", axial_a, 0.0, 1.0, false, "m");
  requireRange("camera.axial_b", axial_b, 0.0, 1.0, false, "1/m");
  requireRange("camera.lateral_noise_px", lateral_noise_px, 0.0, 100.0, false, "px");
  requireRange("camera.focal_px", focal_px, 1.0, 1e5, false, "px");
  requireRange("camera.detect_distance", detect_distance, 0.0, 1.0, false, "m");
  requireRange("camera.dropout_start", dropout_start, 0.0, 1e6, false, "s");
  requireRange("camera.dropout_duration", dropout_duration, 0.0, 1e6, false, "s");
}

DepthCamera::DepthCamera(CameraParams params) : p_(std::move(params)), rng_(p_.seed) {
  p_.validate();
  const Eigen::Vector3d z = (p_.look_at - p_.position).normalized();
  const Eigen::Vector3d up = std::abs(z.z()) < 0.99 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
  const Eigen::Vector3d x = up.cross(z).normalized();
  R_wc_.col(0) = x;
  R_wc_.col(1) = z.cross(x);
  R_wc_.col(2) = z;
}

bool DepthCamera::update(double t, bool touching, const Eigen::Vector3d& true_point, CameraFrame& out) {
  if (t + 1e-12 >= next_capture_) {
    next_capture_ += 1.0 / p_.rate;
    const bool dropped = t >= p_.dropout_start && t < p_.dropout_start + p_.dropout_duration;
    if (touching && !dropped) {
      Eigen::Vector3d pc = R_wc_.transpose() * (true_point - p_.position);
      if (p_.noise) {
        const double z = std::max(pc.z(), 0.1);
        const double sz = p_.axial_a + p_.axial_b * (z - 0.4) * (z - 0.4);
        const double sxy = p_.lateral_noise_px * z / p_.focal_px;
        pc += Eigen::Vector3d(sxy * n_(rng_), sxy * n_(rng_), sz * n_(rng_));
      }
      pending_.push_back({t, p_.position + R_wc_ * pc});
    }
  }
  if (!pending_.empty() && t + 1e-12 >= pending_.front().t_capture + p_.latency) {
    out = pending_.front();
    pending_.pop_front();
    return true;
  }
  return false;
}

}  // namespace hfvc::sim
