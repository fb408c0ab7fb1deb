# @package _global_
# A run for tests and a first look: a handful of tiny garments, about a minute end to end.
category:
  resolution: tiny
data:
  garments:
    train: 4
    val: 2
    test: 2
