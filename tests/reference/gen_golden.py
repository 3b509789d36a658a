"""gen_golden.py — writes the golden files the C++ tests compare against (deterministic, re-runnable).

  /usr/bin/python3 tests/reference/gen_golden.py [--out tests/golden]

Writes tests/golden/predictor_<variant>.safetensors (5 variants) and tests/golden/layers.safetensors.
Everything is computed in float64 with a fixed seed and one thread (so re-running gives identical bytes).
Parameters and inputs are drawn, then rounded to float32-representable values, and stored as "F32"
(lossless): a float32 C++ run sees bit-identical weights. Outputs and gradients are stored as "F64".
The safetensors writer (tools/safetensors_io.py) is hand-written (struct + json; Debian has no `safetensors`
package), which also makes these files an interop test of the C++ reader (tests/model/test_safetensors.cpp).
"""
import argparse
import json
import math
import os
import sys

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
from safetensors_io import read_safetensors, write_safetensors  # noqa: E402
from predictor_ref import (Config, PredictorRef, attention_core, frame_causal_mask, rope_apply,  # noqa: E402
                           rope_dims)

B, T = 2, 3
BASE = dict(encoder_dim=20, embed_dim=24, depth=2, heads=2, mlp_hidden=40, frames=T, grid_h=2, grid_w=3,
            action_dim=4, action_embed_dim=4, proprio_dim=3, ln_eps=1e-6)
VARIANT_CFGS = {
    # Qe=4 → D=28, Dh=14: 4/4/4 rotated + 2 unrotated channels per head
    "adaln": dict(proprio="feature", proprio_embed_dim=4),
    # proprio token: Qe = D = 24, C = 1
    "adaln_zero": dict(proprio="token", proprio_embed_dim=24),
    # D = 24 + 4 + 4 = 32; eps 1e-5 (DINO-WM's) so a hard-coded eps shows up in the double-precision compare
    "feature_sincos": dict(proprio="feature", proprio_embed_dim=4, ln_eps=1e-5),
    # no proprio, D = 24 + 4 = 28
    "feature_rope": dict(proprio="none", proprio_embed_dim=4),
    # action token + proprio token (C = 2), D = 24
    "sequence_rope": dict(proprio="token", proprio_embed_dim=24),
}


# ---------------------------------------------------------------------------------------------

def f32_exact(t):
    """Round to the nearest float32 and back: values a float32 C++ run holds exactly."""
    return t.float().double()


def randomize(model, g):
    """Random non-trivial parameters (not the init), so every path carries signal."""
    with torch.no_grad():
        for name, p in model.named_parameters():
            if ".norm" in name or name.startswith("predictor_norm"):
                base = 1.0 if name.endswith("weight") else 0.0
                p.copy_(base + 0.1 * torch.randn(p.shape, generator=g, dtype=torch.float64))
            elif name.endswith("bias"):
                p.copy_(0.1 * torch.randn(p.shape, generator=g, dtype=torch.float64))
            else:
                p.copy_(0.2 * torch.randn(p.shape, generator=g, dtype=torch.float64))
            p.copy_(f32_exact(p))


