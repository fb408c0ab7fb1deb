# A simulator for 2 CPU cores with tiny garments: 30 frames/s of 10 substeps, fewer iterations.
# (Newton VBD truncates each particle's step to a fraction of its distance to the nearest cloth
# it could touch, so a garment whose layers touch needs short substeps to move at real speeds:
# with 120 substeps/s a released hanging top barely falls, with 300/s it falls freely.)
defaults:
  - default
  - _self_
device: cpu
fps: 30
substeps: 10
iterations: 4
settle_frames: 20
gripper:
  speed: 1.2
  fling_speed: 1.0   # a 1.6 m/s swing at 300 substeps/s leaves a flung top folded over itself
  fling_centre: false  # a tiny top stays in view flung in place, and unfolds as often (benchmarks)
