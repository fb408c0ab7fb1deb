# PointNet++ SSG segmentation backbone (ugm.models.PointNet2): raw clouds in metres go in, each
# is centred at its centroid and scaled so its farthest point is at distance 1
# (ugm.models.normalize_cloud), so the radii below are fractions of the garment's largest radius.
centres: [1024, 256, 64, 16]  # farthest-point centres per set-abstraction level
# Ball radii per level, normalised frame. The reference's 0.1/0.2/0.4/0.8 m on ~1.2 m garments
# (largest radius ~0.7 m) are 0.14/0.29/0.57/1.14 of the garment's size.
radii: [0.15, 0.3, 0.6, 1.2]
neighbours: 32  # points per ball (one value for every level, or four)
feature_dim: 512  # length of each unit-length point feature
