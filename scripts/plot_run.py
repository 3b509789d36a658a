#!/usr/bin/env python3
"""plot_run.py — the demo's plots, from what `jwm train` and `jwm eval` write (no other state).

  python3 scripts/plot_run.py RUN_DIR [--eval EVAL_DIR] [--out DIR]

Writes into --out (default RUN_DIR/plots):
  loss.png          training loss per step (total, teacher-forcing visual, rollout visual), from train.jsonl
  val_rollout.png   validation L2 embedding error per unroll step of the last validation, against the
                    copy-last-frame baseline and the noisy-action variant, from val.jsonl
  success.png       planning success per epoch with its standard error, from RUN_DIR/eval/epochs.csv (the
                    evaluation ranks beside training) and EVAL_DIR/eval.csv (the final evaluation), if present
Exits non-zero with one line naming the file when an input is missing or malformed.
"""
import argparse
import json
import os

from plotlib import fail, num, pyplot, read_csv, save_png


def read_jsonl(path):
    if not os.path.isfile(path):
        fail(f"{path}: missing (expected a jwm run directory)")
    rows = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as e:
                fail(f"{path}:{n}: not a JSON line ({e.msg})")
    if not rows:
        fail(f"{path}: empty")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir")
    ap.add_argument("--eval", dest="eval_dir", default=None, help="a `jwm eval --out` directory (its eval.csv)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    plt = pyplot()

    out = a.out or os.path.join(a.run_dir, "plots")
    os.makedirs(out, exist_ok=True)
    written = []

    def save(fig, name):
        p = os.path.join(out, name)
        save_png(plt, fig, p)
        written.append(p)

    # --- training loss
    tpath = os.path.join(a.run_dir, "train.jsonl")
    tr = read_jsonl(tpath)
    steps, series = [], {"total": [], "tf_visual": [], "roll_visual": []}
    for r in tr:
        try:
            steps.append(int(r["step"]))
            loss = r["loss"]
            series["total"].append(float(loss["total"]))
            series["tf_visual"].append(float(loss["tf_visual"]))
            rv = loss.get("roll_visual") or []
            series["roll_visual"].append(float(sum(rv) / len(rv)) if rv else float("nan"))
        except (KeyError, TypeError, ValueError):
            fail(f"{tpath}: a line without step/loss.total/loss.tf_visual")
    fig, ax = plt.subplots(figsize=(6.4, 4))
    w = max(1, len(steps) // 200)  # running mean over ~0.5 % of the run: the per-batch loss is noisy
    for k, v in series.items():
        cs = [0.0]
        for x in v:
            cs.append(cs[-1] + x)
        sm = [(cs[i + 1] - cs[max(0, i - w + 1)]) / (i + 1 - max(0, i - w + 1)) for i in range(len(v))]
        ax.plot(steps, sm, label=k.replace("_", " "))
    ax.set_yscale("log")
    ax.set_xlabel("optimizer step")
    ax.set_ylabel(f"loss (running mean of {w})")
    ax.set_title("training loss")
    ax.legend()
    save(fig, "loss.png")

    # --- validation rollout error per unroll step
    vpath = os.path.join(a.run_dir, "val.jsonl")
    va = read_jsonl(vpath)
    last = va[-1]
    for k in ("l2", "copy_l2"):
        if not isinstance(last.get(k), list) or not last[k]:
            fail(f"{vpath}: last line has no list '{k}'")
    ks = list(range(1, len(last["l2"]) + 1))
    fig, ax = plt.subplots(figsize=(6.4, 4))
    ax.plot(ks, last["l2"], "o-", label="predictor")
    if isinstance(last.get("noisy_l2"), list) and last["noisy_l2"]:
        ax.plot(ks, last["noisy_l2"], "s--", label="predictor, noisy actions")
    ax.plot(ks, last["copy_l2"], "x:", label="copy last context frame")
    ax.set_xlabel("unroll step")
    ax.set_ylabel("L2 embedding error")
    ax.set_title(f"validation rollout (step {last.get('step', '?')}, {last.get('samples', '?')} samples)")
    ax.legend()
    save(fig, "val_rollout.png")

    # --- success per epoch
    pts = []
    epath = os.path.join(a.run_dir, "eval", "epochs.csv")
    if os.path.isfile(epath):
        for r in read_csv(epath):
            pts.append((num(r, "epoch", epath), num(r, "episode_success", epath), num(r, "episode_success_se", epath),
                        int(num(r, "episodes", epath)), "beside training"))
    final = None
    if a.eval_dir:
        fpath = os.path.join(a.eval_dir, "eval.csv")
        rows = read_csv(fpath, "a `jwm eval --out` directory")
        if not rows:
            fail(f"{fpath}: no rows")
        cfg = os.path.join(a.run_dir, "epochs.csv")
        last_epoch = len(read_csv(cfg)) if os.path.isfile(cfg) else (pts[-1][0] if pts else 0)
        final = (float(last_epoch), num(rows[0], "episode_success", fpath), num(rows[0], "episode_success_se", fpath),
                 int(num(rows[0], "episodes", fpath)), "final evaluation")
    if pts or final:
        fig, ax = plt.subplots(figsize=(6.4, 4))
        if pts:
            ax.errorbar([p[0] for p in pts], [100 * p[1] for p in pts], yerr=[100 * p[2] for p in pts], fmt="o-",
                        capsize=3, label=f"evaluation ranks ({pts[0][3]} episodes per epoch)")
        if final:
            ax.errorbar([final[0]], [100 * final[1]], yerr=[100 * final[2]], fmt="*", markersize=12, capsize=4,
                        label=f"final: {100 * final[1]:.1f} % ± {100 * final[2]:.1f} of {final[3]} episodes")
        ax.set_ylim(0, 100)
        ax.set_xlabel("epoch")
        ax.set_ylabel("success (%)")
        ax.set_title("planning success (CEM L2)")
        ax.legend(loc="lower right")
        save(fig, "success.png")
    for p in written:
        print(p)


if __name__ == "__main__":
    main()
