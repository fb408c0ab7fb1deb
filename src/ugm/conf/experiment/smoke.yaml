# @package _global_
# A run for tests and a first look: a handful of tiny garments, one move each, a few steps.
defaults:
  - override /sim: cpu
profile: smoke
profile_note: tiny garments, a few training steps; checks the pipeline, learns little
category:
  resolution: tiny
sim:
  settle_frames: 8
data:
  garments: {train: 3, val: 1, test: 2}
  selfplay: {states: 1, held_out_states: 2, points: 1200, worlds: 1, workers: 2}
  pairs: {points: 1024, positives: 8, negatives: 32}
  batch_size: 2
  num_workers: 0
model:
  centres: [256, 64, 16, 4]
  neighbours: [32, 32, 16, 4]
trainer:
  max_steps: 12
  steps_per_epoch: 6
  val_pairs: 4
  eval_pairs: 8
  checkpoint_every_steps: 6
  accelerator: cpu
  precision: "32"
  log_every_n_steps: 2
