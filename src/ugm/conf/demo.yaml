# ugm-demo: record a demonstration (or a few-shot set) of a task in the simulator, on training
# garments, with their ground-truth keypoints.
#   ugm-demo task=fold strategy=thirds category=tops
#   ugm-demo task=unfold category=dress shots=5
defaults:
  - paths: default
  - category: tops
  - data: selfplay
  - sim: default
  - initial: default
  - task: fold
  - experiment: null
  - _self_
strategy: null
shots: 1              # demos (<= 5), each on its own training garment
init: FLAT            # the first demo's initial state; the others use the task's kinds in turn
seed: 0
observe_points: 10000
out: null             # default: ${paths.data_dir}/demos/<task>/<category>-<resolution>-gap<m>-<shots>shot.npz
hydra:
  run:
    dir: ${paths.output_dir}/demo/${ugm_task_id:${task.name},${strategy}}/${category.name}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
