# ugm-act: a depth camera's point cloud in, a task's actions out (the ours policy: a checkpoint
# and a demonstration), written to actions.json and actions.png in the run directory.
#   ugm-act cloud=scan.ply task=fold strategy=thirds ckpt=PATH [demo=PATH] [camera=extrinsics.json]
#   ugm-act cloud=scan.pcd task=unfold category=dress ckpt=PATH units=mm
defaults:
  - paths: default
  - category: tops
  - data: selfplay
  - sim: default
  - initial: default
  - task: fold
  - experiment: null
  - _self_
cloud: ???            # .ply, .pcd, .npz (array 'points') or .npy; any camera frame
units: auto           # of the cloud: m | mm | auto (mm when the cloud is wider than 20 units)
camera: null          # extrinsics JSON {"camera_to_world": 4x4 (z up, m), "table_height": 0};
                      # null: the table plane is found in the cloud, the camera at its origin
strategy: null        # fold strategy (task=fold)
ckpt: ???             # a checkpoint written by ugm-train (of this category)
demo: null            # a ugm-demo file; default: ugm-demo's path for the task (recorded if missing)
shots: 1              # demo=null: that many demos in the default file (<= 5)
stage: null           # one stage by name (e.g. step2); null: every stage, each on this cloud
observe_points: 10000 # points sampled from the garment for the network (as ugm-evaluate)
seed: 0
policy_device: auto   # torch device of the network: auto (a GPU if there is one), cpu, cuda
mirror_ensemble: false # match on features of the cloud and of its mirror (ugm.models.MirrorEnsemble)
out: null             # default: the run directory
plane:                # finding the table without extrinsics (ugm.act.PlaneOptions)
  threshold: 0.004    # m: a point this close to a plane lies on it
  iterations: 400     # RANSAC hypotheses per plane
  min_fraction: 0.05  # the table holds at least this fraction of the points
  max_planes: 3       # planes tried, largest first
  under_gap: 0.05     # m: a plane with many points this close below it is cloth, not the table
  under_fraction: 0.2
garment:              # segmenting the garment (ugm.act.GarmentOptions)
  min_height: 0.003   # m above the table
  max_height: 0.5     # m above the table
  cluster_gap: 0.015  # m: the largest cluster joined across gaps this small is the garment
  min_points: 200
  min_extent: 0.1     # m
  edge_margin: 0.01   # m: garment points this close to the edge of the view: cut off
  edge_fraction: 0.002
hydra:
  run:
    dir: ${paths.output_dir}/act/${ugm_task_id:${task.name},${strategy}}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
