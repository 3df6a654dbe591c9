#!/usr/bin/env bash
# benchmarks/soak_live.sh EGOFLOW [MINUTES] [paced|unpaced]
#
# The live program's resident memory over a long run: `egoflow live` with file stand-ins for the camera,
# gyro, sonar and attitude, fed MINUTES (default 60) of input made by looping the bundled 20-s sample
# (times shifted, the seam bridged by one more field). Samples VmRSS every 10 s (paced) or 0.2 s
# (unpaced) from /proc and prints the curve's start, middle and end: it must not grow.
#   paced    the stand-ins play at their own timestamps, as devices do: MINUTES of wall time, with the
#            latency (frame to output) and the CPU share at 30 fps in the tool's summary;
#   unpaced  (default) as fast as the pipeline takes them: the same frames in seconds.
# Not a test (ctest does not run it): a soak run of the benchmarks.
set -euo pipefail
tool=${1:?the egoflow program (build/bin/egoflow or an installed one)}
minutes=${2:-60}
mode=${3:-unpaced}
root=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
rec="$work/loop"
python3 - "$root/data/sample" "$rec" "$minutes" <<'EOF'
import os, sys
src, dst, minutes = sys.argv[1], sys.argv[2], float(sys.argv[3])
os.makedirs(dst)
pts = [l for l in open(f"{src}/frames.pts")]
head, times = pts[0], [float(l) for l in pts[1:] if l.strip()]
period_ms = times[-1] + (times[-1] - times[0]) / (len(times) - 1)   # 600 frames: 20 000 ms
loops = max(1, int(round(minutes * 60e3 / period_ms)))
vec = open(f"{src}/vectors.bin", "rb").read()
fields = len(times) - 1
block = len(vec) // fields
with open(f"{dst}/frames.pts", "w") as f:
    f.write(head)
    for k in range(loops):
        for t in times:
            f.write(f"{t + k * period_ms:.3f}\n")
with open(f"{dst}/vectors.bin", "wb") as f:
    f.write(vec)
    for k in range(1, loops):
        f.write(vec[:block])  # the seam: the first frame of a loop gets the sample's first field
        f.write(vec)
for name in ("gyro.csv", "range.csv", "attitude.csv"):
    lines = open(f"{src}/{name}").read().splitlines()
    with open(f"{dst}/{name}", "w") as f:
        f.write(lines[0] + "\n")
        for k in range(loops):
            for l in lines[1:]:
                t, rest = l.split(",", 1)
                t = float(t)
                # Each loop's own window [0, period): the files reach 0.5 s before the first frame
                # and past the last, which would overlap the next loop (times must increase).
                if (k > 0 and t < 0) or (k < loops - 1 and t >= period_ms / 1e3):
                    continue
                f.write(f"{t + k * period_ms / 1e3:.6f},{rest}\n")
open(f"{dst}/camera.yaml", "w").write(open(f"{src}/camera.yaml").read())
print(f"soak: {loops} loops of the sample, {loops * len(times)} frames, {loops * period_ms / 60e3:.1f} min of input")
EOF
cfg="$work/soak.yaml"
{
  echo "motion:"; echo "  source: recording:$rec"
  [ "$mode" = paced ] && echo "  realtime: true"
  echo "gyro:"; echo "  source: file:$rec/gyro.csv"
  echo "range:"; echo "  source: file:$rec/range.csv"
  echo "attitude:"; echo "  source: file:$rec/attitude.csv"
  echo "output:"; echo "  csv: none"; echo "  status: off"
  echo "estimator:"; echo "  float: true"  # as on the Pi
} > "$cfg"
interval=0.2
[ "$mode" = paced ] && interval=10
"$tool" live -c "$cfg" 2> "$work/live.err" &
pid=$!
start=$(date +%s.%N)
: > "$work/rss"
while kill -0 "$pid" 2>/dev/null; do
  rss=$(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status" 2>/dev/null || true)
  [ -n "$rss" ] && awk -v a="$(date +%s.%N)" -v b="$start" -v r="$rss" 'BEGIN {printf "%.1f %d\n", a - b, r}' >> "$work/rss"
  sleep "$interval"
done
wait "$pid"
cat "$work/live.err"
awk 'NR == 1 {first = $2} {n++; t[n] = $1; r[n] = $2; if ($2 > max) max = $2}
     END {
       if (n < 3) { print "soak: too few samples"; exit 1 }
       # The curve after the first tenth (start-up, the first buffers) against its end.
       a = int(n / 10) + 1; m = int(n / 2) + 1
       printf "soak: VmRSS %d kB at %.0f s, %d kB at %.0f s, %d kB at %.0f s (end), peak %d kB; %d samples\n",
              r[a], t[a], r[m], t[m], r[n], t[n], max, n
       printf "soak: growth from %.0f s to the end: %+d kB\n", t[a], r[n] - r[a]
     }' "$work/rss"
