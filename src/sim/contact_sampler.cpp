#include "hfvc/sim/contact_sampler.hpp"

#include <cmath>
#include <limits>

namespace hfvc::sim {


double distanceToRobot(const RobotModel& model, const RobotData& data, const Eigen::Vector3d& x, int skip_link,
                       int skip_cylinder) {
  double d = std::numeric_limits<double>::infinity();
  for (int k = 1; k <= model.n(); ++k) {
    const Eigen::Vector3d p = data.pin.oMi[static_cast<size_t>(k)].actInv(x);
    const auto& cyls = model.linkGeometry(k);
    for (int ci = 0; ci < static_cast<int>(cyls.size()); ++ci)
      if (!(k == skip_link && ci == skip_cylinder)) d = std::min(d, cyls[static_cast<size_t>(ci)].signedDistance(p));
  }
  return d;
}

bool sampleContact(const RobotModel& model, const RobotData& data, int k, const ContactSamplerParams& p,
                   std::mt19937& rng, ContactSample& out) {
  const auto& cyls = model.linkGeometry(k);
  if (cyls.empty()) return false;
  std::vector<double> areas;
  for (const LinkCylinder& c : cyls) areas.push_back(2 * M_PI * c.radius * c.length + 2 * M_PI * c.radius * c.radius);
  std::discrete_distribution<int> pick_cyl(areas.begin(), areas.end());
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const pinocchio::SE3& T = data.pin.oMi[static_cast<size_t>(k)];
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const int ci = pick_cyl(rng);
    const LinkCylinder& c = cyls[static_cast<size_t>(ci)];
    const double side = 2 * M_PI * c.radius * c.length, cap = M_PI * c.radius * c.radius;
    const double a = unit(rng) * (side + 2 * cap), phi = 2 * M_PI * unit(rng);
    Eigen::Vector3d pc, nc;
    if (a < side) {
      pc << c.radius * std::cos(phi), c.radius * std::sin(phi), (unit(rng) - 0.5) * c.length;
      nc << std::cos(phi), std::sin(phi), 0;
    } else {
      const double rho = c.radius * std::sqrt(unit(rng)), s = a < side + cap ? 1.0 : -1.0;
      pc << rho * std::cos(phi), rho * std::sin(phi), s * 0.5 * c.length;
      nc << 0, 0, s;
    }
    const Eigen::Vector3d x = T.act(Eigen::Vector3d(c.pose_in_link * pc));
    const Eigen::Vector3d n = T.rotation() * (c.pose_in_link.linear() * nc);
    if (distanceToRobot(model, data, x, k, ci) < p.clearance) continue;
    // a direction within max_angle of -n, uniform over the spherical cap
    const double cos_a = 1.0 - unit(rng) * (1.0 - std::cos(p.max_angle)), sin_a = std::sqrt(1.0 - cos_a * cos_a);
    const Eigen::Vector3d e1 = n.unitOrthogonal(), e2 = n.cross(e1);
    const double psi = 2 * M_PI * unit(rng);
    const Eigen::Vector3d dir = -cos_a * n + sin_a * (std::cos(psi) * e1 + std::sin(psi) * e2);
    bool blocked = false;
    for (double s = 0.01; s <= p.approach_length + 1e-12 && !blocked; s += 0.01)
      blocked = distanceToRobot(model, data, x - s * dir) < 0.0;
    if (blocked) continue;
    out.contact = {k, T.actInv(x)};
    out.point = x;
    out.normal = n;
    out.force = (p.min_force + (p.max_force - p.min_force) * unit(rng)) * dir;
    return true;
  }
  return false;
}

}  // namespace hfvc::sim
