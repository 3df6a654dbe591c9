#!/usr/bin/env python3
"""Draw `egoflow limits --plot`: minimum and maximum detectable velocity against height for each
motion source (the paper's Fig. 3), from the CSV the tool writes."""
import argparse
import csv

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("csv")
    ap.add_argument("png")
    ap.add_argument("--title", default="")
    a = ap.parse_args()
    with open(a.csv, newline="") as f:
        rows = list(csv.reader(f))
    head, data = rows[0], [[float(x) for x in r] for r in rows[1:]]
    h = [r[0] for r in data]
    fig, ax = plt.subplots(figsize=(7.5, 4.8), dpi=90)
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    for i in range((len(head) - 1) // 2):
        name = head[1 + 2 * i][: -len(" min")]
        lo = [r[1 + 2 * i] for r in data]
        hi = [r[2 + 2 * i] for r in data]
        c = colours[i % len(colours)]
        ax.fill_between(h, lo, hi, color=c, alpha=0.12)
        ax.plot(h, lo, color=c, lw=1.5, ls="--")
        ax.plot(h, hi, color=c, lw=3.0 - 0.8 * i, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("height above ground (m)")
    ax.set_ylabel("velocity (m/s)")
    ax.set_title("Detectable velocity against height" + (f" ({a.title})" if a.title else "") +
                 "\nsolid: maximum (vector range), dashed: minimum (resolution)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(a.png)


if __name__ == "__main__":
    main()
