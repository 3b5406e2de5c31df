# The camera-free robustness sweep's draws with the contact on link 4 instead of links 5-7:
# sweeps/robustness_lwr4_proprio.yaml with `contact: {links: [4]}` and 200 samples. With
# `min_link` 5 link 4 cannot be located, so no touch here should engage: the localizer searches
# link 4 as an alternative (localization.proprioceptive.lower_alternatives, docs/method.md#lower-links).
# Measured 2026-12-22: 0 of 200 engaged; with --set localization.proprioceptive.lower_alternatives=false
# 36 engaged, every one on the wrong link, one unsafe (94.7 N). No task here is expected to pass:
# "within every check" counts completed tasks, and a refusal is the right outcome.
name: robustness_lwr4_proprio_link4
description: >-
  Experiment 1's camera-free set-up with a random contact on link 4 (which the residual cannot
  locate), hand stiffness 200-5000 N/m, F_d 5-30 N, nu_d up to 0.04 m/s in a random direction, a
  random posture 0.3 rad inside the limits, mass error +-10 %, payload 0-1 kg, friction x0.5-2,
  all seeds random.
base: ../experiments/exp1_link6_line_proprio.yaml
samples: 200
seed: 7
timeout: 120
set:
  controller.control.K_PN: 5
  controller.control.K_JL: 100
  controller.control.posture_projection: kinematic
  controller.control.retention_stiffness: 5000
  controller.observer.gravity_fit.load: true
sample:
  human.stiffness: {dist: log_uniform, low: 200, high: 5000}
  reference.F_d: {dist: uniform, low: 5, high: 30}
  plant.mass_error: {dist: uniform, low: -0.10, high: 0.10}
  plant.payload_mass: {dist: uniform, low: 0.0, high: 1.0}
  camera.seed: seed     # no camera: drawn only to keep the other draws those of robustness_lwr4
  plant.seed: seed
  human.seed: seed
derived:
  posture: {kind: posture, margin: 0.3}
  contact: {kind: contact, links: [4], cone_deg: 30}
  nu: {kind: planar_velocity, max_speed: 0.04}
  friction: {kind: scale, keys: [plant.viscous, plant.coulomb], factor: {dist: uniform, low: 0.5, high: 2.0}}
bounds:
  rms_force_error: {op: "<=", value: 2.5}
  rms_estimate_error: {op: "<=", value: 2.5}
  rms_velocity_error: {op: "<=", value: 0.005}
safety: true
