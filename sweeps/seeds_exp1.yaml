# Experiment 1 (the paper's line on link 6, realistic) over 100 fresh seed triples: only the
# camera's, the plant's and the human's noise seeds change. Held to every realistic bound of
# experiments/acceptance.yaml and to the safety checks. docs/sweeps.md
name: seeds_exp1
description: "Experiment 1, realistic, over 100 random seed triples (camera, plant, human)."
base: ../experiments/exp1_link6_line.yaml
samples: 100
seed: 1
timeout: 120
sample:
  camera.seed: seed
  plant.seed: seed
  human.seed: seed
bounds: acceptance
safety: true
