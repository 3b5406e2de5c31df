# Experiment 2 of the paper (Sec. V, Figs. 7-9): contact on link 7, pushed mostly along world X,
# a circle of radius 0.12 m and period 10 s in the plane orthogonal to the force (eq. (24)),
# for 40 s (4 laps). The push is within 6 deg of the x axis: the task frame uses its fallback
# reference axis there (docs/method.md#task-frame).
# Realistic: sensor noise, joint friction, 5 % mass error.
name: exp2_link7_circle_proprio
duration: 43.5
robot:
  urdf: models/lwr4.urdf
  armature: [0.4, 0.4, 0.2, 0.2, 0.1, 0.05, 0.05]   # assumed apparent rotor inertia, docs/model.md
  q0: [0.0, -0.4, 0.0, 1.7, 0.0, -1.0, 0.0]
dt: 0.001   # control period [s]: the Pipeline's, the plant's and the localizer's
controller:
  # The residual takes its momentum from a lag-free central difference of q (one sample late):
  # the filtered encoder velocity lags ~2 ms, which the -J^T F_hat cancellation feeds back.
  # gravity_fit (an extension, docs/method.md#gravity-fit): the 5 % mass error's gravity, fitted
  # to the start-up tare. Without it, the velocity RMS was 3.0-3.2 mm/s at 3 of 20 seed triples
  # (bound 3 mm/s), once the tare stopped keeping 10 % of the bias (2026-12-18); with it 2.7.
  observer: {gain: 50, velocity: central_difference, torque: measured, use_robot_gravity: true, tare_time: 0.2,
             gravity_fit: {load: true, scale: true}}
  # K_PN: null-space posture stiffness toward q at engagement (an extension, docs/method.md):
  # with damping alone the wrist drifts over the 4 laps, and joint 6 crossed its limit.
  control: {k_f: 5.8, k_df: 18.5, K_nu: [42, 42], K_nu_i: [155, 155], K_N: 15, K_PN: 5}
  supervisor: {engage_force: 5.0, release_ratio: 0.5}
reference:
  F_d: 15.0
  type: circle
  radius: 0.12
  period: 10.0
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
  link: 7
  point: [-0.045, 0.0, 0.025]
  direction: [-1.0, 0.08, 0.05]
  stiffness: 500
  damping: 10
  t_approach: 0.3
  approach_time: 0.4
  push_force: 10.0
  push_time: 0.3
  t_extra_push: 41.5
  t_release: 42.3
localization:
  source: proprioceptive
