# Sourced by the GPU jobs (tools/gpu_*_job.sh) on the device machine, after the wheel parts are
# assembled into /tmp/site: the Python path, and the simulator's CUDA kernels compiled ahead of
# time on the development machine, if they travelled along (carry .gpu_inputs/warp_cache):
#   python -m ugm.sim.cuda_cache --out .gpu_inputs/warp_cache
# Warp then loads them instead of compiling (130 s on a fresh machine, docs/benchmarks.md).
export PYTHONPATH=/tmp/site:$PWD/src PYTHONUNBUFFERED=1
if [ -d .gpu_inputs/warp_cache ]; then
  warp_cache=$(python3 -m ugm.sim.cuda_cache --print-cache-dir | tail -n 1) && mkdir -p "$warp_cache" \
    && cp -r .gpu_inputs/warp_cache/. "$warp_cache"/ \
    && echo "warp kernel cache: $(ls .gpu_inputs/warp_cache | wc -l) modules into $warp_cache"
fi
