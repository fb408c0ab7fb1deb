# @package _global_
# One GPU, about 7 minutes end to end: 170 tiny training tops x 3 moves made with the light
# (CPU-profile) physics in one simulator of 186 worlds (75 s of self-play on an H100 with the
# kernels compiled ahead of time), then 1,500 steps of the paper's batch (32 pairs x 10,000
# points). 170 x 3 is the data that measured best for its self-play minutes (against 40 x 3,
# 156 x 1 and 500 x 1; docs/benchmarks.md, issue 12). On 2 CPU cores the same data takes hours
# (ugm-generate experiment=gpu_quick sim.device=cpu data.selfplay.worlds=1
# data.selfplay.workers=2), so a short GPU lease can also be spent on training alone.
defaults:
  - override /sim: cpu
profile: gpu_quick
profile_note: one GPU, ~7 minutes; 170 tiny training tops x 3 moves, 1,500 steps
category:
  resolution: tiny
sim:
  device: auto
data:
  # val 8 tops, not 4: on 4 the validation curve and the 8 test tops disagreed on whether the
  # network beats geometry (H100, 2026-12-23)
  garments: {train: 170, val: 8, test: 8}
  selfplay: {states: 3, points: 10000, worlds: 186, workers: 1}
  num_workers: 12
  # no scale_augment (the CPU profile's +-50%): on a GPU it was worse on every held-out kind
  # (H100, 2026-12-23, docs/benchmarks.md, issue 12)
  pairs: {positives: 128}
# All negatives (a softmax over every far point of the other cloud) and 128 positives a pair:
# level with the paper's 150 sampled negatives on deformation pairs and 1-2 cm lower across
# garments at the same steps (docs/benchmarks.md, issue 12). With the default cosine rate
# (conf/trainer) the held-out deformation error was 0.70 of geometric's at 1,600 steps against
# 0.76 at the paper's constant rate, on the same test pairs (H100, 2026-12-23).
phase:
  cd: {negatives: all}
  co: {negatives: all}
trainer:
  max_steps: 1500
  steps_per_epoch: 500
  val_pairs: 128
  eval_pairs: 200
  checkpoint_every_steps: 500
  log_every_n_steps: 25
