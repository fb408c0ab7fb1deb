# ugm-adapt: few-shot adaptation (FA) of a trained checkpoint to one task's demonstrated points,
# after training; the task's points on held-out garments are measured before and after.
#   ugm-adapt ckpt=outputs/train/tops/<run>/model.ckpt task=fold strategy=thirds category=tops
#   ugm-adapt ckpt=... task=unfold category=tops demo=data/demos/unfold/<file>.npz
#   ugm-adapt experiment=cpu ckpt=... task=hang category=tops     # the 2-core profile
defaults:
  - paths: default
  - category: tops
  - data: selfplay
  - sim: default
  - initial: default
  - task: fold
  - experiment: null
  - _self_
ckpt: ???             # a checkpoint written by ugm-train (not one ugm-adapt wrote)
strategy: null        # fold strategy (task=fold)
demo: null            # a demo file (ugm-demo ... shots=5); null: the default file for `shots`
shots: 5              # demo=null: demos in the default file, recorded (as ugm-demo) if missing
init: FLAT            # ugm-demo's default: the first demo's initial state when recording
observe_points: 10000 # points per observation when recording demos
seed: 0
device: auto          # cuda if there is a GPU, else cpu
fa:                   # the FA phase (ugm.learn.phases.FewShotAdaptation) and its fit
  steps: 200          # batches; the paper "slightly refines" (0.5 h on an RTX 3090)
  batch_size: 8       # demo pairs a batch, each two demos of one stage
  lr: 1.0e-4          # Adam; training's is 1e-3
  weight_decay: 0.0
  negatives: 150      # per functional point, uniform over the other demo's cloud ...
  exclusion_radius: 0.03  # ... but not within this many m of the positive
  max_demo_error: 0.05    # m: a demonstrated point this far from its true place (hidden) is left out
  points: null        # points per cloud in a pair; null: the smallest demo cloud's size
  freeze_batchnorm: true  # BatchNorm in eval mode: running statistics stay the trained ones
rehearsal:            # CD and CO on self-play training pairs beside the demo pairs, one for each,
                      # so that FA keeps the correspondence where the demos do not look (each
                      # step then costs two forward passes; docs/benchmarks.md, issue 12)
  weight: 5.0         # each term's weight beside FA's 1 (0: off, FA alone as in the paper)
  negatives: all      # as conf/phase's cd/co: sampled or all
  data: null          # self-play directory whose train split is rehearsed; null: the checkpoint's
eval_data: null       # self-play directory of the held-out garments; null: the checkpoint's
split: test
wandb_mode: offline   # the eval_adapt run for ugm-report; disabled: none
hydra:
  run:
    dir: ${paths.output_dir}/adapt/${ugm_task_id:${task.name},${strategy}}/${category.name}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
