# ugm-eval-corr: correspondence quality of a checkpoint on held-out garments.
#   ugm-eval-corr ckpt=outputs/train/tops/<run>/model.ckpt
defaults:
  - paths: default
  - _self_
ckpt: ???
selfplay_dir: null  # self-play directory (e.g. of imported garments); null = the checkpoint's own
split: test
pairs: 200          # fixed random pairs (half cross-deformation, half cross-object)
seed: 0
mirror_ensemble: false  # ours matched on features of each cloud and of its mirror (ugm.models.MirrorEnsemble)
device: cpu
wandb_mode: offline
hydra:
  run:
    dir: ${paths.output_dir}/eval_corr/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
