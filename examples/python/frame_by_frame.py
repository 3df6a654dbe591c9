"""Example — the estimator frame by frame from Python, as a live program would drive it.

    PYTHONPATH=build/python python3 examples/python/frame_by_frame.py data/sample

Reads a recording (camera.yaml, frames.pts, vectors.bin in the Pi's raspivid -x layout, the sensor
CSVs) and feeds egoflow.EgoMotionEstimator in time order: before each frame the gyro up to
egoflow.GYRO_LEAD_S (20 ms) past it (its samples must cover the interval), attitude and range up to
the frame. That is what
egoflow.replay does in C++, so the estimates are the same."""
import os
import sys

import numpy as np

import egoflow


def raspivid_fields(rec_dir):
    """vectors.bin as (fields, rows, cols + 1) raspivid records, and the camera."""
    cam = egoflow.Camera.from_yaml(os.path.join(rec_dir, "camera.yaml"))
    rows, cols = (cam.height_px + 15) // 16, (cam.width_px + 15) // 16 + 1
    f = np.fromfile(os.path.join(rec_dir, "vectors.bin"), dtype=egoflow.raspivid_dtype)
    return cam, f.reshape(-1, rows, cols)


def feed_like_replay(est, rec, fields, field_of=lambda f: f):
    """One estimate per frame pair: rec is egoflow.read_recording()'s dict, fields[k] the field of
    frame k + 1 (the first frame has none); field_of turns a field into what update() takes."""
    g, a, r = rec["gyro"], rec["attitude"], rec["range"]
    gi = ai = ri = 0
    out = []
    for k, t in enumerate(rec["frame_t_s"][: len(fields) + 1]):
        gj = np.searchsorted(g["t_s"], t + egoflow.GYRO_LEAD_S, side="right")
        est.add_gyro(g["t_s"][gi:gj], g["wx_rps"][gi:gj], g["wy_rps"][gi:gj], g["wz_rps"][gi:gj])
        aj = np.searchsorted(a["t_s"], t, side="right")
        est.add_attitude(a["t_s"][ai:aj], a["roll_rad"][ai:aj], a["pitch_rad"][ai:aj])
        rj = np.searchsorted(r["t_s"], t, side="right")
        est.add_range(r["t_s"][ri:rj], r["range_m"][ri:rj])
        gi, ai, ri = gj, aj, rj
        if k == 0:
            est.update(t, None, reason="first_frame")
        else:
            out.append(est.update(t, field_of(fields[k - 1])))
    return out


if __name__ == "__main__":
    rec_dir = sys.argv[1]
    cam, fields = raspivid_fields(rec_dir)
    est = egoflow.EgoMotionEstimator(cam, single_precision=True)  # as on the Pi
    estimates = feed_like_replay(est, egoflow.read_recording(rec_dir), fields)
    valid = sum(e["valid"] for e in estimates)
    speed = np.array([np.hypot(e["vx_mps"], e["vy_mps"]) for e in estimates])
    print(f"{valid}/{len(estimates)} valid, mean speed {speed.mean():.3f} m/s, "
          f"final position ({estimates[-1]['x_m']:.2f}, {estimates[-1]['y_m']:.2f}) m")
