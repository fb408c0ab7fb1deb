# Self-play data. Garments are split by seed, each split from its own range (train from 0, val
# from 1,000,000, test from 2,000,000), so the held-out garments never change when the
# training set grows.
garments:
  train: 64
  val: 8
  test: 8
  source: null          # a directory of garment files (ugm-import --out DIR/) that replaces
  source_split: test    #   this split, e.g. train on procedural garments, test on imported ones
# How the simulator deforms each garment from flat (ugm.data.SelfPlayConfig); each state after
# a move is one sample, the flat state is sample 0.
selfplay:
  states: 20            # moves per garment (the paper: ~20 single-arm pick-and-place moves)
  held_out_states: null # moves per val / test garment (null: states)
  points: 10000         # observed points per state (top-down partial cloud)
  drop_probability: 0.1 # a move is a drop instead of a pick-and-place
  drop_height: [0.3, 0.6]  # m
  worlds: 64            # garments simulated at once (one Newton world each)
  workers: 1            # processes; on the CPU one per core (Warp runs one thread each)
  recycle: true         # a world starts its next move once its own settled (false: lockstep)
  seed: 0
  part: 0               # with parts > 1: this run makes garments part, part + parts, ... only
  parts: 1              #   (ugm-generate -m data.selfplay.part=0,1,2,3 data.selfplay.parts=4)
# Training pairs (ugm.data.PairConfig).
pairs:
  points: 10000         # points per cloud fed to the network (subsampled from the stored ones)
  train_points: null    # the training pairs' clouds alone (null: points; the authors' code: 5,000)
  positives: 20         # correspondences per pair
  negatives: 150        # negatives per positive, uniform over the other cloud's far points
  negative_radius: 0.03 # m, on the flat garment: no negative lies this close to its positive
  yaw_augment: 0.0      # degrees: training clouds turned about the vertical by up to +-this
  scale_augment: 0.0    # training clouds scaled about their centroid by 1 +- up to this
  stretch_augment: 0.0  # and along each horizontal axis by its own 1 +- up to this
  mirror_augment: true  # training pairs mirrored left to right (both clouds), half of them
  object_fraction: 0.5  # cross-object pairs among all pairs (the rest cross-deformation)
  object_positives: skeleton  # cross-object positives in training: skeleton (the paper's) or
                              # dense (every point whose template place the other cloud shows)
  match_tolerance: 0.005  # m, on the flat garment: a point's true match lies this close
batch_size: 32          # pairs per batch
num_workers: 2          # DataLoader worker processes
