#!/usr/bin/python3
"""The Python module's cost over the C++ it calls, on the bundled sample (median of 5 runs each):

1. egoflow.replay() against the CLI `egoflow replay -o` (a process writing the CSV), and
2. a Python loop of EgoMotionEstimator.add_* / update() per frame against the same estimator run by
   the C++ pipeline (egoflow.replay without the CSV round trip is not exposed, so the C++ figure is
   replay's in-process time, which includes reading the files and formatting each row).

Usage: PYTHONPATH=build/python benchmarks/python_overhead.py [build/bin/egoflow] [data/sample]
"""
import os
import statistics
import subprocess
import sys
import tempfile
import time

import egoflow

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
tool = sys.argv[1] if len(sys.argv) > 1 else os.path.join(root, "build", "bin", "egoflow")
sample = sys.argv[2] if len(sys.argv) > 2 else os.path.join(root, "data", "sample")


def median_s(f, n=5):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


sys.path.insert(0, os.path.join(root, "examples", "python"))
from frame_by_frame import feed_like_replay, raspivid_fields  # noqa: E402

cam, fields = raspivid_fields(sample)
rec = egoflow.read_recording(sample)
frames = len(rec["frame_t_s"])


def python_loop(single):
    feed_like_replay(egoflow.EgoMotionEstimator(cam, single_precision=single), rec, fields)


with tempfile.TemporaryDirectory() as d:
    out = os.path.join(d, "est.csv")
    cli = median_s(lambda: subprocess.run([tool, "replay", sample, "-q", "-o", out], check=True, capture_output=True))
py_replay = median_s(lambda: egoflow.replay(sample))
print(f"replay of the sample ({frames} frames): egoflow.replay {1e3 * py_replay:.1f} ms, "
      f"CLI {1e3 * cli:.1f} ms ({py_replay / cli:.2f}x)")
for single in (False, True):
    loop = median_s(lambda: python_loop(single))
    cxx = median_s(lambda: egoflow.replay(sample, single_precision=single))
    per_py, per_cxx = 1e6 * loop / (frames - 1), 1e6 * cxx / (frames - 1)
    print(f"{'float ' if single else 'double'}: Python loop of add_*/update {per_py:.1f} us/frame, "
          f"C++ pipeline (egoflow.replay) {per_cxx:.1f} us/frame: {per_py - per_cxx:+.1f} us per call ({per_py / per_cxx:.2f}x)")
