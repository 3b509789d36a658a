"""predictor_ref.py — PyTorch reference of the jwm action-conditioned predictor (all five variants).

Implements docs/predictor.md, cross-checked against the official code
(facebookresearch/jepa-wms @6eafb14). Written for clarity, not speed: explicit boolean frame-causal
mask + softmax, RoPE literally as the reference's `rotate_queries_or_keys`, exact-erf GELU.
Module attribute names reproduce the official state-dict keys, so `state_dict()` names are the ones
the C++ parameter table uses (see docs/predictor.md "Parameters").

Used by gen_golden.py (float64 golden files) and bench_predictor_ref.py (float32 timing).
Runs with Debian's torch 1.13: /usr/bin/python3.
"""
import json
import math

import torch
import torch.nn as nn
import torch.nn.functional as F

VARIANTS = {
    # variant: (cond, pos, adaLN modulation init std)
    "adaln": ("adaln", "rope", 0.2),
    "adaln_zero": ("adaln", "rope", 0.0),
    "feature_sincos": ("feature", "sincos", None),
    "feature_rope": ("feature", "rope", None),
    "sequence_rope": ("sequence", "rope", None),
}

DEFAULTS = {
    "variant": "adaln",
    "encoder_dim": 384,
    "embed_dim": 384,
    "depth": 6,
    "heads": 16,
    "mlp_hidden": 1600,
    "frames": 4,
    "grid_h": 16,
    "grid_w": 16,
    "action_dim": 10,
    "action_embed_dim": 10,
    "proprio": "feature",
    "proprio_dim": 2,
    "proprio_embed_dim": 16,
    "ln_eps": 1e-6,
}


class Config:
    """Predictor config with the docs/predictor.md key names plus the derived dims."""

    def __init__(self, **kw):
        unknown = set(kw) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown predictor config keys {sorted(unknown)}")
        c = dict(DEFAULTS)
        c.update(kw)
        self.raw = c
        for k, v in c.items():
            setattr(self, k, v)
        if self.variant not in VARIANTS:
            raise ValueError(f"variant {self.variant!r} not in {sorted(VARIANTS)}")
        if self.proprio not in ("none", "feature", "token"):
            raise ValueError(f"proprio {self.proprio!r} not in none/feature/token")
        self.cond, self.pos, self.adaln_std = VARIANTS[self.variant]
        E, P, Qe, Ae = self.encoder_dim, self.embed_dim, self.proprio_embed_dim, self.action_embed_dim
        self.E, self.P = E, P
        self.Qe = Qe if self.proprio != "none" else 0
        self.Ae = Ae
        self.D = P + (Qe if self.proprio == "feature" else 0) + (Ae if self.cond == "feature" else 0)
        self.Aout = Ae if self.cond == "feature" else self.D
        self.C = (1 if self.cond == "sequence" else 0) + (1 if self.proprio == "token" else 0)
        self.N = self.grid_h * self.grid_w
        self.S = self.C + self.N
        self.H = self.heads
        if self.D % self.H:
            raise ValueError(f"D={self.D} not divisible by heads={self.H}")
        self.Dh = self.D // self.H
        if self.proprio == "token" and Qe != self.D:
            raise ValueError(f"proprio: token requires proprio_embed_dim ({Qe}) == D ({self.D})")
        if self.pos == "sincos" and self.C != 0:
            raise ValueError("sincos positions require no conditioning tokens (C = 0)")

    def to_json(self):
        return json.dumps(self.raw, sort_keys=True)


# ---------------------------------------------------------------------------------------------
# RoPE, exactly the reference's rotate_queries_or_keys (tiled sin/cos, interleaved pairs).

