#!/usr/bin/env python3
"""Plot an egoflow estimate CSV: trajectory (beside truth, start-aligned) and vx, vy, yaw rate and
height against time, invalid frames marked. Called by `egoflow replay --plot`."""
import argparse
import csv
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) if k != "status" else r[k] for r in rows] for k in rows[0].keys()} if rows else {}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("estimates")
    ap.add_argument("png")
    ap.add_argument("--truth")
    a = ap.parse_args()
    e = read(a.estimates)
    t = read(a.truth) if a.truth else None
    fig = plt.figure(figsize=(12, 7), dpi=90)
    gs = fig.add_gridspec(4, 2, width_ratios=[1.1, 1.4])
    ax = fig.add_subplot(gs[:, 0])
    ax.plot(e["x_m"], e["y_m"], label="egoflow", lw=1.5)
    if t:
        y0 = t["yaw_rad"][0]
        c, s = math.cos(y0), math.sin(y0)
        tx = [c * (x - t["x_m"][0]) + s * (y - t["y_m"][0]) for x, y in zip(t["x_m"], t["y_m"])]
        ty = [-s * (x - t["x_m"][0]) + c * (y - t["y_m"][0]) for x, y in zip(t["x_m"], t["y_m"])]
        ax.plot(tx, ty, "k--", label="truth", lw=1)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Integrated trajectory (start-aligned)")
    ax.axis("equal")
    ax.invert_yaxis()
    ax.legend()
    ax.grid(alpha=0.3)
    invalid = [tt for tt, v in zip(e["t_s"], e["valid"]) if v == 0]
    panels = [("vx_mps", "vx (m/s)"), ("vy_mps", "vy (m/s)"), ("yaw_rate_rps", "yaw rate (deg/s)"), ("height_m", "height (m)")]
    truth_series = {}
    if t:
        tt, vx, vy, wr, hh = [], [], [], [], []
        for k in range(1, len(t["t_s"])):
            dt = t["t_s"][k] - t["t_s"][k - 1]
            # The chord in the interval's middle heading, as the estimates are (and egoflow score).
            d = math.remainder(t["yaw_rad"][k] - t["yaw_rad"][k - 1], 2 * math.pi)
            mid = t["yaw_rad"][k - 1] + 0.5 * d
            c, s = math.cos(mid), math.sin(mid)
            dx = (t["x_m"][k] - t["x_m"][k - 1]) / dt
            dy = (t["y_m"][k] - t["y_m"][k - 1]) / dt
            tt.append(t["t_s"][k])
            vx.append(c * dx + s * dy)
            vy.append(-s * dx + c * dy)
            wr.append(math.degrees(d / dt))
            hh.append(t["height_m"][k])
        truth_series = {"vx_mps": vx, "vy_mps": vy, "yaw_rate_rps": wr, "height_m": hh, "t": tt}
    for i, (key, label) in enumerate(panels):
        axp = fig.add_subplot(gs[i, 1])
        vals = e[key] if key != "yaw_rate_rps" else [math.degrees(v) for v in e[key]]
        axp.plot(e["t_s"], vals, lw=1, label="egoflow")
        if truth_series:
            axp.plot(truth_series["t"], truth_series[key], "k--", lw=0.8, label="truth")
        for x in invalid:
            axp.axvline(x, color="r", alpha=0.25, lw=0.8)
        axp.set_ylabel(label)
        axp.grid(alpha=0.3)
        if i == 0:
            axp.legend(loc="upper right", fontsize=8)
            axp.set_title("Velocities in the interval's middle heading" + (" (red: invalid frames)" if invalid else ""))
        if i == len(panels) - 1:
            axp.set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(a.png)


if __name__ == "__main__":
    main()
