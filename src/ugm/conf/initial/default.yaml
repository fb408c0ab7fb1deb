# Initial states of evaluation episodes and demos (ugm.tasks.InitialOptions).
rand_moves: 3      # RAND: random one-arm pick-and-place moves from flat (also before FLING)
drop_height: 1.5   # DROP: lifted by a random point this high (m), then dropped
fling_steps: 1     # FLING: a RAND state, then at most this many flings of the unfold oracle