def gen_predictor(variant, seed, out_dir):
    cfg = Config(variant=variant, **{**BASE, **VARIANT_CFGS[variant]})
    g = torch.Generator().manual_seed(seed)
    model = PredictorRef(cfg).double()
    randomize(model, g)
    z = f32_exact(torch.randn(B, T, cfg.N, cfg.E, generator=g, dtype=torch.float64)).requires_grad_()
    a = f32_exact(torch.randn(B, T, cfg.action_dim, generator=g, dtype=torch.float64)).requires_grad_()
    q = f32_exact(torch.randn(B, T, cfg.proprio_dim, generator=g, dtype=torch.float64)).requires_grad_()
    loss, vis, prop = model.loss(z, a, q)
    model.zero_grad()
    loss.backward()

    entries = [(n, p, "F32") for n, p in model.named_parameters()]
    entries += [("input.z", z, "F32"), ("input.a", a, "F32"), ("input.q", q, "F32")]
    entries += [("output.vis", vis, "F64")]
    if prop is not None:
        entries += [("output.prop", prop, "F64")]
    entries += [("output.loss", loss.reshape(1), "F64")]
    entries += [("grad." + n, p.grad, "F64") for n, p in model.named_parameters()]
    entries += [("grad_input.z", z.grad, "F64"), ("grad_input.a", a.grad, "F64")]
    # q reaches the loss only through the proprio encoder (input and target); with proprio none its grad is 0
    entries += [("grad_input.q", q.grad if q.grad is not None else torch.zeros_like(q), "F64")]
    meta = {"config": cfg.to_json(), "variant": variant, "B": str(B), "T": str(T),
            "generator": "tests/reference/gen_golden.py", "torch": torch.__version__}
    path = os.path.join(out_dir, f"predictor_{variant}.safetensors")
    write_safetensors(path, entries, meta)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"{path}: D={cfg.D} Dh={cfg.Dh} C={cfg.C} params={n_params} loss={loss.item():.6f} "
          f"bytes={os.path.getsize(path)}")
    return path


# ---------------------------------------------------------------------------------------------
# per-layer cases

