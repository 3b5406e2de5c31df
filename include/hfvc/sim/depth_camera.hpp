// hfvc simulation — a Kinect-like depth camera that reports where the hand touches the robot.
//
// Frames are captured at `rate` Hz, and each is delivered `latency` s later. A frame holds the
// true touch point, expressed in the camera frame, with depth noise along the optical axis,
//   sigma_z(z) = a + b (z - 0.4)^2   (a = 1.2 mm, b = 1.9 mm/m^2: the Kinect v1 axial model
//                                     of Nguyen, Izadi, Lovell, 3DIMPVT 2012),
// and lateral noise sigma_xy = lateral_noise_px * z / focal_px, mapped back to the world.
// A frame exists only while the hand is within `detect_distance` of the robot surface.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <deque>
#include <random>

namespace hfvc::sim {

struct CameraParams {
  double rate = 30.0;                 ///< [Hz] frame rate, (0, 1000]
  double latency = 0.05;              ///< [s] capture-to-delivery delay, [0, 1]
  Eigen::Vector3d position = Eigen::Vector3d(3.2, 0.0, 1.0);  ///< [m] world
  Eigen::Vector3d look_at = Eigen::Vector3d(0.0, 0.0, 0.8);   ///< [m] world point on the optical axis
  bool noise = true;                  ///< false: exact points (ideal variant)
  double axial_a = 0.0012;            ///< [m]
  double axial_b = 0.0019;            ///< [1/m]
  double lateral_noise_px = 0.8;      ///< [px]
  double focal_px = 525.0;            ///< [px] (640 x 480)
  double detect_distance = 0.005;     ///< [m] the hand is "touching" within this gap
  double dropout_start = 0.0;         ///< [s] start of a localization dropout (fault injection), >= 0
  double dropout_duration = 0.0;      ///< [s] no frames are captured for this long, >= 0 (0: none)
  unsigned seed = 3;
  void validate() const;
};

struct CameraFrame {
  double t_capture = 0.0;              ///< [s]
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  ///< measured touch point, world [m]
};

class DepthCamera {
 public:
  explicit DepthCamera(CameraParams params);
  /// Advance to time t [s]. `touching` and `true_point` describe the scene now. Returns true
  /// and fills `out` when a frame is delivered at this call.
  bool update(double t, bool touching, const Eigen::Vector3d& true_point, CameraFrame& out);
  const CameraParams& params() const { return p_; }

 private:
  CameraParams p_;
  Eigen::Matrix3d R_wc_;  ///< camera -> world rotation (z: optical axis)
  double next_capture_ = 0.0;
  std::deque<CameraFrame> pending_;
  std::mt19937 rng_;
  std::normal_distribution<double> n_{0.0, 1.0};
};

}  // namespace hfvc::sim
