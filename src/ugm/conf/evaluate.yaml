# ugm-evaluate: a policy on a task, over seeded episodes on held-out garments.
#   ugm-evaluate task=unfold category=tops policy=oracle init=DROP episodes=100
#   ugm-evaluate task=fold strategy=thirds policy=ours ckpt=PATH init=FLING
#   ugm-evaluate experiment=cpu sim=cpu task=hang policy=random episodes=4 worlds=2
# Rerunning the same command resumes: results go to a directory named by the settings.
defaults:
  - paths: default
  - category: tops
  - data: selfplay
  - sim: default
  - initial: default
  - logger: offline
  - task: unfold
  - experiment: null
  - _self_
policy: oracle        # ours | oracle | random
strategy: null        # fold strategy (task=fold)
init: ${task.init}    # FLAT | RAND | DROP | FLING, those the task allows
episodes: 100
worlds: 16            # episodes simulated together, one simulator world each
seed: 0
split: test           # garments evaluated on: test (results) or val (choosing settings first)
ckpt: null            # policy=ours: a checkpoint written by ugm-train
demo: null            # policy=ours: a demo file; default: ugm-demo's path for the task and `shots`
shots: 1              # policy=ours, demo=null: that many demos (<= 5; recorded as ugm-demo does if missing)
ablation_label: null  # policy=ours: which variant the results are, for ugm-report's ablation table;
                      # null: the checkpoint's ("full", "w/o CD", ... as ugm-train made it); "w/o FA":
                      # an all-phase checkpoint not adapted by ugm-adapt (not `ablation`, the name of
                      # ugm-train's config group)
mirror_ensemble: false # policy=ours: match on features of each cloud and of its mirror (ugm.models.MirrorEnsemble)
policy_device: ${sim.device}
observe_points: 10000 # points per top-down observation
gifs: 3               # rollout GIFs of the first episodes
gif_every: 2          # keep every n-th simulated frame in them
logger:
  mode: offline       # wandb mode; never needs a login (disabled: no wandb run)
hydra:
  run:
    dir: ${paths.output_dir}/evaluate/${ugm_task_id:${task.name},${strategy}}/${category.name}-${category.resolution}${ugm_source_tag:${data.garments.source},${data.garments.source_split}}/${policy}${ugm_ours_tag:${policy},${mirror_ensemble},${shots},${demo}}-${init}-${ugm_label_tag:${policy},${ckpt},${ablation_label}}-seed${seed}${ugm_split_tag:${split}}
  job:
    chdir: false
