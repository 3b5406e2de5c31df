// hfvc example: the pipeline in your own 1 kHz loop, here against the MuJoCo plant.
//
// WARNING: on a real arm, run this only with the robot's own safety limits active, a person
// at the emergency stop, and after checking the model (docs/model.md). The simulated "camera"
// below is perfect: on the robot, fill meas.contact from your localization.
//
// A hand pushes link 6 with 10 N, the arm engages, regulates 15 N along the push and moves at
// nu_d = [15, 30] mm/s in the orthogonal plane for 3 s; then the hand lets go and the arm
// stops. Exits 1 if it never engaged, or if the contact drifted away while holding.
//   build/examples/example_closed_loop models/lwr4.urdf
#include <hfvc/pipeline.hpp>
#include <hfvc/plant/mujoco_plant.hpp>
#include <hfvc/sim/human_partner.hpp>

#include <cstdio>

int main(int argc, char** argv) {
  if (argc != 2) return std::fprintf(stderr, "usage: %s ROBOT.urdf\n", argv[0]), 2;

  // ---- parameters ----
  const Eigen::VectorXd armature = (Eigen::VectorXd(7) << 0.4, 0.4, 0.2, 0.2, 0.1, 0.05, 0.05).finished();
  const hfvc::RobotModel model = hfvc::RobotModel::fromUrdf(argv[1], armature);
  hfvc::PipelineParams params = hfvc::PipelineParams::defaults(model.n());  // paper's exp. 1 gains
  // the robot's velocity is a filtered difference (it lags): give the residual a lag-free one
  params.observer.velocity = hfvc::ObserverVelocity::kCentralDifference;
  const double dt = 1e-3;  // the control period: given once, to the pipeline (and the plant)
  hfvc::Pipeline pipe(model, params, dt);
  hfvc::ControlReference ref;
  ref.F_d = 15.0;
  const hfvc::ContactPoint touch{6, Eigen::Vector3d(0.0, -0.065, 0.039)};
  hfvc::sim::HumanParams hand;  // pushes along +y from 0.3 s, lets go at 4 s
  hand.direction = Eigen::Vector3d(0.05, 1.0, -0.05);
  hand.t_extra_push = 3.9;
  hand.t_release = 4.0;

  // ---- the plant (your robot) ----
  hfvc::sim::MujocoPlant robot(argv[1], model, hfvc::sim::PlantParams{}, dt);
  hfvc::sim::HumanPartner human(hand);
  robot.setContact(touch, [&](double t, const Eigen::Vector3d& x, const Eigen::Vector3d& xd) { return human.force(t, x, xd); });
  robot.reset((Eigen::VectorXd(7) << 0.0, -0.2, 0.0, 1.8, 0.0, -0.6, 0.0).finished());
  human.reset(robot.truth().contact_point);

  // ---- the loop ----
  hfvc::Measurements meas;
  meas.resize(model.n());
  double t_engaged = -1.0;
  for (int k = 0; k < 5000; ++k) {
    const double t = k * dt;
    const auto& r = robot.readings();  // what the robot reports
    meas.q = r.q;
    meas.dq = r.dq;
    meas.tau_msr = r.tau_msr;
    meas.g_robot = r.g_robot;
    meas.contact_valid = t > 0.3;  // the camera sees the hand
    meas.contact = touch;
    if (t_engaged >= 0.0) ref.nu_d << 0.015, 0.03;
    const hfvc::PipelineOutput& out = pipe.update(meas, ref);  // no allocation, never throws
    if (out.mode == hfvc::Mode::kEngaged && t_engaged < 0.0) t_engaged = t;
    if (out.mode != hfvc::Mode::kEngaged) ref.nu_d.setZero();
    if (k % 500 == 0)
      std::printf("t = %.1f s  %-8s |F_hat| = %5.2f N  |F| = %5.2f N\n", t, hfvc::toString(out.mode), out.force.norm(),
                  robot.truth().contact_force.norm());
    robot.step(out.tau);  // the robot adds its own gravity compensation
  }
  const hfvc::PipelineOutput& out = pipe.output();
  std::printf("engaged at %.3f s; final mode %s (%s)\n", t_engaged, hfvc::toString(out.mode), hfvc::toString(out.stop_reason));
  // abort on drift: after the stop the arm must hold the contact point still
  return t_engaged > 0.0 && robot.truth().contact_velocity.norm() < 0.005 ? 0 : 1;
}
