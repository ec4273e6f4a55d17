#!/usr/bin/env bash
# The benchmarks quoted in the README, as run on the GPU machine (one H100 or H200).
# Usage: docs/bench/run_gpu_benchmarks.sh OUTDIR [grid|sph|all|profile|scenes]   (gridwaves importable, a CUDA device)
# profile: the per-kernel table of the 3D grid benchmark (256^3, band); scenes: blocks_3d over its breaking phase (docs/bench.md)
set -uo pipefail
out=${1:?give an output folder}
what=${2:-all}
mkdir -p "$out"
g="python -m gridwaves"
if [ "$what" = profile ]; then
  timeout 400 $g bench --backend grid --size 256 --steps 10 --set 'grid.narrow_band="on"' --profile --json "$out/grid_3d_256_band_profile.json"
  exit 0
fi
if [ "$what" = scenes ]; then
  timeout 580 $g bench --backend grid --case cases/blocks_3d.toml --steps 50 --json "$out/grid_blocks_3d_case.json"
  exit 0
fi
if [ "$what" != sph ]; then
  # pressure-solver iterations under refinement (2D), then the 3D grid solver per phase
  for n in 64 128 256; do timeout 120 $g bench --backend grid --dim 2 --size "$n" --steps 10 --json "$out/grid_2d_$n.json" | tail -2; done
  for n in 128 256; do
    timeout 200 $g bench --backend grid --size "$n" --set 'grid.narrow_band="on"' --json "$out/grid_3d_${n}_band.json" | head -12
    timeout 200 $g bench --backend grid --size "$n" --set 'grid.narrow_band="off"' --json "$out/grid_3d_${n}_full.json" | head -12
  done
  timeout 300 $g bench --backend grid --size 512 --steps 10 --set 'grid.narrow_band="on"' --json "$out/grid_3d_512_band.json" | head -12
fi
if [ "$what" != grid ]; then
  # SPH against Warp's own example at the same particle counts
  for n in 255000 1000000; do timeout 240 $g bench --backend sph --particles "$n" --steps 20 --json "$out/sph_$n.json" | tail -32; done
fi
