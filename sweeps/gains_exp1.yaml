# Experiment 1's force and velocity gains against the hand's stiffness: k_f, k_df and K_nu drawn
# log-uniformly around the paper's (k_f = 5.3, k_df = 18.5) and the project's K_nu = 60, with the
# hand 200-5000 N/m. The report's maps (k_f and k_df against the hand's stiffness) show where the
# force loop leaves its bounds, with the paper's gains marked (marks:). docs/sweeps.md
name: gains_exp1
description: "Experiment 1: k_f, k_df, K_nu and the hand's stiffness, a random design around the paper's gains."
base: ../experiments/exp1_link6_line.yaml
samples: 200
seed: 3
timeout: 120
sample:
  controller.control.k_f: {dist: log_uniform, low: 0.5, high: 100.0}
  controller.control.k_df: {dist: log_uniform, low: 1.0, high: 300.0}
  human.stiffness: {dist: log_uniform, low: 200, high: 5000}
derived:
  K_nu: {kind: scale, keys: [controller.control.K_nu], factor: {dist: log_uniform, low: 0.25, high: 4.0}}
bounds: acceptance
safety: true
# the paper's gains (Sec. V) and the project's K_nu, drawn on the scatter plots and the maps
marks:
  controller.control.k_f: 5.3
  controller.control.k_df: 18.5
  K_nu.factor: 1.0
maps:
  - [controller.control.k_f, human.stiffness]
  - [controller.control.k_df, human.stiffness]
  - [controller.control.k_f, controller.control.k_df]