def rotate_queries_or_keys(x, pos):
    """x (..., n, d), pos (n,) float positions → same shape.

    Element k uses frequency index k mod d/2 (sin/cos tiled), while the rotation partner of 2j is
    2j+1 (interleaved): not a textbook rotation, reproduced on purpose.
    """
    d = x.shape[-1]
    assert d % 2 == 0
    omega = torch.arange(d // 2, dtype=x.dtype) / (d / 2.0)
    omega = 1.0 / 10000 ** omega  # (d/2)
    freq = pos.to(x.dtype)[:, None] * omega[None, :]  # (n, d/2)
    emb_sin = freq.sin().repeat(1, 2)  # (n, d) tiled
    emb_cos = freq.cos().repeat(1, 2)
    y = x.unflatten(-1, (-1, 2))
    y1, y2 = y.unbind(dim=-1)
    y = torch.stack((-y2, y1), dim=-1).flatten(-2)
    return x * emb_cos + y * emb_sin


def rope_dims(Dh):
    """Rotated width per axis: d = 2·((Dh // 3) // 2)."""
    return 2 * ((Dh // 3) // 2)


def rope_apply(x, T, C, GH, GW):
    """x (B, H, L, Dh) with L = T·(C + GH·GW), per frame [C cond tokens, GH·GW patches] → rotated copy.

    Patch tokens: channels [0,d) by frame t, [d,2d) by row r, [2d,3d) by column c·GH/GW, rest untouched.
    Cond tokens: channels [0,d) by frame t only. Frame index restarts at 0 for every window.
    """
    B, H, L, Dh = x.shape
    N = GH * GW
    S = C + N
    assert L == T * S, (L, T, S)
    d = rope_dims(Dh)
    xf = x.reshape(B, H, T, S, Dh)

    # patch tokens, flattened (T·N) in frame-major order as the reference's position ids
    xp = xf[:, :, :, C:, :].reshape(B, H, T * N, Dh)
    ids = torch.arange(T * N)
    pos_t = (ids // N).to(x.dtype)
    pos_r = ((ids % N) // GW).to(x.dtype) * (GH / GH)  # row *= grid_size / H with grid_size = GH
    pos_c = ((ids % N) % GW).to(x.dtype) * (GH / GW)  # col *= grid_size / W
    parts = [
        rotate_queries_or_keys(xp[..., 0:d], pos_t),
        rotate_queries_or_keys(xp[..., d:2 * d], pos_r),
        rotate_queries_or_keys(xp[..., 2 * d:3 * d], pos_c),
    ]
    if Dh > 3 * d:
        parts.append(xp[..., 3 * d:])
    xp = torch.cat(parts, dim=-1).reshape(B, H, T, N, Dh)

    if C == 0:
        return xp.reshape(B, H, L, Dh)
    conds = []
    frame_pos = torch.arange(T).to(x.dtype)
    for k in range(C):
        xc = xf[:, :, :, k, :]  # (B, H, T, Dh)
        xc = torch.cat([rotate_queries_or_keys(xc[..., 0:d], frame_pos), xc[..., d:]], dim=-1)
        conds.append(xc[:, :, :, None, :])
    return torch.cat(conds + [xp], dim=3).reshape(B, H, L, Dh)


# ---------------------------------------------------------------------------------------------
# Attention and blocks

def frame_causal_mask(T, S):
    """(L, L) bool, True = attend: token of frame t1 sees every token of frames t2 ≤ t1."""
    f = torch.arange(T * S) // S
    return f[:, None] >= f[None, :]


def attention_core(q, k, v, mask):
    """q, k, v (B, H, L, Dh), mask (L, L) bool or None → out (B, L, H·Dh), heads merged [b, l, h·Dh + j]."""
    B, H, L, Dh = q.shape
    # in place on the fresh matmul output (its backward needs q, k only): one (B, H, L, L) tensor alive
    # besides the saved probabilities, which matters at paper shapes (L = 1024).
    s = (q @ k.transpose(-2, -1)).mul_(Dh ** -0.5)  # (B, H, L, L)
    if mask is not None:
        s.masked_fill_(~mask, float("-inf"))
    p = s.softmax(dim=-1)
    o = p @ v  # (B, H, L, Dh)
    return o.transpose(1, 2).reshape(B, L, H * Dh)


class Attention(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        self.qkv = nn.Linear(cfg.D, 3 * cfg.D)
        self.proj = nn.Linear(cfg.D, cfg.D)

    def forward(self, x, T):
        c = self.cfg
        B, L, D = x.shape
        qkv = self.qkv(x).reshape(B, L, 3, c.H, c.Dh).permute(2, 0, 3, 1, 4)  # (3, B, H, L, Dh)
        q, k, v = qkv[0], qkv[1], qkv[2]
        if c.pos == "rope":
            q = rope_apply(q, T, c.C, c.grid_h, c.grid_w)
            k = rope_apply(k, T, c.C, c.grid_h, c.grid_w)
        o = attention_core(q, k, v, frame_causal_mask(T, c.S))
        return self.proj(o)


class MLP(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.fc1 = nn.Linear(cfg.D, cfg.mlp_hidden)
        self.fc2 = nn.Linear(cfg.mlp_hidden, cfg.D)

    def forward(self, x):
        return self.fc2(F.gelu(self.fc1(x)))  # exact erf GELU


class Block(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        self.norm1 = nn.LayerNorm(cfg.D, eps=cfg.ln_eps)
        self.attn = Attention(cfg)
        self.norm2 = nn.LayerNorm(cfg.D, eps=cfg.ln_eps)
        self.mlp = MLP(cfg)
        if cfg.cond == "adaln":
            self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(cfg.D, 6 * cfg.D))

    def forward(self, x, ae, T):
        """x (B, L, D); ae (B, T, D) action embedding (AdaLN only)."""
        if self.cfg.cond != "adaln":
            x = x + self.attn(self.norm1(x), T)
            return x + self.mlp(self.norm2(x))
        m = self.adaLN_modulation(ae).repeat_interleave(self.cfg.S, dim=1)  # (B, L, 6D)
        shift_msa, scale_msa, gate_msa, shift_mlp, scale_mlp, gate_mlp = m.chunk(6, dim=-1)
        x = x + gate_msa * self.attn(self.norm1(x) * (1 + scale_msa) + shift_msa, T)
        return x + gate_mlp * self.mlp(self.norm2(x) * (1 + scale_mlp) + shift_mlp)


class ProprioEncoder(nn.Module):
    """The reference's ProprioceptiveEmbedding with tubelet 1: Conv1d(Q → Qe, kernel 1) over time."""

    def __init__(self, cfg):
        super().__init__()
        self.patch_embed = nn.Conv1d(cfg.proprio_dim, cfg.proprio_embed_dim, kernel_size=1, stride=1)

    def forward(self, q):  # (B, T, Q) → (B, T, Qe)
        return self.patch_embed(q.transpose(1, 2)).transpose(1, 2)


def sincos_1d(d, pos):
    """(n,) positions → (n, d): [sin(p·ω), cos(p·ω)], ω_i = 10000^(−i/(d/2))."""
    omega = torch.arange(d // 2, dtype=torch.float64) / (d / 2.0)
    omega = 1.0 / 10000 ** omega
    out = pos.to(torch.float64)[:, None] * omega[None, :]
    return torch.cat([out.sin(), out.cos()], dim=1)


def sincos_3d(T, GH, GW, D):
    """(T·GH·GW, D) fixed 3-D table, uniform power: dsub = 2·ceil(D/6) per axis, concat [t, r, c][:D]."""
    dsub = 2 * math.ceil(D / 6)
    ids = torch.arange(T * GH * GW)
    t, r, c = ids // (GH * GW), (ids % (GH * GW)) // GW, ids % GW
    return torch.cat([sincos_1d(dsub, t), sincos_1d(dsub, r), sincos_1d(dsub, c)], dim=1)[:, :D]


class PredictorRef(nn.Module):
    """The predictor + external proprio encoder; state_dict keys = docs/predictor.md names."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        if cfg.proprio != "none":
            self.proprio_encoder = ProprioEncoder(cfg)
        self.predictor_embed = nn.Linear(cfg.E, cfg.P)
        self.action_encoder = nn.Linear(cfg.action_dim, cfg.Aout)
        self.predictor_blocks = nn.ModuleList([Block(cfg) for _ in range(cfg.depth)])
        self.predictor_norm = nn.LayerNorm(cfg.D, eps=cfg.ln_eps)
        self.predictor_proj = nn.Linear(cfg.P, cfg.E)

    def encode_proprio(self, q):
        return self.proprio_encoder(q) if self.cfg.proprio != "none" else None

    def forward(self, z, a, q=None):
        """z (B, T, N, E), a (B, T, A), q (B, T, Q) → vis (B, T, N, E), prop (feature (B,T,N,Qe) / token (B,T,D) / None), qe."""
        c = self.cfg
        B, T, N, E = z.shape
        qe = self.encode_proprio(q)  # (B, T, Qe)
        qe_tok = qe[:, :, None, :].expand(B, T, N, c.Qe) if c.proprio == "feature" else qe  # tiled over patches
        vis, prop = self.forward_qe(z, a, qe_tok)
        return vis, prop, qe

    def forward_qe(self, z, a, qe):
        """Forward from proprio embeddings: qe (B, T, N, Qe) per patch token [feature], (B, T, D) [token] or None.

        The planner's and the rollout loss's unroll feed back the predictor's own per-token proprio output here
        (the reference's proprio_rollout_mode = predict_proprio), which is not one embedding tiled over patches.
        → vis (B, T, N, E), prop (feature (B,T,N,Qe) / token (B,T,D) / None)."""
        c = self.cfg
        B, T, N, E = z.shape
        assert N == c.N and E == c.E, (z.shape, c.N, c.E)
        xv = self.predictor_embed(z)  # (B, T, N, P)
        ae = self.action_encoder(a)  # (B, T, Aout)
        ch = [xv]
        if c.proprio == "feature":
            assert qe.shape == (B, T, N, c.Qe), qe.shape
            ch.append(qe)
        if c.cond == "feature":
            ch.append(ae[:, :, None, :].expand(B, T, N, c.Ae))
        x = torch.cat(ch, dim=-1)  # (B, T, N, D)
        cond = []
        if c.cond == "sequence":
            cond.append(ae[:, :, None, :])
        if c.proprio == "token":
            cond.append(qe[:, :, None, :])
        x = torch.cat(cond + [x], dim=2)  # (B, T, S, D)
        if c.pos == "sincos":
            x = x + sincos_3d(T, c.grid_h, c.grid_w, c.D).to(x.dtype).reshape(1, T, N, c.D)
        x = x.reshape(B, T * c.S, c.D)
        for blk in self.predictor_blocks:
            x = blk(x, ae if c.cond == "adaln" else None, T)
        x = self.predictor_norm(x).reshape(B, T, c.S, c.D)
        patches = x[:, :, c.C:, :]
        vis = self.predictor_proj(patches[..., :c.P])
        if c.proprio == "feature":
            prop = patches[..., c.P:c.P + c.Qe]
        elif c.proprio == "token":
            prop = x[:, :, c.C - 1, :]  # the proprio token is the last cond token of each frame
        else:
            prop = None
        return vis, prop

    def loss(self, z, a, q=None):
        """Teacher-forcing L2 loss (docs/predictor.md "Loss"); the proprio target qe is NOT detached (quirk Q6),
        the visual target is (it comes from the frozen encoder), so d loss / d z is the predictor-input path only."""
        vis, prop, qe = self.forward(z, a, q)
        loss = ((vis[:, :-1] - z[:, 1:].detach()) ** 2).mean()
        if self.cfg.proprio == "feature":
            loss = loss + ((prop[:, :-1] - qe[:, 1:, None, :]) ** 2).mean()
        elif self.cfg.proprio == "token":
            loss = loss + ((prop[:, :-1] - qe[:, 1:]) ** 2).mean()
        return loss, vis, prop


def init_official(model, generator=None):
    """The reference init: Linear trunc_normal(0.02, abs bounds ±2) + bias 0, LN 1/0, 1/√(2ℓ) rescale of
    attn.proj/mlp.fc2, adaLN_modulation.1 weight N(0, std²) (std 0.2 or 0), bias 0; proprio Conv1d keeps
    torch's default init."""
    cfg = model.cfg
    with torch.no_grad():
        for name, mod in model.named_modules():
            if name.startswith("proprio_encoder"):
                continue
            if isinstance(mod, nn.Linear):
                nn.init.trunc_normal_(mod.weight, std=0.02, a=-2.0, b=2.0)
                nn.init.zeros_(mod.bias)
            elif isinstance(mod, nn.LayerNorm):
                nn.init.ones_(mod.weight)
                nn.init.zeros_(mod.bias)
        for i, blk in enumerate(model.predictor_blocks):
            s = math.sqrt(2.0 * (i + 1))
            blk.attn.proj.weight.div_(s)
            blk.mlp.fc2.weight.div_(s)
            if cfg.cond == "adaln":
                lin = blk.adaLN_modulation[1]
                if cfg.adaln_std == 0:
                    nn.init.zeros_(lin.weight)
                else:
                    nn.init.trunc_normal_(lin.weight, std=cfg.adaln_std, a=-2.0, b=2.0)
                nn.init.zeros_(lin.bias)
    return model


def decay_groups(model, weight_decay):
    """AdamW groups of the reference's init_opt: rank ≥ 2 and no 'bias' in the name → decay."""
    dec, nodec = [], []
    for n, p in model.named_parameters():
        (dec if p.ndim >= 2 and "bias" not in n else nodec).append(p)
    return [{"params": dec, "weight_decay": weight_decay}, {"params": nodec, "weight_decay": 0.0}]
