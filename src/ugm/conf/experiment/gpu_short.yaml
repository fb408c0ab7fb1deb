# @package _global_
# One GPU, about 20 minutes end to end: tiny garments simulated 80 at a time with the light
# (CPU-profile) physics, six moves each, then a few thousand steps of the paper's batch.
defaults:
  - override /sim: cpu
profile: gpu_short
profile_note: one GPU, ~20 minutes; tiny garments, light physics, 3,000 steps
category:
  resolution: tiny
sim:
  device: auto
data:
  garments: {train: 192, val: 16, test: 32}
  selfplay: {states: 6, points: 10000, worlds: 80, workers: 1}
  num_workers: 12
  pairs: {positives: 128}
# All negatives and 128 positives a pair, as experiment=gpu_quick (the loss measured there).
phase:
  cd: {negatives: all}
  co: {negatives: all}
trainer:
  max_steps: 3000
  steps_per_epoch: 500
  val_pairs: 64
  eval_pairs: 200
  checkpoint_every_steps: 500
  log_every_n_steps: 25
