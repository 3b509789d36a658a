"""gen_train_golden.py — golden files for the trainer: one full training step and several AdamW steps.

  /usr/bin/python3 tests/reference/gen_train_golden.py [--out tests/golden]

train_step_<case>.safetensors — the objective of jepa-wms-code.md §3.3–3.4 written from the reference's loss
definitions (VideoWM.compute_loss / step_model / rollout), in float64, then clip_grad_norm_(1.0) and one
torch.optim.AdamW step with the reference's parameter groups and the cosine WD schedule stepped once:
  L = L_TF/(R+1) + sum_t sum_h L_{t,h}/(R·P); TF proprio targets NOT detached; rollout: prefix t, context
  [z_0..z_t, P_t] with per-token proprio [qe_0..qe_t, P^prop_t] (predict_proprio mode), every predictor input
  detached, last W^t frames per call, the last output vs detached targets z_{t+2+h}, qe_{t+2+h}. One prefix
  (P = 1), or train_rollout_prefixes "all": every t in 0..T−R−1 (P = T−R), the reference's step_model loop
  `for t in prefixes: world_model.rollout(..., loss_weight=1.0 / len(prefixes), t=t)`.
adamw.safetensors — four float32 steps of clip_grad_norm_ + torch.optim.AdamW (decay groups, cosine WD schedule
stepped before each step) on given gradients, some above the clip norm and some below.
lr_schedule.json — the learning rate the reference's WarmupCosineSchedule (src/utils/schedulers.py, the I-JEPA
class: `_step += 1` then the formula, stepped before every optimizer step) hands to the k-th optimizer step, over
whole runs with and without warmup, decaying and constant.
Deterministic (fixed seeds, one thread). Reuses the writer and parameter randomization of gen_golden.py.
"""
import argparse
import json
import math
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gen_golden import f32_exact, randomize, write_safetensors, self_check  # noqa: E402
from predictor_ref import Config, PredictorRef, decay_groups  # noqa: E402

BASE = dict(encoder_dim=12, embed_dim=24, depth=2, heads=2, mlp_hidden=24, grid_h=2, grid_w=3, action_dim=4,
            action_embed_dim=4, proprio_dim=3, ln_eps=1e-6)
# name: (predictor overrides, B, T, R, W^t, t)
CASES = {
    # the paper's setting: T = 4, R = 2 (one rollout step), W^t = 3, feature proprio
    "adaln_r2": (dict(variant="adaln", proprio="feature", proprio_embed_dim=4, frames=4), 2, 4, 2, 3, 1),
    # R = 3 with a fed-back prediction and a window that drops the first frame (t = 1: contexts of 3, then 4)
    "sequence_r3": (dict(variant="sequence_rope", proprio="token", proprio_embed_dim=24, frames=5), 2, 5, 3, 3, 1),
    # no proprio, feature conditioning, t = 0
    "feature_r2": (dict(variant="feature_rope", proprio="none", proprio_embed_dim=4, frames=4), 2, 4, 2, 2, 0),
    # train_rollout_prefixes "all": T = 5, R = 2 → prefixes t ∈ {0, 1, 2}, each weighted 1/3
    "adaln_all_r2": (dict(variant="adaln", proprio="feature", proprio_embed_dim=4, frames=5), 2, 5, 2, 3, "all"),
    # "all" with R = 3 (a fed-back prediction per prefix) and a window that drops frames: t ∈ {0, 1}
    "sequence_all_r3": (dict(variant="sequence_rope", proprio="token", proprio_embed_dim=24, frames=5), 2, 5, 3, 3,
                        "all"),
}
LR, WD_REF, WD_FINAL, T_MAX, BETAS, EPS, CLIP = 1e-2, 0.05, 0.5, 5, (0.9, 0.999), 1e-8, 1.0


def proprio_tokens(model, qe):
    """(B, T, Qe) encoded proprio → the per-token layout the predictor consumes (feature: (B,T,N,Qe); token: (B,T,D))."""
    c = model.cfg
    if c.proprio == "feature":
        return qe[:, :, None, :].expand(qe.shape[0], qe.shape[1], c.N, c.Qe)
    return qe


