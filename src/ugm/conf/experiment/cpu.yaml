# @package _global_
# The CPU profile: the whole run on 2 cores in <= 20 minutes (tiny garments, a short run).
defaults:
  - override /sim: cpu
profile: cpu
profile_note: 2 CPU cores, tiny garments, <= 20 minutes; use experiment=paper on a GPU
category:
  resolution: tiny
task:
  rack: {rod_radius: 0.04}  # tiny garments' 5 cm edges slip through the 2 cm rod (ugm.sim.RackConfig)
data:
  # 24 training tops x 1 move rather than 8 x 3 (the same simulation): more garments carry to
  # new ones; held-out error 16.4 -> 12.8 cm on deformation pairs, 27.2 -> 21.8 cm across
  # garments, below geometric on both (docs/benchmarks.md, issue 12). The held-out tops keep
  # 3 moves, so their deformation pairs join two moved states.
  garments: {train: 24, val: 2, test: 3}
  selfplay: {states: 1, held_out_states: 3, points: 3000, worlds: 1, workers: 2}
  # scale_augment: measured on this profile (docs/benchmarks.md, issue 12): held-out error
  # 22.8 -> 19.4 cm on deformation pairs and 37.3 -> 27.7 cm across garments, 2 seeds
  pairs: {points: 2048, scale_augment: 0.5}
  batch_size: 4
  num_workers: 0
trainer:
  max_steps: 200
  steps_per_epoch: 100
  val_pairs: 16
  eval_pairs: 48
  checkpoint_every_steps: 50
  accelerator: cpu
  precision: "32"
  log_every_n_steps: 10
