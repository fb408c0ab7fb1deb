# Initial states of evaluation episodes and demos (ugm.tasks.InitialOptions).
rand_moves: 3      # RAND: random one-arm pick-and-place moves from flat (also before FLING)
drop_height: 1.5   # DROP: lifted by a random point this high (m), then dropped
fling_steps: 1     # FLING: a RAND state, then at most this many flings of the unfold oracle
flat_yaw_deg: 10.0 # FLAT: the flat garment turned about the vertical by up to +-this (degrees)
flat_shift: 0.05   #   and shifted by up to this (m), drawn from the episode's seed
