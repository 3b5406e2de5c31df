// Uses the installed hfvc package from another project: loads a URDF, builds the pipeline and
// runs it at 1 kHz on a robot that stands still while a 12 N push acts at a point of link 6.
// The "robot" here is the model itself (tau_msr = g - J^T F): enough to show the chain engages.
// Exit 0 when it engaged and estimated the push to 1 %; 1 otherwise.
#include <hfvc/pipeline.hpp>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s ROBOT.urdf\n", argv[0]);
    return 2;
  }
  // ---- parameters ----
  const hfvc::RobotModel model = hfvc::RobotModel::fromUrdf(argv[1]);
  const int n = model.n();
  hfvc::Pipeline pipe(model, hfvc::PipelineParams::defaults(n), 1e-3);  // dt = 1 ms
  Eigen::VectorXd q = Eigen::VectorXd::Zero(n);
  q.head(std::min(n, 7)) << 0.0, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0;
  const hfvc::ContactPoint contact{6, Eigen::Vector3d(0.0, -0.065, 0.04)};
  const Eigen::Vector3d push(0.0, 12.0, 0.0);  // [N], world

  // ---- what the robot would report: at rest, its joint torques holding the push ----
  hfvc::RobotData d(model);
  hfvc::computeDynamics(model, d, q, Eigen::VectorXd::Zero(n));
  hfvc::computeContactKinematics(model, d, contact);
  hfvc::Measurements m;
  m.resize(n);
  m.q = q;
  m.g_robot = d.g;
  hfvc::ControlReference ref;
  ref.F_d = 15.0;

  // ---- the loop: 0.3 s unloaded (the residual's taring), then the push ----
  bool engaged = false;
  for (int k = 0; k < 1000; ++k) {
    const bool pushed = k >= 300;
    m.tau_msr = pushed ? Eigen::VectorXd(d.g - d.J_c.transpose() * push) : d.g;
    m.contact_valid = pushed;
    m.contact = contact;
    const hfvc::PipelineOutput& out = pipe.update(m, ref);
    engaged = engaged || out.mode == hfvc::Mode::kEngaged;
  }
  const Eigen::Vector3d F = pipe.output().force.F;
  std::printf("engaged: %s, F_hat = [%.3f %.3f %.3f] N (applied [%.1f %.1f %.1f])\n", engaged ? "yes" : "no", F.x(), F.y(),
              F.z(), push.x(), push.y(), push.z());
  return engaged && (F - push).norm() < 0.01 * push.norm() ? 0 : 1;
}
