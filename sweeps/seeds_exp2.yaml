# Experiment 2 (the paper's circle on link 7, realistic) over 100 fresh seed triples: only the
# camera's, the plant's and the human's noise seeds change. Held to every realistic bound of
# experiments/acceptance.yaml and to the safety checks. docs/sweeps.md
name: seeds_exp2
description: "Experiment 2, realistic, over 100 random seed triples (camera, plant, human)."
base: ../experiments/exp2_link7_circle.yaml
samples: 100
seed: 1
timeout: 120
sample:
  camera.seed: seed
  plant.seed: seed
  human.seed: seed
bounds: acceptance
safety: true
