"""unroll_ref.py — PyTorch reference of the planning unroll (EncPredWM.unroll, jepa-wms-code.md §1.7) and the
golden file for tests/eval/plan/test_unroll.cpp.

The unroll: context frame 0 (visual tokens + per-token proprio embedding); for h = 0..L-1 run the predictor on the
last min(W, h+1) frames and their actions, append the LAST output frame (visual and proprio, unmodified) as frame
h+1. `forward_tok` is PredictorRef.forward with the proprio given as per-token embeddings (the proprio encoder
skipped), exactly how predicted proprio is fed back.

  /usr/bin/python3 tests/reference/unroll_ref.py      # writes tests/golden/unroll_<variant>.safetensors

Golden content (float64 compute; parameters/inputs rounded to float32): weights, input.ctx_vis (N, E), input.ctx_q
(Q) raw proprio, input.actions (S, L, A), W; output.seq_vis (S, L+1, N, E), output.seq_prop (S, L+1, Pq);
input.cv / input.cp: coefficients of a linear cost c_s = Σ cv·seq_vis[s, 1:] + Σ cp·seq_prop[s, 1:];
output.grad_actions (S, L, A) = d c_s / d actions[s] by autograd through the whole unroll.
"""
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from predictor_ref import Config, PredictorRef  # noqa: E402


def encode_proprio_tok(model, q):
    """raw (B, Q) proprio → per-token embedding (B, N, Qe) [feature] / (B, D) [token] / None."""
    c = model.cfg
    if c.proprio == "none":
        return None
    qe = model.proprio_encoder(q[:, None, :])[:, 0]  # (B, Qe)
    return qe[:, None, :].expand(q.shape[0], c.N, c.Qe) if c.proprio == "feature" else qe


def unroll(model, ctx_vis, ctx_prop, actions, W):
    """ctx_vis (S, N, E), ctx_prop (S, N, Qe)/(S, D)/None, actions (S, L, A) → lists of frames (L+1 each)."""
    vis, prop = [ctx_vis], [ctx_prop]
    L = actions.shape[1]
    for h in range(L):
        T = min(W, h + 1)
        f0 = h + 1 - T
        z = torch.stack(vis[f0:h + 1], dim=1)
        q = torch.stack(prop[f0:h + 1], dim=1) if ctx_prop is not None else None
        v, p = model.forward_qe(z, actions[:, f0:h + 1], q)
        vis.append(v[:, -1])
        prop.append(p[:, -1] if p is not None else None)
    return vis, prop


def main():
    from gen_golden import f32_exact, randomize, write_safetensors

    out_dir = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "golden")
    base = dict(encoder_dim=20, embed_dim=24, depth=2, heads=2, mlp_hidden=40, frames=3, grid_h=2, grid_w=3,
                action_dim=4, action_embed_dim=4, proprio_dim=3, ln_eps=1e-6)
    cases = {"adaln": dict(proprio="feature", proprio_embed_dim=4),
             "sequence_rope": dict(proprio="token", proprio_embed_dim=24)}
    S, L, W = 3, 4, 2
    for i, (variant, extra) in enumerate(cases.items()):
        cfg = Config(variant=variant, **{**base, **extra})
        g = torch.Generator().manual_seed(500 + i)
        model = PredictorRef(cfg).double()
        randomize(model, g)
        # weights 0.2-scale random make the unroll blow up over steps; shrink so values stay O(1)
        with torch.no_grad():
            for n, p in model.named_parameters():
                if "weight" in n and ".norm" not in n and not n.startswith("predictor_norm"):
                    p.copy_(f32_exact(p * 0.5))
        ctx_vis = f32_exact(torch.randn(cfg.N, cfg.E, generator=g, dtype=torch.float64))
        ctx_q = f32_exact(torch.randn(cfg.proprio_dim, generator=g, dtype=torch.float64))
        actions = f32_exact(torch.randn(S, L, cfg.action_dim, generator=g, dtype=torch.float64)).requires_grad_()
        ctx_prop = encode_proprio_tok(model, ctx_q[None, :])
        vis, prop = unroll(model, ctx_vis[None].expand(S, cfg.N, cfg.E), ctx_prop.expand(S, *ctx_prop.shape[1:]),
                           actions, W)
        seq_v = torch.stack(vis, dim=1)  # (S, L+1, N, E)
        seq_p = torch.stack(prop, dim=1).reshape(S, L + 1, -1)  # (S, L+1, Pq)
        cv = f32_exact(torch.randn(L, cfg.N, cfg.E, generator=g, dtype=torch.float64))
        cp = f32_exact(torch.randn(L, seq_p.shape[-1], generator=g, dtype=torch.float64))
        cost = (seq_v[:, 1:] * cv).sum() + (seq_p[:, 1:] * cp).sum()  # Σ over candidates: grads stay per candidate
        cost.backward()
        entries = [(n, p, "F32") for n, p in model.named_parameters()]
        entries += [("input.ctx_vis", ctx_vis, "F32"), ("input.ctx_q", ctx_q, "F32"),
                    ("input.actions", actions.detach(), "F32"), ("input.cv", cv, "F32"), ("input.cp", cp, "F32"),
                    ("output.seq_vis", seq_v.detach(), "F64"), ("output.seq_prop", seq_p.detach(), "F64"),
                    ("output.ctx_prop", ctx_prop[0].detach().reshape(-1), "F64"),
                    ("output.grad_actions", actions.grad, "F64")]
        meta = {"config": cfg.to_json(), "variant": variant, "S": str(S), "L": str(L), "W": str(W),
                "generator": "tests/reference/unroll_ref.py", "torch": torch.__version__}
        path = os.path.normpath(os.path.join(out_dir, f"unroll_{variant}.safetensors"))
        write_safetensors(path, entries, meta)
        print(f"{path}: |seq_vis| max {seq_v.abs().max().item():.3f}, |grad| max {actions.grad.abs().max().item():.3f}")


if __name__ == "__main__":
    main()
