# @package _global_
# Ablation w/o CD: the phase, its loss term and (for CD and CO) its pairs left out.
phase:
  cd: null
