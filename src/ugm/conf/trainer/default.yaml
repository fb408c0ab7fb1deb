# Lightning Trainer and the optimisation (ugm.learn.CorrespondenceLearner).
max_steps: 40000          # the paper's coarse stage; C2F takes the last part (conf/phase)
steps_per_epoch: 1000     # batches per epoch (pairs are drawn afresh); validation after each
val_pairs: 64             # fixed validation pairs
val_train_pairs: ${trainer.val_pairs}  # as many fixed pairs of training garments beside them (the curve's gap; 0: off)
eval_pairs: 200           # held-out test pairs for the final correspondence evaluation
eval_train_pairs: ${trainer.eval_pairs}  # the same on training garments (train_metrics.json; 0: off)
checkpoint_every_steps: 500
accelerator: auto
devices: 1
strategy: auto
precision: bf16-mixed     # on a GPU; the CPU profiles use 32
log_every_n_steps: 50
progress_every_steps: 1   # the progress bar's refresh (each reads the logged loss: a GPU sync)
profiler: null            # simple | advanced | pytorch: where a step's time goes (run dir's fit-profile.txt)
lr: 1.0e-3                # Adam's peak learning rate
lr_schedule: cosine       # cosine (down to lr_floor x lr at max_steps) | constant (the paper's,
                          # experiment=paper): cosine measured lower held-out error on both
                          # profiles (docs/benchmarks.md, issue 12)
warmup_steps: 0           # linear warm-up from lr / warmup_steps
lr_floor: 0.1             # cosine: the last step's learning rate, x lr
weight_decay: 1.0e-5
temperature: 0.1          # InfoNCE tau
