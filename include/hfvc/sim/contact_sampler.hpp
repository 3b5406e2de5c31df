// hfvc simulation — random physical contacts: a point on a link's collision surface that a hand
// can reach, and a push into it (the accuracy study of the proprioceptive localizer, its tests).
#pragma once

#include "hfvc/model/robot_model.hpp"

#include <random>

namespace hfvc::sim {

struct ContactSample {
  ContactPoint contact;                              ///< link k, point in link k's frame [m]
  Eigen::Vector3d point = Eigen::Vector3d::Zero();   ///< world [m]
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  ///< outward surface normal, world
  Eigen::Vector3d force = Eigen::Vector3d::Zero();   ///< the push on the robot, world [N]
};

struct ContactSamplerParams {
  double min_force = 5.0, max_force = 30.0;  ///< [N], uniform
  double max_angle = 0.5235987755982988;     ///< [rad] of the push from the inward normal (30 deg)
  double clearance = 0.01;                   ///< [m] from every other link's and cylinder's surface
  double approach_length = 0.1;              ///< [m] free of the robot along -force
};

/// A point uniform over link k's collision surface (area-weighted over its cylinders), at the
/// posture in `data` (after computeDynamics), with a push of uniform magnitude whose direction is
/// uniform over the cone around the inward normal. Points inside or near another cylinder or
/// link, or whose approach the robot blocks, are drawn again (at most 1000 times; returns false
/// if none was found).
bool sampleContact(const RobotModel& model, const RobotData& data, int k, const ContactSamplerParams& p,
                   std::mt19937& rng, ContactSample& out);

/// Signed distance [m] from the world point x to the robot's collision geometry at the posture
/// in `data`, skipping cylinder `skip_cylinder` of link `skip_link` (-1: none).
double distanceToRobot(const RobotModel& model, const RobotData& data, const Eigen::Vector3d& x, int skip_link = -1,
                       int skip_cylinder = -1);

}  // namespace hfvc::sim
