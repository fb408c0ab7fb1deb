#!/usr/bin/env bash
# GPU job for issue 10: the simulator's speed and per-kernel time, Newton's own self-contact
# kernels against the per-colour contact lists (the default), and the truncation schedules,
# from the same crumpled states.
# On the device machine, after the wheel parts are assembled into /tmp/site (DEVELOPERS.md):
#   bash tools/gpu_sim_job.sh            # 1 and 64 default tops, ~4-5 min on an H100
#   WORLDS="1 16" bash tools/gpu_sim_job.sh
#   JOBS=lists bash tools/gpu_sim_job.sh; JOBS="newton own_colour" bash tools/gpu_sim_job.sh
#   JOBS=selfplay bash tools/gpu_sim_job.sh  # self-play samples/s only (ugm.data.bench)
#   JOBS=audit bash tools/gpu_sim_job.sh     # make audit-sim on 64 default tops
#   JOBS="lists moved fast_moved fast_moved_gap4 audit_moved" bash tools/gpu_sim_job.sh
#     # (the others start from the states lists saved: the default settings' drop)
#   JOBS="lists rebuild fast_moved_rebuild" bash tools/gpu_sim_job.sh  # BVH rebuilt once a frame
#   JOBS="lists moved_graph fast_moved_graph" bash tools/gpu_sim_job.sh  # moved in a CUDA graph
#   JOBS=quick_fast bash tools/gpu_sim_job.sh  # self-play and audit, gpu_quick physics, fast or not
# $OUT gets the bench logs (the per-kernel tables) and their JSON rows.
set -uo pipefail
source tools/gpu_env.sh  # PYTHONPATH, and the kernels compiled ahead of time if carried
WORLDS=${WORLDS:-1 64}
JOBS=" ${JOBS:-lists newton own_colour fast fast_once fast_load3 moved fast_moved fast_moved_gap4 moved_graph fast_moved_graph rebuild fast_moved_rebuild selfplay audit} "
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee -a $OUT/gpu.txt
bench() {  # name, extra bench arguments...
  local name=$1; shift
  [[ $JOBS == *" $name "* ]] || return 0
  python3 -m ugm.sim.bench --device cuda:0 --frames 5 --drop-height 0.3 --out $OUT/$name.json "$@" \
    > $OUT/$name.log 2>&1
  echo "$name: rc=$?" >> $OUT/gpu.txt
}
# the fast schedule: truncation once an iteration, colours without bending
FAST="cloth.self_contact_truncation=iteration cloth.color_bending=false"
bench lists --worlds $WORLDS --save-state /tmp/start_{worlds}.npz
# (the table plane off, and no friction cap: they run in our kernels, so Newton's would not)
bench newton --worlds $WORLDS --state /tmp/start_{worlds}.npz --set cloth.self_contact_lists=false \
  cloth.self_contact_table_plane=false cloth.self_friction_load=null
bench own_colour --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds \
  --set cloth.self_contact_truncation=own_colour
bench fast --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds \
  --set $FAST
bench fast_once --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds \
  --set $FAST \
  cloth.self_contact_detection=once
bench fast_load3 --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds \
  --set $FAST \
  cloth.self_friction_load=3
# detection only where the cloth moved (no CUDA graph in this mode), and with it a small gap,
# whose motion budget the extra detections give back where the cloth moves fast
bench moved --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds \
  --set cloth.self_contact_detection=moved
bench fast_moved --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds \
  --set $FAST \
  cloth.self_contact_detection=moved
bench fast_moved_gap4 --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds \
  --set $FAST \
  cloth.self_contact_detection=moved cloth.self_contact_gap=0.004
# `moved` inside the CUDA graph (its detections conditional nodes, wp.capture_if under capture;
# the default since the H100 measured it: one top 305 -> 50 ms a frame, 64 tops 1,248 -> 1,231)
bench moved_graph --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds --graphs on \
  --set cloth.self_contact_detection=moved
bench fast_moved_graph --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds --graphs on \
  --set $FAST \
  cloth.self_contact_detection=moved
# the BVHs rebuilt from the current positions once a frame instead of refitted (built on the
# flat garments, refitted boxes of crumpled cloth overlap: on the CPU a tiny top's edge-edge
# detection went 74.7 -> 55.5 ms a frame with it)
bench rebuild --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds \
  --set cloth.self_contact_rebuild_bvh=true
bench fast_moved_rebuild --worlds $WORLDS --state /tmp/start_{worlds}.npz --sample-worlds \
  --set $FAST \
  cloth.self_contact_detection=moved cloth.self_contact_rebuild_bvh=true
# self-play samples/s, recycling worlds against lockstep: gpu_quick's data (52 tiny tops, the
# light physics) and the default physics on default tops
if [[ $JOBS == *" selfplay "* ]]; then
  python3 -m ugm.data.bench --device cuda:0 --profile cpu --resolution tiny --worlds 52 \
    --states 3 --out $OUT/selfplay_quick.json > $OUT/selfplay_quick.log 2>&1
  echo "selfplay_quick: rc=$?" >> $OUT/gpu.txt
  python3 -m ugm.data.bench --device cuda:0 --worlds ${SELFPLAY_WORLDS:-16} --states 2 \
    --out $OUT/selfplay_default.json > $OUT/selfplay_default.log 2>&1
  echo "selfplay_default: rc=$?" >> $OUT/gpu.txt
fi
# the fast schedule on self-play's moves with gpu_quick's physics (tiny tops, sim=cpu), the
# physics issue 12's data is made with: samples/s and the audit at scale, each beside the
# profile as it is (on the 2-core CPU: 1.35x, cloth through cloth in 2 of 4 tops against 1)
if [[ $JOBS == *" quick_fast "* ]]; then
  for name in quick quick_fast; do
    set_fast=(); [ $name = quick_fast ] && set_fast=(--set $FAST)
    python3 -m ugm.data.bench --device cuda:0 --profile cpu --resolution tiny \
      --worlds ${QUICK_WORLDS:-256} --states 2 "${set_fast[@]}" --out $OUT/selfplay_$name.json \
      > $OUT/selfplay_$name.log 2>&1
    echo "selfplay_$name: rc=$?" >> $OUT/gpu.txt
    python3 -m ugm.sim.audit --device cuda:0 --profile cpu --resolution tiny \
      --worlds ${AUDIT_WORLDS:-100} "${set_fast[@]}" --out $OUT/audit_$name.json > $OUT/audit_$name.log 2>&1
    echo "audit_$name: rc=$?" >> $OUT/gpu.txt
  done
fi
# the physics kept honest at scale: layer order, pinned flings, garments still moving, divergence
if [[ $JOBS == *" audit "* ]]; then
  python3 -m ugm.sim.audit --device cuda:0 --worlds ${AUDIT_WORLDS:-64} --out $OUT/audit.json \
    --png $OUT/audit.png > $OUT/audit.log 2>&1
  echo "audit: rc=$?" >> $OUT/gpu.txt
fi
if [[ $JOBS == *" audit_moved "* ]]; then
  python3 -m ugm.sim.audit --device cuda:0 --worlds ${AUDIT_WORLDS:-64} --out $OUT/audit_moved.json \
    --set cloth.self_contact_detection=moved > $OUT/audit_moved.log 2>&1
  echo "audit_moved: rc=$?" >> $OUT/gpu.txt
fi
cat $OUT/gpu.txt
