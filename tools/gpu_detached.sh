#!/usr/bin/env bash
# A GPU job detached from the device call that starts it, so that one job spans several calls
# (each at most 10 minutes) on the warm machine with no gap and no resume between them: a
# generation followed by a training of more than one call's length, say.
#   bash tools/gpu_detached.sh start 'LIMIT=0 EXTRA="$D" bash tools/gpu_corr_job.sh generate; ...'
#     # returns at once; the job runs with OUT=/tmp/detached/out and its output in job.log
#   bash tools/gpu_detached.sh wait 560 [FILE...]
#     # in each later call: waits until the job has ended or 560 s have passed, then copies
#     # FILE... (names under the job's OUT; default table.txt) and
#     # job.log's tail to this call's $OUT, so what the job wrote so far comes back either way
# The machine goes back 30 s after a call ends, taking the job with it: make the calls back to
# back. The job's environment is this call's (source tools/gpu_env.sh before "start").
set -uo pipefail
D=/tmp/detached
case ${1:-} in
  start)
    mkdir -p $D/out && rm -f $D/rc
    OUT=$D/out setsid nohup bash -c "$2; echo \$? > $D/rc" > $D/job.log 2>&1 < /dev/null &
    echo "started job $! (its output: $D/job.log)" ;;
  wait)
    limit=${2:-560}; shift 2 || shift $#
    for ((t = 0; t < limit; t += 5)); do [ -e $D/rc ] && break; sleep 5; done
    files=("$@"); [ ${#files[@]} -gt 0 ] || files=(table.txt)
    for f in "${files[@]}"; do cp $D/out/$f $OUT/ 2>/dev/null; done
    tail -c 20000 $D/job.log > $OUT/job_tail.log
    if [ -e $D/rc ]; then echo "job ended, rc=$(cat $D/rc)"; else echo "job still running"; fi ;;
  *) echo "usage: $0 start COMMAND | wait SECONDS [FILE...]" >&2; exit 2 ;;
esac
