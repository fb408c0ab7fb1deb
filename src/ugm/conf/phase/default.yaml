# Training phases (ugm.learn.phases), each a Lightning callback adding its loss term while it
# is active (start/stop: fractions of trainer.max_steps). An ablation drops one:
#   ugm-train '~phase.cd'    (w/o CD; likewise ~phase.co, ~phase.c2f)
# Few-shot adaptation (FA) is not here: it follows training, on a task's demonstrations
# (ugm-adapt ckpt=... task=..., conf/adapt.yaml); its ablation is the checkpoint before it.
# negatives: sampled (the paper's: pairs.negatives drawn per positive) or all (a softmax over
# every point of the other cloud farther than pairs.negative_radius from the true match; the
# GPU profiles use it: lower held-out error at the same steps, docs/benchmarks.md, issue 12)
cd:   # cross-deformation InfoNCE (eq. 1)
  weight: 1.0
  start: 0.0
  stop: 1.0
  negatives: sampled
co:   # cross-object InfoNCE on skeleton points (eq. 2)
  weight: 1.0
  start: 0.0
  stop: 1.0
  negatives: sampled
c2f:  # coarse-to-fine: the model's own mistakes as queries, distance-weighted negatives (eq. 3)
  weight: 1.0
  start: 0.8
  stop: 1.0
  alpha: 0.5            # cosine score above which a wrong point counts
  beta: 0.05            # m on the flat garment beyond which a match is wrong
  hard_negatives: 150   # negatives per query: the best-scoring wrong points
  candidates: 1024      # points per pair matched to find the mistakes
  mistakes: 128         # mistaken queries kept per pair
  random_queries: 64    # random queries added per pair
