#!/usr/bin/env bash
# GPU job for issue 12: experiment=gpu_quick end to end, then variants on the same data.
# On the device machine, after the wheel parts are assembled into /tmp/site (DEVELOPERS.md):
#   bash tools/gpu_corr_job.sh full paper          # one after another (~7 min each, H100)
#     # full: gpu_quick as it is (170 tiny tops x 3 moves, all negatives, cosine rate);
#     # paper: the same data with the paper's loss and constant rate
#   PARALLEL=1 STEPS=800 TRAIN_EVAL=0 bash tools/gpu_corr_job.sh full wo_cd wo_co wo_c2f
#     # the first makes the self-play data, then the others train at once on the one GPU
#     # (here the ablation table)
#   EXTRA="data.garments.train=500 data.selfplay.worlds=516" bash tools/gpu_corr_job.sh full
#     # EXTRA: overrides for every job (here 500 training tops in one simulator)
#   STEPS=N: N training steps, validated every N / 4 (four points on the learning curve)
#   EXTRA="data.garments.train=500 data.selfplay.states=5 data.selfplay.worlds=516" \
#     bash tools/gpu_corr_job.sh generate    # one call, then at once
#   STEPS=1600 EXTRA="<the same>" bash tools/gpu_corr_job.sh full     # the next: trains on it
#   the large data set is underfit at 1,600 steps (docs/benchmarks.md, twenty-ninth session):
#   LIMIT=560 STEPS=6000 TRAIN_EVAL=0 EXTRA="<its data> trainer.checkpoint_every_steps=200" \
#     bash tools/gpu_corr_job.sh full     # in each of several calls; then the same with "wide"
#   LIMIT=S: a job stops after S seconds (0: never), so that the call returns; the next call
#     with the same arguments on the warm machine resumes it (generation from its shards,
#     training from its last checkpoint, every trainer.checkpoint_every_steps), e.g. 6,000 steps
#     over three calls: LIMIT=560 STEPS=6000 EXTRA="<the data's> trainer.checkpoint_every_steps=200" \
#     bash tools/gpu_corr_job.sh full    # the same command in each call
#   TRAIN_EVAL=0 ...  # skips the measurement on training garments
#   KEEP_CKPT=1 ...   # brings each trained checkpoint back under $OUT in 15 MiB parts
#     # (<job>_ckpt.aa, .ab; cat them together): model.ckpt, or checkpoints/last.ckpt of a run
#     # that LIMIT cut, which every measurement then uses too
#   RESUME=<ckpt> ... # each job continues that checkpoint's run (its weights, optimiser, step
#     # and learning curve) on this call's data, up to STEPS: one training spread over leases,
#     # each lease adding fresh self-play states (DEVELOPERS.md); the checkpoint is measured
#     # on the same held-out pairs ("before" in <job>.txt), so each lease's gain is paired
#     # (the same pairs where trainer.eval_pairs is ugm-eval-corr's 200, as gpu_quick's)
#   pts5k_nomirror: pts5k without data.pairs.mirror_augment (on by default since 2026-12-24)
#   NEWSTATES=1 ...   # also measures each checkpoint on new moves (self-play seed 1) of the first
#     # 64 training garments: seen garments in unseen states
#   YAW=1 ...         # and its error with the test pairs' second cloud turned (tools/yaw_probe.py)
#   ENSEMBLE=1 ...    # and each checkpoint (RESUME's too) with the test-time mirror ensemble
#     # (ugm-eval-corr mirror_ensemble=true) on the same test pairs: "<label>+mirror" rows
#   TESTDATA=1 ...    # brings the held-out test split back under $OUT in 15 MiB parts
#     # (testdata.aa, ...; cat them together | tar xz), so the CPU can measure on it afterwards
#   TRAINDATA=N ...   # and the first N training garments' shards (traindata.aa, ...; the same),
#     # e.g. for ugm-adapt rehearsal.data= on the CPU (30 tops x 7 states: 51 MB, 4 parts)
#   EXTRA="trainer.profiler=simple" ...  # where a step's time goes, as <job>_profile.txt
#   IMPORTED=.gpu_inputs/imported bash tools/gpu_corr_job.sh dense
#     # also measures every checkpoint on the imported garments in that directory (ugm-import
#     # --out DIR; their self-play shards are made once, on the GPU)
# $OUT gets each run's log and metrics (held-out test pairs, and the same on training garments,
# so the generalisation gap shows), the first run's pictures, and table.txt the summary.
set -uo pipefail
source tools/gpu_env.sh  # PYTHONPATH, and the kernels compiled ahead of time if carried
export WANDB_MODE=disabled WANDB_SILENT=true
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee $OUT/table.txt
R=${R:-/tmp/r}
STEPS=${STEPS:-}
# gpu_quick's own loss since 2026-12-23 (all negatives, 128 positives, cosine rate): "dense"
# names it explicitly, "paper" is the paper's (150 sampled negatives, 20 positives, constant)
DENSE="phase.cd.negatives=all phase.co.negatives=all data.pairs.positives=128"
PAPER="phase.cd.negatives=sampled phase.co.negatives=sampled data.pairs.positives=20 trainer.lr_schedule=constant"

