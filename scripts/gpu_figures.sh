#!/usr/bin/env bash
# Issue 17's GPU figures: the seed's step at 100k, 1M and 10M particles and DFSPH at 100k and
# 1M on the GPU backend, next to the CPU backend on the same machine, in one run.
#
# Two halves, because a GPU machine may reach no package registry and build nothing:
#   scripts/gpu_figures.sh build            here: the release binary without its debug info in
#                                           target/gpu-figures/droplet (under 64 MiB, to carry)
#   scripts/gpu_figures.sh measure [OUT]    on the GPU machine: what Vulkan it has, the adapter
#                                           wgpu picks, then the benches; JSON and summary.txt in OUT
#   scripts/gpu_figures.sh smoke [OUT]      the measure half at 2,000 particles (a check here,
#                                           on lavapipe); DROPLET_BIN picks another binary
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${DROPLET_BIN:-target/gpu-figures/droplet}

case "${1:-}" in
build)
  cargo build --release -p droplet-cli
  mkdir -p target/gpu-figures
  # Without its debug info the binary is a third of the size.
  strip -o "$bin" target/release/droplet
  ls -l "$bin"
  ;;
measure | smoke)
  out=${2:-gpu-figures}
  mkdir -p "$out"
  if [ ! -x "$bin" ]; then
    echo "no $bin: run 'scripts/gpu_figures.sh build' first (and carry target/gpu-figures)" >&2
    exit 2
  fi
  export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"
  {
    echo "== machine"
    date -u
    (nvidia-smi -L 2> /dev/null || echo "nvidia-smi: not found")
    nproc
    echo "== Vulkan on this machine"
    (ldconfig -p 2> /dev/null | grep -E 'libvulkan\.so' || echo "libvulkan.so.1: NOT FOUND (the Vulkan loader; wgpu cannot reach the GPU without it)")
    for d in /usr/share/vulkan/icd.d /etc/vulkan/icd.d; do
      [ -d "$d" ] && ls "$d"
    done
    true
  } 2>&1 | tee "$out/machine.txt"
  echo "== the adapter wgpu picks (a 1,000-particle bench)"
  "$bin" bench --backend gpu --particles 1000 --steps 1 --warmup 0 2>&1 | tee "$out/adapter.txt" | head -3
  if grep -q "llvmpipe" "$out/adapter.txt" && [ "$1" = measure ]; then
    echo "wgpu found only lavapipe (a CPU driver), not the GPU: the figures below would not be GPU figures" | tee -a "$out/adapter.txt"
    exit 3
  fi
  if [ "$1" = smoke ]; then
    seed=2000 dfsph=2000 cpu=2000 steps=3
  else
    seed=100000,1000000,10000000 dfsph=100000,1000000 cpu=100000,1000000 steps=50
  fi
  echo "== GPU, the seed's step: $seed"
  "$bin" bench --backend gpu --particles "$seed" --steps "$steps" --warmup 5 --json > "$out/gpu_seed.json"
  echo "== GPU, DFSPH: $dfsph"
  "$bin" bench --backend gpu --solver dfsph --particles "$dfsph" --steps "$((steps / 2 + 1))" --warmup 3 --json > "$out/gpu_dfsph.json"
  echo "== CPU on the same machine, the seed's step and DFSPH: $cpu"
  "$bin" bench --backend cpu --particles "$cpu" --steps 10 --warmup 2 --json > "$out/cpu_seed.json"
  "$bin" bench --backend cpu --solver dfsph --particles "$cpu" --steps 5 --warmup 2 --json > "$out/cpu_dfsph.json"
  python3 - "$out" << 'PY' | tee "$out/summary.txt"
import json, sys, pathlib
out = pathlib.Path(sys.argv[1])
print(f"{'run':<12} {'particles':>10} {'p-steps/s':>11} {'steps/s':>9} {'B/particle':>11}  stages")
for name in ["gpu_seed", "gpu_dfsph", "cpu_seed", "cpu_dfsph"]:
    for case in json.loads((out / f"{name}.json").read_text()):
        n = case["particles"]
        rate = case["particle_steps_per_second"]
        memory = case.get("gpu_memory_bytes_per_particle") or case.get("heap_bytes_per_particle")
        stages = case.get("stage_times", "cpu")
        print(f"{name:<12} {n:>10} {rate:>11.3e} {rate / n:>9.1f} {memory or 0:>11.1f}  {stages}")
PY
  ;;
*)
  echo "usage: scripts/gpu_figures.sh build | measure [OUT] | smoke [OUT]" >&2
  exit 2
  ;;
esac
