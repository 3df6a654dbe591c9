#!/usr/bin/env bash
# egoflow live paced in real time, stopped with SIGTERM: it must exit 0 with every file of its
# recording complete, and the recording must replay.
set -euo pipefail
egoflow=$1 sample=$2 out=$3
rm -rf "$out" && mkdir -p "$out"
cat > "$out/live.yaml" <<EOC
motion:
  source: recording:$sample
  realtime: true
gyro:
  source: file:$sample/gyro.csv
range:
  source: file:$sample/range.csv
output:
  csv: $out/live.csv
  status: off
EOC
"$egoflow" live -c "$out/live.yaml" --record "$out/rec" &
pid=$!
sleep 1.5
kill -TERM $pid
wait $pid
frames=$(($(wc -l < "$out/rec/frames.pts") - 1))
[ "$frames" -gt 10 ] && [ "$frames" -lt 300 ] || { echo "unexpected frame count $frames"; exit 1; }
"$egoflow" replay "$out/rec" -q -o "$out/replayed.csv" > /dev/null
# Paced in real time, the file stand-ins behave as devices: a sample that comes late under load
# is not waited for (as a device's would not be), so the values can differ from the replay, which
# has it. The frames must be the same ones (byte-equal estimates: the unpaced tests).
cmp <(cut -d, -f1 "$out/live.csv") <(cut -d, -f1 "$out/replayed.csv")
echo "recording replays: $frames frames"
