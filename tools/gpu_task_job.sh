#!/usr/bin/env bash
# GPU job for issue 11: ugm-evaluate at the default (GPU) profile, default-resolution garments.
# On the device machine, after the wheel parts are assembled into /tmp/site (DEVELOPERS.md):
#   bash tools/gpu_task_job.sh                                  # oracle unfold from RAND, 16 tops
#   LIMIT=500 ARGS="task=hang init=RAND episodes=8 worlds=8" bash tools/gpu_task_job.sh
# Episodes are written as each batch of worlds ends, so a run cut off by LIMIT (seconds) keeps
# the batches it finished. $OUT gets the run's episodes.jsonl, summary.json, its log and the
# first rollout GIFs, and table.txt the summary.
set -uo pipefail
source tools/gpu_env.sh  # PYTHONPATH, and the kernels compiled ahead of time if carried
export WANDB_MODE=disabled WANDB_SILENT=true
# the ugm.tasks entry points (the built-in tasks register through them)
python3 -m pip install -q --no-deps --no-build-isolation --no-index --target /tmp/site_ugm . \
  && export PYTHONPATH=$PYTHONPATH:/tmp/site_ugm
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee $OUT/table.txt
ROOT=${ROOT:-/tmp/ugm_eval}
ARGS=${ARGS:-task=unfold init=RAND policy=oracle episodes=16 worlds=8}
timeout ${LIMIT:-540} python3 -c "from ugm.tasks.cli import evaluate_main; evaluate_main()" \
  paths.root_dir=$ROOT logger.mode=disabled gifs=${GIFS:-1} gif_every=${GIF_EVERY:-6} $ARGS > $OUT/evaluate.log 2>&1
echo "ugm-evaluate $ARGS: rc=$?" >> $OUT/table.txt
run=$(dirname "$(find $ROOT -name episodes.jsonl | head -n 1)")
if [ -n "$run" ] && [ "$run" != . ]; then
  cp $run/episodes.jsonl $OUT/ 2>/dev/null; cp $run/summary.json $OUT/ 2>/dev/null
  for gif in $(ls $run/rollouts/*.gif 2>/dev/null | head -n 2); do cp $gif $OUT/; done
  python3 - $run/episodes.jsonl >> $OUT/table.txt <<'PY'
import json, sys
rows = [json.loads(line) for line in open(sys.argv[1]) if line.strip()]
ok = sum(bool(r.get("success")) for r in rows)
print(f"{ok} / {len(rows)} episodes succeeded")
for r in rows:
    print({k: v for k, v in r.items() if not isinstance(v, (list, dict))})
PY
fi
tail -n 25 $OUT/evaluate.log >> $OUT/table.txt
cat $OUT/table.txt
