# Garment category: procedural garments of ugm.garments (make_garment("tops", ...)).
name: tops
resolution: default   # "default" (~3,000 vertices), "tiny" (<= 500, tests) or an edge length, m
layer_gap: 0.008      # m between front and back layer in the flat state
