# Self-play data. Garments are split by seed: train seeds come first, then val, then test,
# so the held-out garments never change when the training set grows.
garments:
  train: 64
  val: 8
  test: 8
