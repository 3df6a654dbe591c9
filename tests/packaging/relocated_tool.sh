#!/bin/sh
# The installed tool works from wherever its prefix is: copies PREFIX elsewhere (so no build- or
# install-time path can be what it finds), then runs replay --source h264 --plot, sim and show
# there. Usage: relocated_tool.sh PREFIX SAMPLE_DIR WORK_DIR
set -eu
prefix=$1 sample=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
cp -a "$prefix" "$work/moved"
tool="$work/moved/bin/egoflow"
out=$("$tool" replay "$sample" --source h264 -q --plot "$work/sample.png")
echo "$out" | grep -q "| sample | 599 | 599 |" || { echo "replay: unexpected output: $out"; exit 1; }
[ -s "$work/sample.png" ] || { echo "no plot written"; exit 1; }
"$tool" sim --preset hover --seconds 1 --seed 3 --x264-preset ultrafast --out "$work/sim" >/dev/null
[ -s "$work/sim/vectors.bin" ] || { echo "sim wrote no vectors"; exit 1; }
"$tool" show "$work/sim" --frame 10 -o "$work/show.png" >/dev/null
[ -s "$work/show.png" ] || { echo "show wrote no picture"; exit 1; }
[ -x "$work/moved/bin/egoflow-pi.sh" ] || { echo "no launch script"; exit 1; }
grep -q "ExecStart=$prefix/bin/egoflow-pi.sh" "$prefix/lib/systemd/system/egoflow.service" || { echo "unit: wrong ExecStart"; exit 1; }
echo "relocated tool: replay --plot, sim and show work from $work/moved"
