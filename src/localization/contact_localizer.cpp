#include "hfvc/localization/contact_localizer.hpp"

#include "hfvc/common/validation.hpp"

#include <pinocchio/algorithm/kinematics.hpp>

#include <cmath>
#include <limits>

namespace hfvc {

void LocalizerParams::validate(int n) const {
  validateParams(*this, "localization.", n);
  if (min_link > n)
    throw ConfigError("localization.min_link: must be in [1, " + std::to_string(n) + "] (got " + std::to_string(min_link) + ")");
}

ContactLocalizer::ContactLocalizer(const RobotModel& model, LocalizerParams params, double dt)
    : model_(model), params_(params), data_(model) {
  params_.validate(model.n());
  requireRange("dt", dt, 1e-5, 0.1, false, "s");
  const int N = static_cast<int>(std::ceil(params_.history / dt)) + 1;
  q_hist_ = Eigen::MatrixXd::Zero(model.n(), N);
  t_hist_.assign(static_cast<size_t>(N), 0.0);
}

void ContactLocalizer::recordState(double t, const Eigen::Ref<const Eigen::VectorXd>& q) {
  head_ = (head_ + 1) % static_cast<int>(t_hist_.size());
  q_hist_.col(head_) = q;
  t_hist_[static_cast<size_t>(head_)] = t;
  if (count_ < static_cast<int>(t_hist_.size())) ++count_;
}

double ContactLocalizer::projectToLinkSurface(int k, const Eigen::Vector3d& p, Eigen::Vector3d& on_surface) const {
  double best = std::numeric_limits<double>::infinity();
  for (const LinkCylinder& c : model_.linkGeometry(k)) {
    const Eigen::Vector3d pc = c.pose_in_link.inverse() * p;
    const double h = 0.5 * c.length, R = c.radius;
    const double rho = std::hypot(pc.x(), pc.y());
    const Eigen::Vector2d radial = rho > 1e-12 ? Eigen::Vector2d(pc.x() / rho, pc.y() / rho) : Eigen::Vector2d(1, 0);
    // candidate on the side: rho = R, z clamped; candidates on the caps: z = +-h, rho clamped
    const Eigen::Vector3d side(R * radial.x(), R * radial.y(), std::min(std::max(pc.z(), -h), h));
    const double rc = std::min(rho, R);
    const Eigen::Vector3d cap(rc * radial.x(), rc * radial.y(), pc.z() >= 0 ? h : -h);
    for (const Eigen::Vector3d& cand : {side, cap}) {
      const double d = (cand - pc).norm();
      if (d < best) {
        best = d;
        on_surface = c.pose_in_link * cand;
      }
    }
  }
  return best;
}

LocalizationResult ContactLocalizer::locate(double t_capture, const Eigen::Vector3d& point_world) {
  LocalizationResult res;
  if (count_ == 0 || !point_world.allFinite() || !std::isfinite(t_capture)) return res;
  // the recorded posture nearest in time to the capture
  int best_i = head_;
  double best_dt = std::numeric_limits<double>::infinity();
  const int N = static_cast<int>(t_hist_.size());
  for (int j = 0; j < count_; ++j) {
    const int i = (head_ - j + N) % N;
    const double d = std::abs(t_hist_[static_cast<size_t>(i)] - t_capture);
    if (d < best_dt) {
      best_dt = d;
      best_i = i;
    }
  }
  pinocchio::forwardKinematics(model_.pinocchio(), data_.pin, q_hist_.col(best_i));
  double best = std::numeric_limits<double>::infinity();
  for (int k = params_.min_link; k <= model_.n(); ++k) {
    const pinocchio::SE3& T = data_.pin.oMi[static_cast<size_t>(k)];
    const Eigen::Vector3d p_link = T.actInv(point_world);
    Eigen::Vector3d on;
    const double d = projectToLinkSurface(k, p_link, on);
    if (d < best) {
      best = d;
      res.contact = {k, on};
      res.distance = d;
    }
  }
  res.valid = best <= params_.max_distance;
  return res;
}

}  // namespace hfvc
