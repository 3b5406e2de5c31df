// Test support: the pipeline in closed loop with the ideal plant, emulating a robot that
// adds its own gravity compensation and reports link-side joint torques (as FRI does).
#pragma once

#include "hfvc/pipeline.hpp"
#include "support/ideal_plant.hpp"

namespace hfvc::test {

struct Rig {
  explicit Rig(const RobotModel& m, const PipelineParams& p, const Eigen::VectorXd& q0, double period = 1e-3)
      : model(m), plant(m), pipe(m, p, period) {
    plant.q = q0;
    plant.dq.setZero();
    meas.resize(m.n());
    tau_applied = plant.gravity(q0);
  }

  /// One control period: measure, update the pipeline, apply tau + g(q) for dt.
  const PipelineOutput& step(const ControlReference& ref) {
    meas.q = plant.q;
    meas.dq = plant.dq;
    meas.tau_msr = tau_applied;  // torque that acted over the last period
    meas.g_robot = plant.gravity(plant.q);
    const PipelineOutput& out = pipe.update(meas, ref);
    tau_applied = out.tau + meas.g_robot;
    plant.step(tau_applied, pipe.dt(), substeps);
    t += pipe.dt();
    return out;
  }

  const RobotModel& model;
  IdealPlant plant;
  Pipeline pipe;
  Measurements meas;
  Eigen::VectorXd tau_applied;
  double t = 0.0;
  int substeps = 2;
};

}  // namespace hfvc::test
