# @package _global_
# The paper's scale, for a GPU: it used 500 tops, 600 trousers and 600 dresses (CLOTH3D);
# here 500 garments of the chosen category, of which 50 are held out; 40,000 batches of 32 pairs.
profile: paper
profile_note: GPU, the paper's data and batch sizes
data:
  garments: {train: 425, val: 25, test: 50}
  selfplay: {states: 20, points: 10000, worlds: 64}
  num_workers: 6
trainer:
  max_steps: 40000
  lr_schedule: constant  # the paper's Adam at 1e-3 throughout (our default decays, conf/trainer)
