# @package _global_
# The CPU profile: the whole run in <= 20 minutes on 2 cores.
category:
  resolution: tiny
data:
  garments:
    train: 24
    val: 4
    test: 4
