# @package _global_
# One GPU, a few minutes of training: the paper's batch (32 pairs x 10,000 points) on a small
# data set of tiny tops made with the light (CPU-profile) physics. Its 52 garments x 3 moves take
# under an hour on 2 CPU cores, one garment per process (ugm-generate experiment=gpu_quick
# sim.device=cpu data.selfplay.worlds=1 data.selfplay.workers=2), so the data can be made there
# and a short GPU lease spent on training alone; on a GPU it is made in parallel worlds.
defaults:
  - override /sim: cpu
profile: gpu_quick
profile_note: one GPU, a few minutes of training on 40 tiny training tops (3 moves each)
category:
  resolution: tiny
sim:
  device: auto
data:
  garments: {train: 40, val: 4, test: 8}
  selfplay: {states: 3, points: 10000, worlds: 52, workers: 1}
  num_workers: 12
trainer:
  max_steps: 1500
  steps_per_epoch: 500
  val_pairs: 64
  eval_pairs: 200
  checkpoint_every_steps: 500
  log_every_n_steps: 25
