#!/bin/sh
# Starts the camera into FIFOs and the sensor on them (egoflow.service runs this).
#  - Today's Raspberry Pi OS (bookworm, trixie; libcamera): rpicam-vid's H.264 and its frame times
#    (--save-pts), read by egoflow as `rpicam:VIDEO:PTS`. The encoder's own vectors are not
#    available on this stack; egoflow decodes the stream's vectors with FFmpeg. On the Pi 5, which
#    has no H.264 encoder, rpicam-vid encodes in software (one core).
#  - The legacy OS (raspivid, MMAL): the encoder's vectors (-x) and times (-pts), `raspivid:`.
# The stream egoflow measures well: one reference frame and no B-frames (baseline), one I-frame
# (a long --intra period), headers inline, every frame flushed at once; a short, fixed shutter
# where the light allows (less motion blur; EGOFLOW_SHUTTER_US, EGOFLOW_GAIN). The frame size and
# rate must be those of the camera calibration in egoflow.yaml (EGOFLOW_WIDTH, EGOFLOW_HEIGHT,
# EGOFLOW_FPS; default 480x480 at 30 fps, the paper's).
set -eu
RUN=${RUNTIME_DIRECTORY:-/run/egoflow}
CONFIG=${EGOFLOW_CONFIG:-/etc/egoflow/egoflow.yaml}
W=${EGOFLOW_WIDTH:-480}
H=${EGOFLOW_HEIGHT:-480}
FPS=${EGOFLOW_FPS:-30}
mkdir -p "$RUN"
if command -v rpicam-vid >/dev/null 2>&1 || [ -n "${EGOFLOW_RPICAM:-}" ]; then
  [ -p "$RUN/video" ] || mkfifo "$RUN/video"
  [ -p "$RUN/pts" ] || mkfifo "$RUN/pts"
  set -- --motion "rpicam:$RUN/video:$RUN/pts" "$@"
  EXPOSURE=""
  [ -n "${EGOFLOW_SHUTTER_US:-}" ] && EXPOSURE="--shutter $EGOFLOW_SHUTTER_US --gain ${EGOFLOW_GAIN:-4}"
  # shellcheck disable=SC2086
  ${EGOFLOW_RPICAM:-rpicam-vid} -t 0 -n --width "$W" --height "$H" --framerate "$FPS" --codec h264 --profile baseline \
    --intra 100000 --inline --flush --denoise cdn_off $EXPOSURE -o "$RUN/video" --save-pts "$RUN/pts" &
else
  # The camera v2's mode 4 is 1640x1232 2x2-binned; -roi keeps the centre square (1232/1640 wide).
  [ -p "$RUN/vectors" ] || mkfifo "$RUN/vectors"
  [ -p "$RUN/pts" ] || mkfifo "$RUN/pts"
  raspivid -md 4 -roi 0.1244,0,0.7512,1 -w "$W" -h "$H" -fps "$FPS" -t 0 -g 100000 -pf baseline \
           -o /dev/null -x "$RUN/vectors" -pts "$RUN/pts" &
fi
CAMERA=$!
trap 'kill $CAMERA 2>/dev/null || true' EXIT
# The egoflow installed beside this script (any prefix), else the one on PATH.
HERE=$(dirname "$(readlink -f "$0")")
EGOFLOW=egoflow
[ -x "$HERE/egoflow" ] && EGOFLOW="$HERE/egoflow"
"$EGOFLOW" live --config "$CONFIG" "$@"
