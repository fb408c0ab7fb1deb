#!/usr/bin/env bash
# GPU job for issue 11: one fling of default-resolution tops at the default (GPU) profile, under
# several physics settings one after another (side by side on the one GPU they were no faster,
# docs/benchmarks.md), from the same RAND states. On the device machine, after the wheel parts are assembled (DEVELOPERS.md):
#   bash tools/gpu_fling_job.sh                       # the RAND states and the default's row
#   CONFIGS="cloth.air_drag=3|cloth.air_drag=6 gripper.fling_speed=2.4" bash tools/gpu_fling_job.sh
# CONFIGS: '|'-separated sets of sim overrides (an empty set is the default physics). The states
# are made once, under the default physics, into $STATES (kept in /tmp for the next call on the
# warm machine). START (both: each top from RAND and from flat), PAIR (hem_corner), SEEDS;
# LIMIT (560 s): the whole job's time, a setting not started once less than 60 s of it is left.
# $OUT gets fling.jsonl (one line per setting), a tar of the GIFs and table.txt.
set -uo pipefail
source tools/gpu_env.sh
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee $OUT/table.txt
export PROFILE=${PROFILE:-default} STATES=${STATES:-/tmp/fling_states.npz} OUT_LINES=$OUT/fling.jsonl
export GIF=/tmp/fling_gifs GIF_WORLDS=${GIF_WORLDS:-"0 4"}
mkdir -p $GIF && rm -f /tmp/fling_*.log
START=${START:-both} PAIR=${PAIR:-hem_corner}
deadline=$(($(date +%s) + ${LIMIT:-560}))
if [ ! -f "$STATES" ]; then
  OUT=$OUT_LINES timeout $((deadline - $(date +%s))) python3 tools/fling_table.py $START $PAIR \
    > $OUT/states.log 2>&1
  echo "states and the default's row: rc=$?" >> $OUT/table.txt
fi
if [ -n "${CONFIGS:-}" ]; then
  IFS='|' read -ra sets <<< "$CONFIGS"
  for i in "${!sets[@]}"; do
    left=$((deadline - $(date +%s)))
    [ $left -lt 60 ] && { echo "not started (time): ${sets[$i]}" >> $OUT/table.txt; continue; }
    OUT=$OUT_LINES timeout $left python3 tools/fling_table.py $START $PAIR ${sets[$i]} \
      > /tmp/fling_$i.log 2>&1
    echo "${sets[$i]:-default}: rc=$?" >> $OUT/table.txt
  done
  tail -n 3 /tmp/fling_*.log > $OUT/configs.log
fi
tar -cf $OUT/gifs.tar -C $GIF . 2>/dev/null
python3 - $OUT_LINES >> $OUT/table.txt <<'PY'
import json, sys
for line in open(sys.argv[1]):
    r = json.loads(line)
    print(" ".join(r["overrides"]) or "default", r["mean_after"], "before", r["before"], "after",
          r["after"], "rest", r["rest_speed"], "s", r["build_s"], r["states_s"], r["fling_s"])
PY
cat $OUT/table.txt
