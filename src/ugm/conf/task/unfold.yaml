# unfold: fling with two arms (best of 4 candidate grasp pairs), at most 3 flings.
name: unfold
init: DROP            # or RAND
params:
  max_flings: 3
  stop_coverage: 0.8      # stop flinging once normalised coverage exceeds this
  success_coverage: 0.85  # success: final normalised coverage above this
  rest_time: 0.0          # s: 0 judges when the last settling ends; > 0 waits on until at rest
  # grasp pairs flung first when scores tie (the oracle's do), in order; another category's
  # names are skipped; []: the widest tied pair. Why these: docs/benchmarks.md
  prefer: [bottom_corners, sleeve_middles, waist_corners]