overrides() {  # job name -> its overrides
  case $1 in
    full) echo "" ;;
    paper) echo "$PAPER" ;;
    dense) echo "$DENSE" ;;
    dense_constant) echo "$DENSE trainer.lr_schedule=constant" ;;
    dense_yaw) echo "$DENSE data.pairs.yaw_augment=180" ;;
    dense_scale) echo "$DENSE data.pairs.scale_augment=0.5" ;;
    scale) echo "data.pairs.scale_augment=0.5" ;;
    scale_stretch) echo "data.pairs.scale_augment=0.5 data.pairs.stretch_augment=0.25" ;;
    stretch) echo "data.pairs.stretch_augment=0.25" ;;
    template_co) echo "data.pairs.object_positives=dense" ;;  # CO on every template place
    template_co_scale) echo "data.pairs.object_positives=dense data.pairs.scale_augment=0.5" ;;
    wide) echo "model.width=2" ;;  # every MLP twice as wide (4.4 M parameters against 1.5 M)
    bar10) echo "trainer.progress_every_steps=10" ;;  # the bar's per-step GPU sync, 1 in 10
    pts5k) echo "data.pairs.train_points=5000 trainer.progress_every_steps=10" ;;  # the authors' 5,000 training points
    pts5k_nomirror) echo "$(overrides pts5k) data.pairs.mirror_augment=false" ;;  # no pair mirrored (the default before 2026-12-24)
    dense_yaw30) echo "$DENSE data.pairs.yaw_augment=30" ;;
    dense_deform) echo "$DENSE data.pairs.object_fraction=0.25" ;;
    dense_wd) echo "$DENSE trainer.weight_decay=1e-3" ;;
    dense_wo_cd) echo "~phase.cd phase.co.negatives=all data.pairs.positives=128" ;;
    dense_wo_co) echo "~phase.co phase.cd.negatives=all data.pairs.positives=128" ;;
    dense_wo_c2f) echo "~phase.c2f $DENSE" ;;
    wo_cd) echo "~phase.cd" ;;
    wo_co) echo "~phase.co" ;;
    wo_c2f) echo "~phase.c2f" ;;
    paper_scale) echo "$PAPER data.pairs.scale_augment=0.5" ;;
    *) echo "unknown job $1" >&2; return 1 ;;
  esac
}

summary() {  # metrics.json, label -> one line per method
  python3 - "$1" "$2" <<'PY'
import json, sys
path, label = sys.argv[1:]
try:
    m = json.load(open(path))
except Exception as e:
    print(f"  {label}: no metrics ({e})"); sys.exit()
nan = float("nan")
for meth in ("ours", "geometric", "nearest", "untrained"):
    print(f"  {label} {meth} " + " ".join(
        f"{k}={m.get(f'{meth}/{k}/mean_error_cm', nan):.2f}/{m.get(f'{meth}/{k}/median_error_cm', nan):.2f}cm"
        f"@5={100*m.get(f'{meth}/{k}/acc_5cm', nan):.0f}%"
        + (f"x{m[f'{meth}/{k}/vs_geometric']:.2f}[{m[f'{meth}/{k}/vs_geometric_low']:.2f},"
           f"{m[f'{meth}/{k}/vs_geometric_high']:.2f}]" if f"{meth}/{k}/vs_geometric" in m else "")
        for k in ("deform", "deform_from_flat", "deform_moved", "object", "object_dense")))
PY
}

