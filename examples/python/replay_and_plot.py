"""Example — a flight analysed in Python: replay a recording, score it, plot it.

    PYTHONPATH=build/python python3 examples/python/replay_and_plot.py data/sample out.png

egoflow.replay returns the estimate CSV's columns as NumPy arrays (the same values as
`egoflow replay --output`); egoflow.score compares them with the recording's truth.csv."""
import sys

import numpy as np

import egoflow

rec, png = sys.argv[1], sys.argv[2]
est = egoflow.replay(rec, source="vectors")  # or "h264", "frames"; the GIL is released meanwhile
score = egoflow.score(rec, est)
print(f"{score['valid']}/{score['pairs']} valid, mean velocity error {score['mean_velocity_error_mps']:.4f} m/s, "
      f"final position error {score['final_position_error_pct']:.2f} %")

truth = egoflow.read_recording(rec)["truth"]
speed = np.hypot(est["vx_mps"], est["vy_mps"])

import matplotlib  # noqa: E402  (after the numbers: the plot is optional)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
a.plot(truth["x_m"] - truth["x_m"][0], truth["y_m"] - truth["y_m"][0], label="truth")
a.plot(est["x_m"], est["y_m"], label="egoflow")
a.set_aspect("equal")
a.set_xlabel("x (m)")
a.set_ylabel("y (m)")
a.legend()
b.plot(est["t_s"], speed)
b.set_xlabel("t (s)")
b.set_ylabel("speed (m/s)")
fig.tight_layout()
fig.savefig(png)
print(f"plot written to {png}")
sys.exit(0 if score["valid"] > 0.9 * score["pairs"] else 1)
