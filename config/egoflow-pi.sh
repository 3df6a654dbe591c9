#!/bin/sh
# Starts the camera (raspivid, legacy Raspberry Pi OS) into FIFOs and the sensor on them.
# The camera v2's mode 4 is 1640x1232 2x2-binned; -roi keeps the centre square (1232/1640 wide).
set -eu
RUN=${RUNTIME_DIRECTORY:-/run/egoflow}
CONFIG=${EGOFLOW_CONFIG:-/etc/egoflow/egoflow.yaml}
mkdir -p "$RUN"
[ -p "$RUN/vectors" ] || mkfifo "$RUN/vectors"
[ -p "$RUN/pts" ] || mkfifo "$RUN/pts"
raspivid -md 4 -roi 0.1244,0,0.7512,1 -w 480 -h 480 -fps 30 -t 0 -g 100000 -pf baseline \
         -o /dev/null -x "$RUN/vectors" -pts "$RUN/pts" &
CAMERA=$!
trap 'kill $CAMERA 2>/dev/null' EXIT
# The egoflow installed beside this script (any prefix), else the one on PATH.
HERE=$(dirname "$(readlink -f "$0")")
EGOFLOW=egoflow
[ -x "$HERE/egoflow" ] && EGOFLOW="$HERE/egoflow"
"$EGOFLOW" live --config "$CONFIG" "$@"
