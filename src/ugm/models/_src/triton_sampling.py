"""Triton kernels for farthest point sampling and ball query (CUDA tensors only).

Imported lazily by ``sampling.py`` when a CUDA tensor meets an importable Triton. The indices
match the torch fallbacks there; ``tests/test_models.py`` checks that on a GPU.
Inputs are float32, contiguous, (B, N, 3); outputs int64.
"""

from __future__ import annotations

import torch
import triton
import triton.language as tl


@triton.jit
def _farthest_point_sample_kernel(
    points_ptr,  # (B, N, 3) float32
    nearest_ptr,  # (B, N) float32 scratch: squared distance to the nearest chosen point
    out_ptr,  # (B, n) int64
    count,  # N
    n_samples,  # n
    BLOCK: tl.constexpr,
):
    # One program per cloud. Each step scans the cloud in blocks, updating the nearest-chosen
    # distances and keeping, per lane, the best (largest, then lowest index) candidate; one
    # reduction per step then picks the farthest point.
    cloud = tl.program_id(0).to(tl.int64)
    points_ptr += cloud * count * 3
    nearest_ptr += cloud * count
    out_ptr += cloud * n_samples
    lanes = tl.arange(0, BLOCK)
    last = tl.program_id(0) * 0  # int32 scalar: the latest chosen index, starting at 0
    tl.store(out_ptr, last.to(tl.int64))
    for i in range(1, n_samples):
        lx = tl.load(points_ptr + last * 3 + 0)
        ly = tl.load(points_ptr + last * 3 + 1)
        lz = tl.load(points_ptr + last * 3 + 2)
        best_value = tl.full([BLOCK], -1.0, tl.float32)
        best_index = tl.zeros([BLOCK], tl.int32)
        for start in range(0, count, BLOCK):
            index = start + lanes
            valid = index < count
            dx = tl.load(points_ptr + index * 3 + 0, mask=valid, other=0.0) - lx
            dy = tl.load(points_ptr + index * 3 + 1, mask=valid, other=0.0) - ly
            dz = tl.load(points_ptr + index * 3 + 2, mask=valid, other=0.0) - lz
            old = tl.load(nearest_ptr + index, mask=valid, other=-1.0)
            new = tl.minimum(old, dx * dx + dy * dy + dz * dz)
            tl.store(nearest_ptr + index, new, mask=valid)
            new = tl.where(valid, new, -1.0)
            better = new > best_value  # strict: an earlier block wins ties
            best_value = tl.where(better, new, best_value)
            best_index = tl.where(better, index, best_index)
        farthest = tl.max(best_value, axis=0)
        last = tl.min(tl.where(best_value == farthest, best_index, count), axis=0)
        tl.store(out_ptr + i, last.to(tl.int64))


def farthest_point_sample_triton(points: torch.Tensor, n: int) -> torch.Tensor:
    """(B, N, 3) float32 contiguous CUDA -> (B, n) int64; see ``sampling.farthest_point_sample``."""
    batch, count, _ = points.shape
    nearest = torch.full((batch, count), float("inf"), device=points.device)  # (B, N)
    out = torch.empty(batch, n, dtype=torch.int64, device=points.device)  # (B, n)
    # Tuning knobs (untimed guesses): 4,096 lanes of 8 points per thread per block, so a
    # 10,000-point cloud is 3 blocks a step; each step's cost is mostly its two reductions.
    block = min(4096, triton.next_power_of_2(count))
    _farthest_point_sample_kernel[(batch,)](
        points,
        nearest,
        out,
        count,
        n,
        BLOCK=block,
        num_warps=max(4, min(16, block // 256)),
        enable_fp_fusion=False,  # no FMA: the same float32 arithmetic as the torch fallback
    )
    return out


@triton.jit
def _ball_query_kernel(
    points_ptr,  # (B, N, 3) float32
    centres_ptr,  # (B, S, 3) float32
    out_ptr,  # (B, S, K) int64
    count,  # N
    n_centres,  # S
    radius2,  # radius**2
    K: tl.constexpr,
    K_BLOCK: tl.constexpr,  # next power of two >= K
    BLOCK: tl.constexpr,
):
    # One program per (cloud, centre): scan the cloud in index order, block by block, writing
    # each point inside the ball to the next free slot, until K are found or the cloud ends.
    row = tl.program_id(0)  # b * S + s
    cloud = (row // n_centres).to(tl.int64)
    points_ptr += cloud * count * 3
    centres_ptr += row.to(tl.int64) * 3
    out_ptr += row.to(tl.int64) * K
    cx = tl.load(centres_ptr + 0)
    cy = tl.load(centres_ptr + 1)
    cz = tl.load(centres_ptr + 2)
    lanes = tl.arange(0, BLOCK)
    found = row * 0  # int32 scalar: points found so far
    first = row * 0  # int32 scalar: the first point found
    start = row * 0
    while (found < K) & (start < count):
        index = start + lanes
        valid = index < count
        dx = tl.load(points_ptr + index * 3 + 0, mask=valid, other=0.0) - cx
        dy = tl.load(points_ptr + index * 3 + 1, mask=valid, other=0.0) - cy
        dz = tl.load(points_ptr + index * 3 + 2, mask=valid, other=0.0) - cz
        inside = valid & (dx * dx + dy * dy + dz * dz < radius2)
        hits = inside.to(tl.int32)
        slot = found + tl.cumsum(hits, axis=0) - 1  # slot of each hit, in index order
        tl.store(out_ptr + slot, index.to(tl.int64), mask=inside & (slot < K))
        block_first = tl.min(tl.where(inside, index, count), axis=0)
        first = tl.where(found == 0, block_first, first)
        found += tl.sum(hits, axis=0)
        start += BLOCK
    first = tl.where(found > 0, first, 0)
    slots = tl.arange(0, K_BLOCK)
    tl.store(out_ptr + slots, first.to(tl.int64), mask=(slots >= found) & (slots < K))


def ball_query_triton(points: torch.Tensor, centres: torch.Tensor, radius: float, k: int):
    """(B, N, 3), (B, S, 3) float32 contiguous CUDA -> (B, S, k) int64; see ``sampling``."""
    batch, count, _ = points.shape
    n_centres = centres.shape[1]
    out = torch.empty(batch, n_centres, k, dtype=torch.int64, device=points.device)
    if batch * n_centres == 0:
        return out
    _ball_query_kernel[(batch * n_centres,)](
        points,
        centres,
        out,
        count,
        n_centres,
        radius * radius,
        K=k,
        K_BLOCK=triton.next_power_of_2(k),
        BLOCK=min(512, triton.next_power_of_2(count)),
        num_warps=4,
        enable_fp_fusion=False,
    )
    return out