def rope_loop(x, T_, C, GH, GW):
    """Independent scalar-loop RoPE straight from docs/predictor.md §6, to cross-check rope_apply."""
    Bx, H, L, Dh = x.shape
    d = rope_dims(Dh)
    S = C + GH * GW
    y = x.clone()
    for l in range(L):
        t, s = l // S, l % S
        if s < C:
            slices = [(0, t)]
        else:
            n = s - C
            slices = [(0, t), (d, n // GW), (2 * d, (n % GW) * GH / GW)]
        for start, p in slices:
            for k in range(d):
                w = 10000.0 ** (-(k % (d // 2)) / (d / 2))
                xs = x[:, :, l, start:start + d]
                yk = -xs[:, :, k + 1] if k % 2 == 0 else xs[:, :, k - 1]
                y[:, :, l, start + k] = xs[:, :, k] * math.cos(p * w) + yk * math.sin(p * w)
    return y


def gen_layers(seed, out_dir):
    g = torch.Generator().manual_seed(seed)

    def rnd(*shape, scale=1.0):
        return f32_exact(scale * torch.randn(*shape, generator=g, dtype=torch.float64)).requires_grad_()

    entries, dims = [], {}

    def case(prefix, inputs, fn, extra_in=()):
        """inputs: dict name → leaf tensor; fn(**inputs) → y. Stores inputs (F32), y, dy, d<input> (F64)."""
        y = fn(**inputs)
        dy = f32_exact(torch.randn(y.shape, generator=g, dtype=torch.float64))
        grads = torch.autograd.grad(y, list(inputs.values()), dy)
        for n, t in inputs.items():
            entries.append((f"{prefix}.{n}", t, "F32"))
        for n, t in extra_in:
            entries.append((f"{prefix}.{n}", t, "F64"))
        entries.append((f"{prefix}.{'out' if prefix.startswith('attention') else 'y'}", y, "F64"))
        entries.append((f"{prefix}.{'dout' if prefix.startswith('attention') else 'dy'}", dy, "F32"))
        for (n, _), gr in zip(inputs.items(), grads):
            entries.append((f"{prefix}.d{n}", gr, "F64"))

    case("linear", {"x": rnd(5, 7), "w": rnd(6, 7, scale=0.5), "b": rnd(6, scale=0.3)},
         lambda x, w, b: F.linear(x, w, b))
    dims["linear"] = {"M": 5, "I": 7, "O": 6}

    eps = 1e-6
    case("layernorm", {"x": rnd(5, 9, scale=2.0), "w": f32_exact(1 + 0.3 * torch.randn(9, generator=g,
                                                                                        dtype=torch.float64)).requires_grad_(),
                       "b": rnd(9, scale=0.3)},
         lambda x, w, b: F.layer_norm(x, (9,), w, b, eps), extra_in=[("eps", torch.tensor([eps]))])
    dims["layernorm"] = {"M": 5, "C": 9, "eps": eps}

    case("gelu", {"x": rnd(50, scale=2.0)}, lambda x: F.gelu(x))
    case("silu", {"x": rnd(50, scale=2.0)}, lambda x: F.silu(x))
    dims["gelu"] = dims["silu"] = {"n": 50}

    Ba, Ha, Ta, Sa, Dha = 2, 2, 3, 4, 5
    La = Ta * Sa
    mask = frame_causal_mask(Ta, Sa)
    case("attention", {"q": rnd(Ba, Ha, La, Dha), "k": rnd(Ba, Ha, La, Dha), "v": rnd(Ba, Ha, La, Dha)},
         lambda q, k, v: attention_core(q, k, v, mask))
    case("attention_full", {"q": rnd(Ba, Ha, La, Dha), "k": rnd(Ba, Ha, La, Dha), "v": rnd(Ba, Ha, La, Dha)},
         lambda q, k, v: attention_core(q, k, v, None))
    dims["attention"] = dims["attention_full"] = {"B": Ba, "H": Ha, "T": Ta, "S": Sa, "L": La, "Dh": Dha,
                                                  "out": "(B, L, H*Dh) heads merged [b, l, h*Dh + j]"}
    dims["attention"]["causal"], dims["attention_full"]["causal"] = True, False

    Br, Hr, Tr, Cr, GHr, GWr, Dhr = 2, 2, 2, 1, 2, 3, 14
    Lr = Tr * (Cr + GHr * GWr)
    xr = rnd(Br, Hr, Lr, Dhr)
    yr_loop = rope_loop(xr.detach(), Tr, Cr, GHr, GWr)
    yr = rope_apply(xr, Tr, Cr, GHr, GWr)
    err = (yr - yr_loop).abs().max().item()
    assert err < 1e-13, f"rope_apply disagrees with the scalar-loop formula: {err}"
    case("rope", {"x": xr}, lambda x: rope_apply(x, Tr, Cr, GHr, GWr))
    dims["rope"] = {"B": Br, "H": Hr, "T": Tr, "C": Cr, "GH": GHr, "GW": GWr, "S": Cr + GHr * GWr, "L": Lr,
                    "Dh": Dhr, "d": rope_dims(Dhr)}

    # interop: the same values in every float dtype torch writes; exactly representable in F16 and BF16
    vals = torch.tensor([[1.0, -2.0, 0.5, 0.0], [3.140625, -123.5, 2.0 ** -14, 96.0]], dtype=torch.float64)
    entries += [("interop.f64", vals, "F64"), ("interop.f32", vals, "F32"), ("interop.f16", vals.half(), "F16"),
                ("interop.bf16", vals, "BF16"), ("interop.i64", torch.tensor([-3, 0, 1 << 40]), "I64")]

    meta = {"dims": json.dumps(dims, sort_keys=True), "generator": "tests/reference/gen_golden.py",
            "torch": torch.__version__}
    path = os.path.join(out_dir, "layers.safetensors")
    write_safetensors(path, entries, meta)
    print(f"{path}: {len(entries)} tensors, bytes={os.path.getsize(path)}")
    return path


def self_check(path):
    """Reads a written file back with the independent reader and checks a few invariants."""
    tensors, meta = read_safetensors(path)
    assert meta, path
    for n, t in tensors.items():
        assert torch.isfinite(t).all(), f"{path}: {n} not finite"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--out", default=os.path.normpath(os.path.join(here, "..", "golden")))
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    torch.set_num_threads(1)  # reductions in one fixed order → identical bytes on every run
    paths = [gen_predictor(v, 1000 + i, args.out) for i, v in enumerate(VARIANT_CFGS)]
    paths.append(gen_layers(77, args.out))
    for p in paths:
        self_check(p)


if __name__ == "__main__":
    main()
