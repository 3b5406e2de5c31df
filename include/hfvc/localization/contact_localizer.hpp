// hfvc — localization stage: maps a located 3-D contact point (e.g. from a depth camera) onto
// the robot's collision surface, giving link k and p_c in the link frame (paper Sec. II-A).
//
// Depth images arrive late (Kinect: tens of ms). recordState() keeps a short history of q, so
// locate() maps the point with the posture the robot had when the image was captured.
// Real-time safe: the history is a preallocated ring buffer; no call allocates.
#pragma once

#include "hfvc/common/params.hpp"
#include "hfvc/model/robot_model.hpp"

#include <vector>

namespace hfvc {

struct LocalizerParams {
  double max_distance = 0.05;  ///< [m]
  double history = 0.5;        ///< [s]
  int min_link = 1;

  template <class V>
  static void describe(V& v) {
    using P = LocalizerParams;
    v(&P::max_distance, {"max_distance", "m", above(0, 1), "reject camera points farther than this from every link surface"});
    v(&P::history, {"history", "s", above(0, 10), "how far back the posture history reaches (at least the camera's latency)"});
    v(&P::min_link, {"min_link", "", within(1, 1000), "the camera path's localizer: only links min_link..n are candidates for the camera's point (at most n); the camera-free localizer has its own, localization.proprioceptive.min_link"});
  }
  void validate(int n) const;  ///< throws ConfigError; min_link must be at most n
};

struct LocalizationResult {
  bool valid = false;
  ContactPoint contact;         ///< link k and the projected point in link k's frame
  double distance = 0.0;        ///< [m] distance of the measured point to that surface
};

class ContactLocalizer {
 public:
  /// Validates; allocates the history. dt: the period of recordState() calls [s], [1e-5, 0.1].
  ContactLocalizer(const RobotModel& model, LocalizerParams params, double dt);

  /// Records the robot's posture at time t [s]. Call every cycle. No allocation.
  void recordState(double t, const Eigen::Ref<const Eigen::VectorXd>& q);

  /// Maps `point_world` [m], captured at time t_capture [s], onto the nearest link surface,
  /// using the recorded posture closest to t_capture. No allocation.
  LocalizationResult locate(double t_capture, const Eigen::Vector3d& point_world);

  /// Nearest point on link k's collision surface to p (link frame); returns the distance.
  double projectToLinkSurface(int k, const Eigen::Vector3d& p, Eigen::Vector3d& on_surface) const;

 private:
  const RobotModel& model_;
  LocalizerParams params_;
  RobotData data_;
  Eigen::MatrixXd q_hist_;        ///< n x N ring buffer
  std::vector<double> t_hist_;    ///< N times
  int head_ = 0, count_ = 0;
};

}  // namespace hfvc
