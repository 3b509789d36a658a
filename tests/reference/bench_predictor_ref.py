"""bench_predictor_ref.py — times the PyTorch reference predictor (tests/reference/predictor_ref.py) in float32.

  /usr/bin/python3 tests/reference/bench_predictor_ref.py --variant adaln --B 8 --T 4 --grid 16 16 \
      --E 384 --P 384 --depth 6 --heads 16 --mlp-hidden 1600 --A 10 --Q 2 --Qe 16 \
      --mode train --iters 1 --warmup 0 --threads 2

mode train: one step = zero_grad + forward + loss + backward + torch.optim.AdamW step (decay groups of
the reference's init_opt). mode infer: one forward under torch.no_grad(). Prints ONE JSON line
{"mode", "ms" (median over --iters), "torch", "threads", "blas", ...} on stdout; progress on stderr.

For an honest number Debian's torch should run on OpenBLAS (libopenblas0-pthread): before torch is
imported this script unsets OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE (unless --keep-openblas-env) and sets
OPENBLAS_NUM_THREADS / OMP_NUM_THREADS to --threads, so the BLAS pool matches torch's.
"""
import argparse
import json
import os
import re
import statistics
import sys
import time


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="adaln",
                    choices=["adaln", "adaln_zero", "feature_sincos", "feature_rope", "sequence_rope"])
    ap.add_argument("--B", type=int, default=8)
    ap.add_argument("--T", type=int, default=4)
    ap.add_argument("--grid", type=int, nargs=2, default=[16, 16], metavar=("GH", "GW"))
    ap.add_argument("--E", type=int, default=384, help="encoder width")
    ap.add_argument("--P", type=int, default=384, help="predictor_embed width")
    ap.add_argument("--depth", type=int, default=6)
    ap.add_argument("--heads", type=int, default=16)
    ap.add_argument("--mlp-hidden", type=int, default=1600)
    ap.add_argument("--A", type=int, default=10, help="model action dim")
    ap.add_argument("--Ae", type=int, default=10, help="action embedding width (feature conditioning)")
    ap.add_argument("--Q", type=int, default=2, help="model proprio dim")
    ap.add_argument("--Qe", type=int, default=16, help="proprio embedding width")
    ap.add_argument("--proprio", default="feature", choices=["none", "feature", "token"])
    ap.add_argument("--ln-eps", type=float, default=1e-6)
    ap.add_argument("--mode", default="train", choices=["train", "infer"])
    ap.add_argument("--iters", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--keep-openblas-env", action="store_true",
                    help="do not unset OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE")
    a = ap.parse_args(argv)
    if a.iters < 1 or a.warmup < 0 or a.threads < 1:
        ap.error("need --iters >= 1, --warmup >= 0, --threads >= 1")
    return a


def loaded_blas():
    """Path of the BLAS shared library actually mapped into this process (cheap: /proc/self/maps)."""
    try:
        with open("/proc/self/maps") as f:
            libs = {line.split()[-1] for line in f if "blas" in line.lower() and ".so" in line}
        return sorted(libs)
    except OSError:
        return []


def main(argv=None):
    args = parse_args(argv)
    unset = []
    if not args.keep_openblas_env:
        for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"):
            if os.environ.pop(k, None) is not None:
                unset.append(k)
    os.environ["OPENBLAS_NUM_THREADS"] = str(args.threads)
    os.environ["OMP_NUM_THREADS"] = str(args.threads)

    import torch  # after the environment is final: OpenBLAS reads it when loaded

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from predictor_ref import Config, PredictorRef, decay_groups, init_official

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    try:
        cfg = Config(variant=args.variant, encoder_dim=args.E, embed_dim=args.P, depth=args.depth, heads=args.heads,
                     mlp_hidden=args.mlp_hidden, frames=args.T, grid_h=args.grid[0], grid_w=args.grid[1],
                     action_dim=args.A, action_embed_dim=args.Ae, proprio=args.proprio, proprio_dim=args.Q,
                     proprio_embed_dim=args.Qe, ln_eps=args.ln_eps)
    except ValueError as e:
        sys.exit(f"bench_predictor_ref: bad shape: {e}")
    model = init_official(PredictorRef(cfg).float())
    z = torch.randn(args.B, args.T, cfg.N, cfg.E)
    a = torch.randn(args.B, args.T, args.A)
    q = torch.randn(args.B, args.T, args.Q)
    opt = torch.optim.AdamW(decay_groups(model, 1e-7), lr=5e-4, betas=(0.9, 0.999), eps=1e-8)

    def step():
        if args.mode == "train":
            opt.zero_grad(set_to_none=False)
            loss, _, _ = model.loss(z, a, q)
            loss.backward()
            opt.step()
        else:
            with torch.no_grad():
                model(z, a, q)

    times = []
    total = args.warmup + args.iters
    for i in range(total):
        t0 = time.perf_counter()
        step()
        dt = (time.perf_counter() - t0) * 1e3
        if i >= args.warmup:
            times.append(dt)
        print(f"\rbench_predictor_ref: {args.mode} {i + 1}/{total} last {dt:.1f} ms", end="", file=sys.stderr,
              flush=True)
    print("", file=sys.stderr)

    m = re.search(r"BLAS_INFO=([^,\s]+)", torch.__config__.show())
    blas = m.group(1) if m else "unknown"
    out = {
        "mode": args.mode,
        "ms": statistics.median(times),
        "ms_all": [round(t, 3) for t in times],
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "blas": blas,
        "blas_libs": loaded_blas(),
        "openblas_env_unset": unset,
        "variant": args.variant,
        "B": args.B, "T": args.T, "grid": args.grid, "E": args.E, "P": args.P, "D": cfg.D, "depth": args.depth,
        "heads": args.heads, "mlp_hidden": args.mlp_hidden, "A": args.A, "Q": args.Q, "Qe": args.Qe,
        "proprio": args.proprio, "L": args.T * cfg.S,
        "params": sum(p.numel() for p in model.parameters()),
        "iters": args.iters, "warmup": args.warmup,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
