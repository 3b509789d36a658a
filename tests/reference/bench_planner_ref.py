"""bench_planner_ref.py — times the PyTorch reference of one CEM iteration's unroll (tests/reference/unroll_ref.py on
predictor_ref.PredictorRef, float32, torch.no_grad): K candidates, H model steps, sliding window W, the predicted visual
tokens and per-token proprio embeddings fed back — EncPredWM.unroll on the same architecture as the C++ bench.

  /usr/bin/python3 tests/reference/bench_planner_ref.py --K 4 --H 6 --W 2 --grid 16 16 --E 384 --P 384 --depth 6 \
      --heads 16 --mlp-hidden 1600 --A 10 --Q 2 --Qe 16 --threads 2

A warm-up unroll of min(H, W) steps first (as the C++ side), then one timed unroll of H steps. Prints ONE JSON line
{"s", "torch", "threads", "blas", ...} on stdout. OpenBLAS environment handled as in bench_predictor_ref.py.
"""
import argparse
import json
import os
import re
import sys
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="adaln")
    ap.add_argument("--K", type=int, default=4)
    ap.add_argument("--H", type=int, default=6)
    ap.add_argument("--W", type=int, default=2)
    ap.add_argument("--grid", type=int, nargs=2, default=[16, 16])
    ap.add_argument("--E", type=int, default=384)
    ap.add_argument("--P", type=int, default=384)
    ap.add_argument("--depth", type=int, default=6)
    ap.add_argument("--heads", type=int, default=16)
    ap.add_argument("--mlp-hidden", type=int, default=1600)
    ap.add_argument("--A", type=int, default=10)
    ap.add_argument("--Q", type=int, default=2)
    ap.add_argument("--Qe", type=int, default=16)
    ap.add_argument("--proprio", default="feature", choices=["none", "feature", "token"])
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    if min(a.K, a.H, a.W, a.threads) < 1:
        ap.error("K, H, W, threads must be >= 1")
    for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"):
        os.environ.pop(k, None)
    os.environ["OPENBLAS_NUM_THREADS"] = os.environ["OMP_NUM_THREADS"] = str(a.threads)
    import torch

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from predictor_ref import Config, PredictorRef, init_official
    from unroll_ref import unroll

    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    cfg = Config(variant=a.variant, encoder_dim=a.E, embed_dim=a.P, depth=a.depth, heads=a.heads,
                 mlp_hidden=a.mlp_hidden, frames=max(a.W + 1, 2), grid_h=a.grid[0], grid_w=a.grid[1], action_dim=a.A,
                 proprio=a.proprio, proprio_dim=a.Q, proprio_embed_dim=a.Qe)
    model = init_official(PredictorRef(cfg).float()).eval()
    ctx_vis = torch.randn(a.K, cfg.N, cfg.E)
    ctx_prop = None
    if cfg.proprio == "feature":
        ctx_prop = torch.randn(a.K, cfg.N, cfg.Qe)
    elif cfg.proprio == "token":
        ctx_prop = torch.randn(a.K, cfg.D)
    actions = torch.randn(a.K, a.H, a.A)
    with torch.no_grad():
        unroll(model, ctx_vis, ctx_prop, actions[:, :min(a.H, a.W)], a.W)
        t0 = time.perf_counter()
        unroll(model, ctx_vis, ctx_prop, actions, a.W)
        dt = time.perf_counter() - t0
    m = re.search(r"BLAS_INFO=([^,\s]+)", torch.__config__.show())
    print(json.dumps({"s": dt, "torch": torch.__version__, "threads": torch.get_num_threads(),
                      "blas": m.group(1) if m else "unknown", "K": a.K, "H": a.H, "W": a.W, "D": cfg.D,
                      "N": cfg.N, "depth": a.depth}))


if __name__ == "__main__":
    main()
