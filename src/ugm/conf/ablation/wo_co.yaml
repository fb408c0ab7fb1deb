# @package _global_
# Ablation w/o CO: the phase, its loss term and (for CD and CO) its pairs left out.
phase:
  co: null