def objective(model, z, a, q, R, Wt, t):
    """→ total loss, dict of unweighted terms (the rollout terms averaged over the prefixes). t: a prefix or "all"."""
    c = model.cfg
    vis, prop, qe = model(z, a, q)  # teacher forcing over all T frames (frame-causal)
    tf_v = ((vis[:, :-1] - z[:, 1:].detach()) ** 2).mean()
    terms = {"tf_visual": tf_v}
    tf = tf_v
    if prop is not None:
        tf_p = ((prop[:, :-1] - proprio_tokens(model, qe)[:, 1:]) ** 2).mean()  # target NOT detached (Q6)
        terms["tf_proprio"] = tf_p
        tf = tf + tf_p
    total = tf / (R + 1)
    prefixes = list(range(z.shape[1] - R)) if t == "all" else [t]
    for t in (prefixes if R > 1 else []):
        P = len(prefixes)
        ctx_z = [z[:, i] for i in range(t + 1)] + [vis[:, t]]
        if prop is not None:
            qtok = proprio_tokens(model, qe)
            ctx_q = [qtok[:, i] for i in range(t + 1)] + [prop[:, t]]
        for h in range(R - 1):
            e = t + 1 + h
            s = max(0, e + 1 - Wt)
            zw = torch.stack(ctx_z[s:e + 1], dim=1).detach()
            aw = a[:, s:e + 1].detach()
            qw = torch.stack(ctx_q[s:e + 1], dim=1).detach() if prop is not None else None
            pv, pp = model.forward_qe(zw, aw, qw)
            lv = ((pv[:, -1] - z[:, e + 1].detach()) ** 2).mean()
            terms[f"roll_visual.{h}"] = terms.get(f"roll_visual.{h}", 0.0) + lv / P
            lh = lv
            if prop is not None:
                lp = ((pp[:, -1] - proprio_tokens(model, qe)[:, e + 1].detach()) ** 2).mean()
                terms[f"roll_proprio.{h}"] = terms.get(f"roll_proprio.{h}", 0.0) + lp / P
                lh = lh + lp
            total = total + lh / (R * P)
            ctx_z.append(pv[:, -1])
            if prop is not None:
                ctx_q.append(pp[:, -1])
    return total, terms


def wd_at(step):
    wd = WD_FINAL + (WD_REF - WD_FINAL) * 0.5 * (1.0 + math.cos(math.pi * step / T_MAX))
    return max(WD_FINAL, wd) if WD_FINAL <= WD_REF else min(WD_FINAL, wd)


class WarmupCosineSchedule:
    """The reference's LR schedule: step() advances, then sets the LR the next optimizer step uses."""

    def __init__(self, warmup_steps, start_lr, ref_lr, T_max, final_lr=0.0):
        self.start_lr, self.ref_lr, self.final_lr = start_lr, ref_lr, final_lr
        self.warmup_steps = warmup_steps
        self.T_max = T_max - warmup_steps
        self._step = 0.0

    def step(self):
        self._step += 1
        if self._step < self.warmup_steps:
            progress = float(self._step) / float(max(1, self.warmup_steps))
            return self.start_lr + progress * (self.ref_lr - self.start_lr)
        progress = float(self._step - self.warmup_steps) / float(max(1, self.T_max))
        return max(self.final_lr,
                   self.final_lr + (self.ref_lr - self.final_lr) * 0.5 * (1.0 + math.cos(math.pi * progress)))


# (epochs, ipe, warmup epochs, start_lr, ref_lr, final_lr): warmup_steps = int(warmup·ipe), T_max = epochs·ipe
LR_CASES = [(3, 7, 0, 5e-4, 5e-4, 5e-4),        # every paper sim config: constant
            (4, 10, 0, 5e-4, 5e-4, 1e-6),       # cosine decay, no warmup
            (5, 9, 1.5, 1e-5, 3e-4, 2e-5),      # fractional warmup epochs, then decay
            (2, 6, 1, 2e-4, 1e-4, 3e-4)]        # final above ref: clamped at final


def gen_lr_schedule(out_dir):
    cases = []
    for epochs, ipe, warmup, start, ref, final in LR_CASES:
        s = WarmupCosineSchedule(int(warmup * ipe), start, ref, epochs * ipe, final)
        cases.append({"epochs": epochs, "ipe": ipe, "warmup": warmup, "start_lr": start, "ref_lr": ref,
                      "final_lr": final, "lr": [s.step() for _ in range(epochs * ipe)]})
    path = os.path.join(out_dir, "lr_schedule.json")
    with open(path, "w") as f:
        json.dump({"generator": "tests/reference/gen_train_golden.py", "cases": cases}, f, indent=1)
    print(f"{path}: {len(cases)} schedules")


def make_opt(model):
    opt = torch.optim.AdamW(decay_groups(model, WD_REF), lr=LR, betas=BETAS, eps=EPS)
    return opt


def opt_step(model, opt, step):
    torch.nn.utils.clip_grad_norm_(model.parameters(), CLIP)
    for g in opt.param_groups:
        if g["weight_decay"] != 0.0:  # the WD_exclude group stays at 0
            g["weight_decay"] = wd_at(step)
    opt.step()


