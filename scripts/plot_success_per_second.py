#!/usr/bin/env python3
"""plot_success_per_second.py — success against planning time per replan, one point per model.

  python3 scripts/plot_success_per_second.py --out curve.png LABEL=EVAL_DIR[:TIMING_DIR] ...

EVAL_DIR is a `jwm eval --out` directory: its eval.csv gives the success rate and its standard error. The replan
time is the median of plan_seconds / replans over the episodes of TIMING_DIR/episodes.csv (default EVAL_DIR), so
the time can come from a run on a quiet machine with one process while the success comes from a larger
evaluation spread over ranks. Prints a Markdown table of the points (the PNG's data) on stdout.
Exits non-zero with one line naming the file when an input is missing or malformed.
"""
import argparse
import os
import statistics

from plotlib import fail, num, pyplot, read_csv, save_png

EVAL_DIR = "a `jwm eval --out` directory"


def rows(path):
    r = read_csv(path, EVAL_DIR)
    if not r:
        fail(f"{path}: no rows")
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("points", nargs="+", metavar="LABEL=EVAL_DIR[:TIMING_DIR]")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--title", default="Wall: success vs planning time (CEM L2, paper budget)")
    a = ap.parse_args()
    pts = []
    for spec in a.points:
        if "=" not in spec:
            fail(f"'{spec}': expected LABEL=EVAL_DIR[:TIMING_DIR]")
        label, dirs = spec.rsplit("=", 1)  # the directories hold no "=", a label may
        ev, _, tm = dirs.partition(":")
        epath = os.path.join(ev, "eval.csv")
        e = rows(epath)[0]
        tpath = os.path.join(tm or ev, "episodes.csv")
        per = [num(r, "plan_seconds", tpath, 0) / max(1.0, num(r, "replans", tpath, 0)) for r in rows(tpath)]
        pts.append((label, statistics.median(per), 100 * num(e, "episode_success", epath, 0),
                    100 * num(e, "episode_success_se", epath, 0), int(num(e, "episodes", epath, 0)), len(per)))
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, t, s, se, n, _ in pts:
        ax.errorbar([t], [s], yerr=[se], fmt="o", capsize=3, label=f"{label} ({n} ep.)")
    ax.set_xscale("log")
    ax.set_xlabel("seconds per replan (median)")
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 100)
    ax.set_title(a.title)
    ax.legend(fontsize=8, loc="lower right")
    save_png(plt, fig, a.out)
    print("| model | s per replan (median) | success | episodes |")
    print("|---|---|---|---|")
    for label, t, s, se, n, nt in pts:
        print(f"| {label} | {t:.2f} (of {nt}) | {s:.1f} % ± {se:.1f} | {n} |")


if __name__ == "__main__":
    main()
