# @package _global_
# Ablation w/o C2F: the phase, its loss term and (for CD and CO) its pairs left out.
phase:
  c2f: null
