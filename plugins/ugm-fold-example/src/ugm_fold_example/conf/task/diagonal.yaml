# fold.diagonal (this plugin): ugm-evaluate task=diagonal category=tops policy=oracle
# A config of the plugin's own, found through the entry-point group ugm.conf: it names the
# registered task directly (no strategy=) and sets its own success bars.
name: fold.diagonal
init: FLAT            # or FLING
params:
  keypoint_bar: 0.08  # m: the corner must end this close to the shoulder
  iou_bar: 0.7        # footprint IoU with the target fold (ground-truth keypoints, flat start)
