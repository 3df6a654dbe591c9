#!/bin/sh
# config/egoflow-pi.sh on today's Pi OS, with the stand-in rpicam-vid (tests/live/rpicam-vid) on a
# recording: the script starts it into FIFOs and egoflow live on them; the live estimates equal
# `egoflow replay --source h264` of the same recording. Usage: pi_script.sh BINDIR SOURCE_DIR WORK
set -eu
bin=$1 src=$2 work=$3
sample=$src/data/sample
rm -rf "$work" && mkdir -p "$work/run"
cat > "$work/egoflow.yaml" <<YAML
camera:
  calibration: $sample/camera.yaml
motion:
  source: none
  pts_clock: sensors
gyro:
  source: file:$sample/gyro.csv
range:
  source: file:$sample/range.csv
attitude:
  source: file:$sample/attitude.csv
output:
  csv: $work/live.csv
  status: off
YAML
PATH="$bin:$PATH" RUNTIME_DIRECTORY="$work/run" EGOFLOW_CONFIG="$work/egoflow.yaml" \
  EGOFLOW_RPICAM="$src/tests/live/rpicam-vid" EGOFLOW_RPICAM_RECORDING="$sample" EGOFLOW_RPICAM_LOG="$work/rpicam.log" \
  sh "$src/config/egoflow-pi.sh" 2> "$work/live.log"
"$bin/egoflow" replay "$sample" --source h264 -q -o "$work/replay.csv" > /dev/null
cmp "$work/live.csv" "$work/replay.csv" || { echo "live through egoflow-pi.sh differs from replay --source h264"; exit 1; }
grep -q -- "--codec h264 --profile baseline --intra 100000 --inline --flush" "$work/rpicam.log" ||
  { echo "rpicam-vid was not started with the stream's options:"; cat "$work/rpicam.log"; exit 1; }
echo "egoflow-pi.sh with rpicam-vid: $(($(wc -l < "$work/live.csv") - 1)) estimates, equal to replay --source h264"
