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
cmp "$out/live.csv" "$out/replayed.csv"
echo "recording replays: $frames frames"