train() {  # name
  local name=$1 run=$R/outputs/$1 t0=$(date +%s)
  timeout ${LIMIT:-0} python3 -m ugm.train category=tops experiment=${EXPERIMENT:-gpu_quick} logger.wandb.mode=disabled \
    paths.root_dir=$R hydra.run.dir=$run ${STEPS:+trainer.max_steps=$STEPS trainer.steps_per_epoch=$((STEPS / 4))} \
    ${RESUME:+resume=$RESUME} ${EXTRA:-} $(overrides $name) > $OUT/$name.log 2>&1
  local rc=$? t1=$(date +%s) data=$(data_dir $name)
  cp $run/metrics.json $OUT/${name}_metrics.json 2>/dev/null
  cp $run/fit-profile.txt $OUT/${name}_profile.txt 2>/dev/null  # with EXTRA=trainer.profiler=simple
  [ -e $OUT/learning_curve.png ] || cp $run/learning_curve.png $run/correspondence.png $OUT/ 2>/dev/null
  # the finished model, or the last periodic checkpoint of a run that LIMIT cut
  local ckpt=$run/model.ckpt
  [ -e $ckpt ] || ckpt=$run/checkpoints/last.ckpt
  [ -e $ckpt ] || ckpt=
  if [ -n "$ckpt" ] && [ ! -e $run/metrics.json ]; then  # cut: measure it as a finished run is
    measure $data $ckpt test $run/on_test > $OUT/${name}_test.log 2>&1 && cp $run/on_test/metrics.json $OUT/${name}_metrics.json
  fi
  # KEEP_CKPT=1: the checkpoint comes back too, in parts under $OUT's 16 MiB a file
  [ -n "$ckpt" ] && [ "${KEEP_CKPT:-0}" = 1 ] && split -b 15M $ckpt $OUT/${name}_ckpt.
  # the same measurement on training garments: how much of the error is generalisation
  [ -n "$ckpt" ] && [ "${TRAIN_EVAL:-1}" = 1 ] && measure $data $ckpt train $run/on_train > $OUT/${name}_train.log 2>&1
  # RESUME's checkpoint on the same held-out pairs, before this call's training: the pair
  [ -n "${RESUME:-}" ] && [ ! -e $R/outputs/before/metrics.json ] && \
    measure $data $RESUME test $R/outputs/before > $OUT/before.log 2>&1
  if [ -n "${IMPORTED:-}" ] && [ -n "$ckpt" ]; then
    imported $name $ckpt
  fi
  [ "${NEWSTATES:-0}" = 1 ] && [ -n "$ckpt" ] && newstates $name $ckpt
  if [ "${ENSEMBLE:-0}" = 1 ] && [ -n "$ckpt" ]; then
    measure $data $ckpt test $run/on_test_mirror mirror_ensemble=true > $OUT/${name}_mirror.log 2>&1
    [ -n "${RESUME:-}" ] && [ ! -e $R/outputs/before_mirror/metrics.json ] && \
      measure $data $RESUME test $R/outputs/before_mirror mirror_ensemble=true > $OUT/before_mirror.log 2>&1
  fi
  [ "${TESTDATA:-0}" = 1 ] && [ ! -e $OUT/testdata.aa ] && \
    tar czf - -C $(dirname $data) $(basename $data)/test | split -b 15M - $OUT/testdata.
  if [ "${TRAINDATA:-0}" -gt 0 ] && [ ! -e $OUT/traindata.aa ]; then
    set_name=$(basename $data)
    ls $data/train | head -n $TRAINDATA | sed "s|^|$set_name/train/|" \
      | tar czf - -C $(dirname $data) -T - | split -b 15M - $OUT/traindata.
  fi
  [ "${YAW:-0}" = 1 ] && [ -n "$ckpt" ] && python3 tools/yaw_probe.py $ckpt \
    $data test 96 0 15 30 45 90 180 > $OUT/${name}_yaw.txt 2>&1
  { echo "$name: rc=$rc $((t1-t0)) s $(grep -oE '[0-9.]+it/s' $OUT/$name.log | tail -1)" \
      "$(grep -oE 'self-play: 100%[^]]*]' $OUT/$name.log | tail -1)"
    summary $OUT/${name}_metrics.json test
    [ -n "${RESUME:-}" ] && summary $R/outputs/before/metrics.json before
    [ "${ENSEMBLE:-0}" = 1 ] && summary $run/on_test_mirror/metrics.json test+mirror
    [ "${ENSEMBLE:-0}" = 1 ] && [ -n "${RESUME:-}" ] && summary $R/outputs/before_mirror/metrics.json before+mirror
    summary $run/on_train/metrics.json train
    [ -n "${IMPORTED:-}" ] && summary $run/on_imported/metrics.json imported
    [ "${NEWSTATES:-0}" = 1 ] && summary $run/on_newstates/metrics.json newstates
    [ "${YAW:-0}" = 1 ] && tail -n 8 $OUT/${name}_yaw.txt; } > $OUT/$name.txt
}

