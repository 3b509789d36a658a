"""plotlib.py — what the plotting scripts share: one-line errors, checked CSV reads, matplotlib, atomic PNGs."""
import csv
import math
import os
import sys

PROG = os.path.basename(sys.argv[0])


def fail(msg):
    print(f"{PROG}: {msg}", file=sys.stderr)
    sys.exit(1)


def read_csv(path, what="a jwm output directory"):
    if not os.path.isfile(path):
        fail(f"{path}: missing (expected {what})")
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def num(row, key, path, lo=-math.inf):
    try:
        v = float(row[key])
    except (KeyError, ValueError):
        fail(f"{path}: column '{key}' missing or not a number")
    if not math.isfinite(v) or v < lo:
        fail(f"{path}: column '{key}' = {row[key]}: expected a finite value" + (f" >= {lo:g}" if lo > -math.inf else ""))
    return v


def pyplot():
    try:
        import matplotlib
    except ImportError:
        fail("matplotlib is missing (apt-get install python3-matplotlib)")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_png(plt, fig, path):
    """Written under a temporary name and renamed when whole: no half-written plot under the real name."""
    fig.tight_layout()
    fig.savefig(path + ".partial.png", dpi=110)
    plt.close(fig)
    os.replace(path + ".partial.png", path)
