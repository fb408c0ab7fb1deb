# ugm-train: the whole pipeline for one garment category.
#   ugm-train category=tops experiment=paper   # or: make train CATEGORY=tops (picks the profile)
#   ugm-train category=dress experiment=smoke
#   ugm-train category=tops '~phase.cd'         # ablation w/o CD
# Stages: garments -> self-play data (simulator) -> correspondence training -> evaluation.
# Each stage caches its output by its config, so a rerun resumes where the last one stopped.
defaults:
  - _self_
  - paths: default
  - category: tops
  - data: selfplay
  - sim: default
  - model: pointnet2
  - phase: default
  - trainer: default
  - logger: offline
  - task: none
  - experiment: null
  # after the experiment, whose phase settings (e.g. gpu_quick's negatives) would bring a
  # left-out phase back
  - ablation: full    # or wo_cd, wo_co, wo_c2f (one phase left out)

seed: 0
resume: auto        # auto: the last checkpoint of an unfinished run with this config; or a path; or null
profile: null       # set by experiment files: cpu, smoke, paper

hydra:
  run:
    dir: ${paths.output_dir}/train/${category.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${paths.output_dir}/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