data_dir() {  # job name -> the self-play data set it trained on (its log names it)
  grep -oE 'self-play data: [^ ]+' $OUT/$1.log | tail -1 | cut -d' ' -f3
}

measure() {  # self-play dir, ckpt, split, run dir[, overrides]: ugm-eval-corr's numbers on that data
  python3 -m ugm.learn.evaluate ckpt=$2 split=$3 device=${EVAL_DEVICE:-cuda} wandb_mode=disabled \
    selfplay_dir=$1 paths.root_dir=$R hydra.run.dir=$4 "${@:5}"
}

generate() {  # the self-play data alone (job "generate"), so that a data set too large for one
  # call is made in one call and trained on in the next, on the same warm machine (the data
  # stay under $R; generation resumes where a call that ran out of time stopped)
  local t0=$(date +%s)
  timeout ${LIMIT:-0} python3 -m ugm.data.generate category=tops experiment=${EXPERIMENT:-gpu_quick} \
    paths.root_dir=$R hydra.run.dir=$R/outputs/generate ${EXTRA:-} > $OUT/generate.log 2>&1
  echo "generate: rc=$? $(($(date +%s) - t0)) s $(grep -oE 'self-play: 100%[^]]*]' $OUT/generate.log | tail -1)" \
    > $OUT/generate.txt
}

newstates() {  # name, ckpt: the checkpoint on new moves (another self-play seed) of the first 64
  # training garments, made once: how much of its error is new deformations, not new garments
  local run=$R/outputs/$1 sp=$R/newstates
  if [ ! -d $sp/done ]; then
    python3 -m ugm.data.generate category=tops experiment=${EXPERIMENT:-gpu_quick} \
      data.garments.train=64 data.garments.val=0 data.garments.test=0 data.selfplay.states=3 \
      data.selfplay.seed=1 data.selfplay.worlds=64 paths.root_dir=$sp hydra.run.dir=$sp/run \
      > $OUT/newstates_selfplay.log 2>&1 && mkdir -p $sp/done
  fi
  measure $(dirname $(ls -d $sp/data/selfplay/*/train | head -1)) $2 train $run/on_newstates \
    > $OUT/${1}_newstates.log 2>&1
}

imported() {  # name, ckpt: the checkpoint on the imported garments' self-play shards
  local run=$R/outputs/$1 sp=$R/imported
  if [ ! -d $sp/done ]; then
    python3 -m ugm.data.generate category=tops experiment=${EXPERIMENT:-gpu_quick} \
      data.garments.train=0 data.garments.val=0 data.garments.source=$PWD/$IMPORTED \
      paths.root_dir=$sp hydra.run.dir=$sp/run > $OUT/imported_selfplay.log 2>&1 && mkdir -p $sp/done
  fi
  measure $(dirname $(ls -d $sp/data/selfplay/*/test | head -1)) $2 test $run/on_imported \
    > $OUT/${1}_imported.log 2>&1
}

if [ "${PARALLEL:-0}" = 1 ] && [ $# -gt 1 ]; then
  train $1 & first=$!
  until grep -q "self-play data:" $OUT/$1.log 2>/dev/null || ! kill -0 $first 2>/dev/null; do sleep 5; done
  for job in "${@:2}"; do train $job & done
  wait
else
  for job in "$@"; do if [ $job = generate ]; then generate; else train $job; fi; done
fi
for job in "$@"; do cat $OUT/$job.txt >> $OUT/table.txt; done
cat $OUT/table.txt
