#!/usr/bin/env bash
# The GPU engine's figures on a machine with a GPU, in one go (docs/gpu.md#speed):
#   scripts/gpu-bench.sh [OUT]      (OUT: default runs/gpu-bench)
# 1. `bench --backend gpu --quick`: the adapter, the dense box dry and at 1 Pa s, the stages;
# 2. the full ls1 filled and settled on the CPU, then stirred on the GPU for 0.15 s (six
#    revolutions: the steady state of docs/performance.md, its list rebuilt every few steps),
#    saved; `bench --backend gpu --from` that state: the mill's figures and stages;
# 3. the paper's 52.5 ms at 2500 rpm on the GPU from that state (its summary line gives the
#    wall time; the target of docs/gpu.md: under a minute), dry and at 1 Pa s with the films
#    solved implicitly at the contact's step.
# Each step's output is also kept in OUT/*.txt; the states are reused when OUT has them.
# SCENE, STIR and PAPER change the scene (ls1) and the two durations (0.15, 0.0525 s), e.g.
# SCENE=ls1-small STIR=0.002 PAPER=0.002 for a try on the CPU's Vulkan driver. The binary is
# $BEADMILL, else target/release/beadmill under $CARGO_TARGET_DIR or the checkout
# (`cargo build --release` first).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-runs/gpu-bench}"
scene="${SCENE:-ls1}"
bin="${BEADMILL:-${CARGO_TARGET_DIR:-target}/release/beadmill}"
[ -x "$bin" ] || { echo "no beadmill at $bin: cargo build --release (or set BEADMILL)" >&2; exit 1; }
mkdir -p "$out"
step() { local name="$1"; shift; echo "== $*"; "$@" 2>&1 | tee "$out/$name.txt"; }
step box "$bin" bench --backend gpu --quick
[ -f "$out/fill.state" ] || step fill "$bin" fill "$scene" --out "$out/fill.state" -q
[ -f "$out/steady.state" ] || step stir "$bin" run "$scene" --from "$out/fill.state" --backend gpu \
  --set "run.duration=${STIR:-0.15}" --save-state "$out/steady.state" --out "$out/stir" -q
if [ "$scene" = ls1 ]; then
  step mill "$bin" bench --backend gpu --from "$out/steady.state"
fi
step paper "$bin" run "$scene" --from "$out/steady.state" --backend gpu \
  --set "run.duration=${PAPER:-0.0525}" --out "$out/paper" -q
step paper-wet "$bin" run "$scene" --from "$out/steady.state" --backend gpu \
  --set "run.duration=${PAPER:-0.0525}" --set effects.lubrication.viscosity=1 \
  --set 'numerics.lubrication="implicit"' --out "$out/paper-wet" -q
