#!/usr/bin/env bash
# GPU job for issue 12: experiment=gpu_quick end to end, then variants on the same data.
# On the device machine, after the wheel parts are assembled into /tmp/site (DEVELOPERS.md):
#   bash tools/gpu_corr_job.sh full dense wo_cd    # each job ~6 min on an H200; $OUT gets logs,
#   metrics and the pictures, and table.txt the summary.
set -uo pipefail
export PYTHONPATH=/tmp/site:$PWD/src PYTHONUNBUFFERED=1 WANDB_MODE=disabled WANDB_SILENT=true
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee $OUT/table.txt
R=/tmp/r
train() {  # name, overrides...
  local name=$1; shift
  local t0=$(date +%s)
  python3 -m ugm.train category=tops experiment=gpu_quick logger.wandb.mode=disabled paths.root_dir=$R "$@" > $OUT/$name.log 2>&1
  local rc=$? t1=$(date +%s)
  local run=$(ls -td $R/outputs/train/tops/*/ | head -1)
  cp $run/metrics.json $OUT/${name}_metrics.json 2>/dev/null
  [ "$name" = full -o "$name" = dense ] && cp $run/learning_curve.png $run/correspondence.png $OUT/ 2>/dev/null
  python3 - "$OUT/${name}_metrics.json" "$name" "$((t1-t0))" "$rc" >> $OUT/table.txt <<'PY'
import json, sys
path, name, secs, rc = sys.argv[1:]
try:
    m = json.load(open(path))
except Exception as e:
    print(f"{name}: rc={rc} {secs}s no metrics ({e})"); sys.exit()
print(f"{name}: rc={rc} {secs} s")
for meth in ("ours", "geometric", "nearest", "untrained"):
    print("  " + meth + " " + " ".join(
        f"{k}={m.get(f'{meth}/{k}/mean_error_cm', float('nan')):.2f}/{m.get(f'{meth}/{k}/median_error_cm', float('nan')):.2f}cm"
        f"@5={100*m.get(f'{meth}/{k}/acc_5cm', float('nan')):.0f}%"
        for k in ("deform", "object", "object_dense")))
PY
}
for job in "$@"; do
  case $job in
    full) train full ;;
    dense) train dense +phase.cd.negatives=all +phase.co.negatives=all data.pairs.positives=128 ;;
    dense_wo_cd) train dense_wo_cd '~phase.cd' +phase.co.negatives=all data.pairs.positives=128 ;;
    dense_wo_c2f) train dense_wo_c2f '~phase.c2f' +phase.cd.negatives=all +phase.co.negatives=all data.pairs.positives=128 ;;
    wo_cd) train wo_cd "~phase.cd" ;;
    wo_co) train wo_co "~phase.co" ;;
    wo_c2f) train wo_c2f "~phase.c2f" ;;
  esac
  grep -E "it/s|Error|error" $OUT/$job.log | tail -2 | cut -c1-300 >> $OUT/table.txt
done
cat $OUT/table.txt
