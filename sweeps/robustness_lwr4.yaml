# Robustness of the whole chain on the LWR4 (experiment 1's set-up) over random people, poses and
# robots: a random contact on links 5-7 (a point on the link's collision surface that a hand can
# reach, pushed within 30 deg of the inward normal), the hand's stiffness, F_d, nu_d in a random
# direction, a random initial posture at least 0.3 rad inside every joint limit, mass error,
# payload, joint friction and camera noise, and every seed. docs/sweeps.md
name: robustness_lwr4
description: >-
  Experiment 1's set-up with a random contact on links 5-7, hand stiffness 200-5000 N/m, F_d 5-30 N,
  nu_d up to 0.04 m/s in a random direction, a random posture 0.3 rad inside the limits, mass error
  +-10 %, payload 0-1 kg, friction x0.5-2, camera noise x0.5-3, all seeds random.
base: ../experiments/exp1_link6_line.yaml
samples: 1000
seed: 7
timeout: 120
# The configuration this sweep certifies: the paper's law with the extensions a random person,
# pose and robot need (docs/sweeps.md#certified). Each is off by default; a --set overrides any
# of them, e.g. the paper's law with the default extensions only: --set controller.control.K_PN=0
# --set controller.control.K_JL=0 --set controller.control.posture_projection=dynamic
# --set controller.control.retention_stiffness=0 --set controller.observer.gravity_fit.load=false
set:
  controller.control.K_PN: 5                               # null-space posture [1/s^2]
  controller.control.K_JL: 100                             # null-space joint-limit spring [1/s^2]
  controller.control.posture_projection: kinematic         # ... through I - J^+ J
  controller.control.retention_stiffness: 5000             # contact retention [N/m]
  controller.observer.gravity_fit.load: true               # the payload fitted to the start-up tare
sample:
  human.stiffness: {dist: log_uniform, low: 200, high: 5000}
  reference.F_d: {dist: uniform, low: 5, high: 30}
  plant.mass_error: {dist: uniform, low: -0.10, high: 0.10}
  plant.payload_mass: {dist: uniform, low: 0.0, high: 1.0}
  camera.seed: seed
  plant.seed: seed
  human.seed: seed
derived:
  posture: {kind: posture, margin: 0.3}               # robot.q0
  contact: {kind: contact, links: [5, 6, 7], cone_deg: 30}   # human.link, human.point, human.direction
  nu: {kind: planar_velocity, max_speed: 0.04}        # reference.nu_d
  friction: {kind: scale, keys: [plant.viscous, plant.coulomb], factor: {dist: uniform, low: 0.5, high: 2.0}}
  camera_noise: {kind: scale, keys: [camera.lateral_noise_px], factor: {dist: uniform, low: 0.5, high: 3.0}}
# the loose bounds of the robustness goal; the safety checks of the fault matrix
bounds:
  rms_force_error: {op: "<=", value: 2.5}
  rms_estimate_error: {op: "<=", value: 2.5}
  rms_velocity_error: {op: "<=", value: 0.005}
safety: true