def gen_step(name, seed, out_dir):
    over, B, T, R, Wt, t = CASES[name]
    cfg = Config(**{**BASE, **over})
    g = torch.Generator().manual_seed(seed)
    model = PredictorRef(cfg).double()
    randomize(model, g)
    z = f32_exact(torch.randn(B, T, cfg.N, cfg.E, generator=g, dtype=torch.float64))
    a = f32_exact(torch.randn(B, T, cfg.action_dim, generator=g, dtype=torch.float64))
    q = f32_exact(torch.randn(B, T, cfg.proprio_dim, generator=g, dtype=torch.float64))
    entries = [(n, p.detach().clone(), "F32") for n, p in model.named_parameters()]
    total, terms = objective(model, z, a, q, R, Wt, t)
    model.zero_grad()
    total.backward()
    entries += [("input.z", z, "F32"), ("input.a", a, "F32"), ("input.q", q, "F32")]
    entries += [("output.loss", total.reshape(1), "F64")]
    entries += [("output." + k, v.reshape(1), "F64") for k, v in terms.items()]
    entries += [("grad." + n, p.grad.clone(), "F64") for n, p in model.named_parameters()]
    gnorm = torch.sqrt(sum((p.grad ** 2).sum() for p in model.parameters()))
    entries += [("output.grad_norm", gnorm.reshape(1), "F64")]
    opt = make_opt(model)
    opt_step(model, opt, 1)
    entries += [("updated." + n, p.detach().clone(), "F64") for n, p in model.named_parameters()]
    meta = {"config": cfg.to_json(), "B": str(B), "T": str(T), "rollout_steps": str(R), "rollout_window": str(Wt),
            "rollout_t": str(t), "lr": repr(LR), "weight_decay": repr(WD_REF), "final_weight_decay": repr(WD_FINAL),
            "t_max": str(T_MAX), "clip": repr(CLIP), "generator": "tests/reference/gen_train_golden.py",
            "torch": torch.__version__}
    path = os.path.join(out_dir, f"train_step_{name}.safetensors")
    write_safetensors(path, entries, meta)
    print(f"{path}: loss={total.item():.6f} |g|={gnorm.item():.4f} terms={ {k: round(v.item(), 5) for k, v in terms.items()} }")
    return path


def gen_adamw(seed, out_dir):
    # a smaller predictor than the step cases: the file holds 2 tensors per parameter per step
    cfg = Config(**{**BASE, "encoder_dim": 8, "embed_dim": 12, "depth": 1, "mlp_hidden": 16, "variant": "adaln",
                    "proprio": "feature", "proprio_embed_dim": 4, "frames": 2})
    g = torch.Generator().manual_seed(seed)
    model = PredictorRef(cfg)  # float32: the C++ optimizer's arithmetic
    randomize(model, g)
    model.float()
    entries = [("param0." + n, p.detach().clone(), "F32") for n, p in model.named_parameters()]
    opt = make_opt(model)
    scales = [3.0, 0.02, 0.3, 10.0]  # global norms above and below the clip norm 1.0
    for k, sc in enumerate(scales, start=1):
        grads = [torch.randn(p.shape, generator=g, dtype=torch.float64).float() for p in model.parameters()]
        norm = torch.sqrt(sum((x.double() ** 2).sum() for x in grads)).item()
        for p, x in zip(model.parameters(), grads):
            p.grad = (x * (sc / norm)).float()
        entries += [(f"grad{k}." + n, p.grad.clone(), "F32") for n, p in model.named_parameters()]
        opt_step(model, opt, k)
        entries += [(f"param{k}." + n, p.detach().clone(), "F32") for n, p in model.named_parameters()]
    meta = {"config": cfg.to_json(), "steps": str(len(scales)), "lr": repr(LR), "weight_decay": repr(WD_REF),
            "final_weight_decay": repr(WD_FINAL), "t_max": str(T_MAX), "clip": repr(CLIP),
            "beta1": repr(BETAS[0]), "beta2": repr(BETAS[1]), "eps": repr(EPS),
            "generator": "tests/reference/gen_train_golden.py", "torch": torch.__version__}
    path = os.path.join(out_dir, "adamw.safetensors")
    write_safetensors(path, entries, meta)
    print(f"{path}: {len(scales)} steps")
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--out", default=os.path.normpath(os.path.join(here, "..", "golden")))
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    torch.set_num_threads(1)
    paths = [gen_step(n, 2000 + i, args.out) for i, n in enumerate(CASES)]
    paths.append(gen_adamw(3000, args.out))
    gen_lr_schedule(args.out)
    for p in paths:
        self_check(p)


if __name__ == "__main__":
    main()
