#!/usr/bin/env bash
# GPU job for issue 12: does self-play of more tiny tops in parallel worlds cost about what 52 do?
# On the device machine, after the wheel parts are assembled into /tmp/site (DEVELOPERS.md):
#   COUNTS="52 208" bash tools/gpu_selfplay_scaling.sh
# Each count N makes N tiny tops (N-12 train, 4 val, 8 test: gpu_quick's split) x 3 moves, all N
# in one GarmentSim of N worlds. Run it after something else compiled the kernels (or put a
# small count first), since the first run pays Warp's compile. $OUT/selfplay.txt gets the times.
set -uo pipefail
source tools/gpu_env.sh  # PYTHONPATH, and the kernels compiled ahead of time if carried
for n in ${COUNTS:-52 208}; do
  t0=$(date +%s.%N)
  timeout ${LIMIT:-240} python3 -m ugm.data.generate category=tops experiment=gpu_quick \
    garments=$((n - 12)) data.selfplay.worlds=$n paths.root_dir=/tmp/sp$n \
    hydra.run.dir=/tmp/sp$n/run > $OUT/selfplay_$n.log 2>&1
  rc=$? t1=$(date +%s.%N)
  rate=$(grep -oE 'self-play[^|]*\|[^]]*\]' $OUT/selfplay_$n.log | tail -1)
  printf 'selfplay %d tops: rc=%d %.1f s  %s\n' $n $rc "$(python3 -c "print($t1 - $t0)")" "$rate" \
    | tee -a $OUT/selfplay.txt
done
