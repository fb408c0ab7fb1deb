# PointNet++ SSG segmentation backbone (ugm.models.PointNet2): raw clouds in metres go in.
# frame "metric": each cloud is centred at its centroid and kept in metres, and the centred
# coordinates are the input points' features, so the network sees where a point lies and how
# large the cloth is. "unit" (older checkpoints): scaled into the unit ball, offsets only.
frame: metric
centres: [1024, 256, 64, 16]  # farthest-point centres per set-abstraction level
# Ball radii per level, metres in the metric frame: the reference's 0.1/0.2/0.4/0.8 m were for
# ~1.2 m garments; ours are 0.4-0.9 m across.
radii: [0.05, 0.1, 0.2, 0.4]
neighbours: 32  # points per ball (one value for every level, or four)
feature_dim: 512  # length of each unit-length point feature
width: 1  # every MLP's width x this int: capacity (1: 1.5 M parameters, 2: 4.4 M; the head stays 512)
