#!/usr/bin/env bash
# benchmarks/instruction_counts.sh HOST_BUILD ARM_BUILD [FRAMES]
#
# Instructions per frame of `egoflow replay` (vectors source, single precision as on the Pi), counted
# on both sides: x86-64 under valgrind --tool=callgrind, AArch64 under qemu-user with one instruction per
# translation block and every executed block logged (-one-insn-per-tb / -singlestep, -d exec,nochain).
# Counts, not seconds: repeatable, and independent of the emulator's speed. Start-up (loading, reading
# the CSVs) is removed by running two cut-down copies of the bundled sample, FRAMES and 2·FRAMES fields
# long, and taking the difference over FRAMES.
#
# A Pi 3 time follows only with an assumed IPC (instructions per cycle) of its Cortex-A53 at 1.2 GHz;
# this script prints the range for IPC 0.5–1.0 and says so. It is an estimate, not a measurement.
set -euo pipefail
host_build=${1:?host build dir}
arm_build=${2:?arm64 build dir (scripts/cross.sh arm64)}
frames=${3:-20}
root=$(cd "$(dirname "$0")/.." && pwd)
sample="$root/data/sample"
: "${EGOFLOW_SYSROOT:?the arm64 sysroot (scripts/cross.sh prints it; ~/.cache/egoflow/sysroot-arm64-*)}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# A copy of the sample cut to n fields: vectors.bin holds one (rows × (cols+1)) block of 4-byte entries
# per field, frames.pts one time per frame (fields + 1) after its header line.
cut_sample() {
  local n=$1 dir="$work/cut$1"
  mkdir -p "$dir"
  cp "$sample"/{camera.yaml,gyro.csv,range.csv,attitude.csv,truth.csv} "$dir"/
  [ -f "$sample/meta.json" ] && cp "$sample/meta.json" "$dir"/
  head -n $((n + 2)) "$sample/frames.pts" > "$dir/frames.pts"
  local w h
  w=$(awk '/image_width/ {print $2}' "$sample/camera.yaml")
  h=$(awk '/image_height/ {print $2}' "$sample/camera.yaml")
  local block=$(( ((w + 15) / 16 + 1) * ((h + 15) / 16) * 4 ))
  head -c $((n * block)) "$sample/vectors.bin" > "$dir/vectors.bin"
  echo "$dir"
}
a=$(cut_sample "$frames")
b=$(cut_sample $((2 * frames)))

x86_count() {
  valgrind --tool=callgrind --callgrind-out-file="$work/cg.out" --trace-children=no \
    "$host_build/bin/egoflow" replay "$1" --float -q -o "$work/x86.csv" >/dev/null 2>"$work/cg.log"
  awk '/^summary:/ {print $2}' "$work/cg.out"
}
arm_count() {
  local qemu_step=-one-insn-per-tb
  qemu-aarch64 -help 2>&1 | grep -q -- -one-insn-per-tb || qemu_step=-singlestep
  qemu-aarch64 -L "$EGOFLOW_SYSROOT" -E "LD_LIBRARY_PATH=$EGOFLOW_SYSROOT/lib/aarch64-linux-gnu:$EGOFLOW_SYSROOT/usr/lib/aarch64-linux-gnu" \
    $qemu_step -d exec,nochain -D /dev/stdout "$arm_build/bin/egoflow" replay "$1" --float -q -o "$work/arm.csv" \
    | grep -c '^Trace '
}
xa=$(x86_count "$a"); xb=$(x86_count "$b")
aa=$(arm_count "$a"); ab=$(arm_count "$b")
awk -v f="$frames" -v xa="$xa" -v xb="$xb" -v aa="$aa" -v ab="$ab" 'BEGIN {
  x = (xb - xa) / f; a = (ab - aa) / f
  printf "instructions per frame (replay --float, vectors, %d-frame difference):\n", f
  printf "  x86-64  (callgrind): %10.0f\n  AArch64 (qemu):      %10.0f   (%.2f x the x86-64 count)\n", x, a, a / x
  printf "estimated Cortex-A53 @ 1.2 GHz (Pi 3), assuming IPC 1.0 .. 0.5: %.0f .. %.0f us/frame\n", a / 1200, a / 600
}'
