#!/usr/bin/env bash
# The benchmarks quoted in the README, as run on the GPU machine (one H100 or H200).
# Usage: docs/bench/run_gpu_benchmarks.sh OUTDIR [grid|grid2d|grid3d|sph|all|profile|scenes]   (gridwaves importable, a CUDA device)
# grid = grid2d (pressure iterations under refinement) + grid3d (the README's table: 128, 256, 512, band on and off);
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
if [ "$what" = all ] || [ "$what" = grid ] || [ "$what" = grid2d ]; then
  # pressure-solver iterations under refinement (2D)
  for n in 64 128 256; do timeout 120 $g bench --backend grid --dim 2 --size "$n" --steps 10 --json "$out/grid_2d_$n.json" | tail -n 2; done
fi
if [ "$what" = all ] || [ "$what" = grid ] || [ "$what" = grid3d ]; then
  # the 3D grid solver per phase, band on and off
  for n in 128 256; do
    timeout 200 $g bench --backend grid --size "$n" --set 'grid.narrow_band="on"' --json "$out/grid_3d_${n}_band.json" | sed -n 1,14p
    timeout 200 $g bench --backend grid --size "$n" --set 'grid.narrow_band="off"' --json "$out/grid_3d_${n}_full.json" | sed -n 1,14p
  done
  timeout 300 $g bench --backend grid --size 512 --steps 10 --set 'grid.narrow_band="on"' --json "$out/grid_3d_512_band.json" | sed -n 1,14p
  timeout 400 $g bench --backend grid --size 512 --steps 10 --set 'grid.narrow_band="off"' --json "$out/grid_3d_512_full.json" | sed -n 1,14p
fi
if [ "$what" = all ] || [ "$what" = sph ]; then
  # SPH against Warp's own example at the same particle counts
  for n in 255000 1000000; do timeout 240 $g bench --backend sph --particles "$n" --steps 20 --json "$out/sph_$n.json" | tail -32; done
fi
