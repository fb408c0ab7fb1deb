# ugm-generate: garments plus self-play data for one category, without training.
#   ugm-generate category=tops garments=200 states=20
#   ugm-generate category=tops experiment=cpu
# Many processes or machines: one Hydra multirun job per part, on disjoint garments of one data set
#   ugm-generate -m hydra/launcher=joblib hydra.launcher.n_jobs=4 data.selfplay.parts=4 'data.selfplay.part=range(4)'
#   ugm-generate -m hydra/launcher=submitit_slurm data.selfplay.parts=16 'data.selfplay.part=range(16)'  # pip install 'ugm[slurm]'
defaults:
  - _self_
  - paths: default
  - category: tops
  - data: selfplay
  - sim: default
  - experiment: null

garments: ${data.garments.train}   # train garments (val and test from data.garments)
states: ${data.selfplay.states}    # self-play moves per garment

hydra:
  run:
    dir: ${paths.output_dir}/generate/${category.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${paths.output_dir}/multirun/generate/${category.name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: part${data.selfplay.part}
  job:
    chdir: false
