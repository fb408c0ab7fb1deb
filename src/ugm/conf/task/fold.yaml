# fold: a fold strategy (installed as fold.<strategy>; `ugm-tasks` lists them). Set strategy=NAME.
name: fold
init: FLAT            # or FLING
params:
  keypoint_bar: 0.1   # m: each point pair the fold brings together must end this close
  iou_bar: 0.7        # footprint IoU with the target fold (ground-truth keypoints, flat start)
  rest_time: 0.0      # s: 0 judges when the last settling ends; > 0 waits on until at rest
