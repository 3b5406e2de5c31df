# Experiment 1 of the paper (Sec. V, Figs. 3-5): contact on link 6, pushed mostly along world Y,
# constant velocity nu_d = [0.015, 0.03] m/s in the plane orthogonal to the force (slope 2).
# Realistic: sensor noise, joint friction, 5 % mass error.
# Proprioceptive variant: no camera at all. The contact point, its link and the force come from
# the residual alone (localization.source: proprioceptive, docs/method.md#proprioceptive).
# Everything else is the realistic experiment's.
# Every key is documented in docs/parameters.md (`hfvc params`).
name: exp1_link6_line_proprio
duration: 9.5
robot:
  urdf: models/lwr4.urdf
  armature: [0.4, 0.4, 0.2, 0.2, 0.1, 0.05, 0.05]   # assumed apparent rotor inertia, docs/model.md
  q0: [0.0, -0.2, 0.0, 1.8, 0.0, -0.6, 0.0]
dt: 0.001   # control period [s]: the Pipeline's, the plant's and the localizer's
controller:
  # The residual takes its momentum from a lag-free central difference of q (one sample late):
  # the filtered encoder velocity lags ~2 ms, which the -J^T F_hat cancellation feeds back.
  observer: {gain: 50, velocity: central_difference, torque: measured, use_robot_gravity: true, tare_time: 0.2}
  control: {k_f: 5.3, k_df: 18.5, K_nu: [60, 60], K_nu_i: [135, 135], K_N: 15}
  supervisor: {engage_force: 5.0, release_ratio: 0.5}
reference:
  F_d: 15.0
  type: constant
  nu_d: [0.015, 0.03]
plant:
  # MuJoCo semi-implicit Euler at the control rate (docs/simulation.md#integrator): the same
  # metrics as the RK4 x 4 reference within the table there, 5x faster.
  integrator: euler
  substeps: 1
  viscous: [1.0, 1.0, 0.5, 0.5, 0.3, 0.2, 0.1]
  coulomb: [0.8, 0.8, 0.5, 0.5, 0.3, 0.2, 0.1]
  encoder_resolution: 2.4e-6   # 14-bit motor encoder behind a 160:1 gear
  encoder_noise: 1.0e-6
  true_velocity: false
  velocity_cutoff: 100
  torque_noise: 0.05
  mass_error: 0.05
  mass_error_links: [1, 2, 3, 4, 5, 6, 7]
human:
  link: 6
  point: [0.0, -0.065, 0.039]
  direction: [0.05, 1.0, -0.05]
  stiffness: 500
  damping: 10
  t_approach: 0.3
  approach_time: 0.4
  push_force: 10.0
  push_time: 0.3
  t_extra_push: 7.5
  t_release: 8.3
localization:
  source: proprioceptive
