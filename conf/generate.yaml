# ugm-generate: garments plus self-play data for one category, without training.
#   ugm-generate category=tops garments=200 states=20
#   ugm-generate category=tops experiment=cpu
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
  job:
    chdir: false
