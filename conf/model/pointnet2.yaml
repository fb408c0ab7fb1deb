# PointNet++ SSG backbone (ugm.models.PointNet2). The network normalises its input itself
# (centroid at 0, farthest point at 1: ugm.models.normalize_cloud), so radii are in those units.
centres: [1024, 256, 64, 16]   # set-abstraction centres per level (<= the input points)
radii: [0.15, 0.3, 0.6, 1.2]   # ball-query radii per level, normalised units (0.1 m on a 1.2 m garment)
neighbours: 32                 # points per ball
feature_dim: 512               # unit-length per-point features
