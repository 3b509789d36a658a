#!/usr/bin/python3
"""dino_ref.py — PyTorch reference for jwm's frozen DINO encoders and preprocessing (model/encoder_dino.*,
model/preprocess.*). transformers is not installed here, so the modules below re-implement, in plain torch,
exactly the forward of
  * HF Dinov2Model               (transformers/models/dinov2/modeling_dinov2.py)
  * HF Dinov2WithRegistersModel  (.../dinov2_with_registers/modeling_dinov2_with_registers.py)
  * HF DINOv3ViTModel            (.../dinov3_vit/modeling_dinov3_vit.py: RoPE, no learned pos table)
with the same parameter names, plus the three position-embedding resampling conventions (torch.hub DINOv2:
bicubic scale_factor (g+0.1)/M without antialias; HF Dinov2: bicubic size=(g, g); registers: size + antialias).

Usage:
  /usr/bin/python3 tests/reference/dino_ref.py            # rewrite tests/golden/dino_*.safetensors
  /usr/bin/python3 tests/reference/dino_ref.py --bench B REPS THREADS
        # DINOv2-S/14 at 224 with random weights: prints one JSON line {"frames_per_s", "gflops", ...}
The golden files are tiny random-weight models (width 32, 2 layers) in the real naming plus frames and the
expected final-norm patch tokens; tests/model/test_encoder_dino.cpp loads them through the C++ loader.
"""
import json
import math
import os
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools"))
from safetensors_io import write_safetensors as st_write  # noqa: E402

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


# ----------------------------------------------------------------------------------------------------------
# safetensors files (tools/safetensors_io.py; these keep the metadata after the tensors, as they always did)

def write_safetensors(path, tensors, metadata=None):
    """tensors: dict name → torch tensor or numpy array (float32, uint8 or int64), in file order."""
    dtypes = {np.dtype("float32"): "F32", np.dtype("uint8"): "U8", np.dtype("int64"): "I64"}
    entries = []
    for name, t in tensors.items():
        a = t.detach().cpu().contiguous().numpy() if isinstance(t, torch.Tensor) else np.ascontiguousarray(t)
        entries.append((name, a, dtypes[a.dtype]))
    st_write(path, entries, metadata, metadata_last=True)


# ----------------------------------------------------------------------------------------------------------
# preprocessing exactly as jepa-wms VideoTransform at eval (x/255, bilinear no-AA resize, mean/std)

def preprocess(frames_u8, res, mean=IMAGENET_MEAN, std=IMAGENET_STD):
    x = torch.from_numpy(frames_u8).float().div(255.0).permute(0, 3, 1, 2)  # (B, 3, H, W)
    if x.shape[-2:] != (res, res):
        x = F.interpolate(x, size=(res, res), mode="bilinear", align_corners=False, antialias=False)
    m = torch.tensor(mean).view(1, 3, 1, 1)
    s = torch.tensor(std).view(1, 3, 1, 1)
    return (x - m) / s


def interp_pos(patch_pos, M, gh, gw, mode):
    """patch_pos (1, M*M, D) -> (1, gh*gw, D) as torch.hub DINOv2 / HF Dinov2 / registers models do."""
    D = patch_pos.shape[-1]
    if gh == M and gw == M:
        return patch_pos
    p = patch_pos.reshape(1, M, M, D).permute(0, 3, 1, 2)
    if mode == "hub_offset":
        p = F.interpolate(p, mode="bicubic", antialias=False, scale_factor=((gh + 0.1) / M, (gw + 0.1) / M))
    elif mode == "size":
        p = F.interpolate(p, size=(gh, gw), mode="bicubic", align_corners=False, antialias=False)
    elif mode == "size_antialias":
        p = F.interpolate(p, size=(gh, gw), mode="bicubic", align_corners=False, antialias=True)
    else:
        raise ValueError(mode)
    assert p.shape[-2:] == (gh, gw)
    return p.permute(0, 2, 3, 1).reshape(1, gh * gw, D)


def attention(q, k, v, scale):  # (B, H, L, Dh)
    a = torch.softmax((q @ k.transpose(-1, -2)) * scale, dim=-1, dtype=torch.float32)
    return a @ v


# ----------------------------------------------------------------------------------------------------------
# DINOv2 (HF Dinov2Model / Dinov2WithRegistersModel names)

class LayerScale(nn.Module):
    def __init__(self, D):
        super().__init__()
        self.lambda1 = nn.Parameter(torch.ones(D))


class Dinov2Layer(nn.Module):
    def __init__(self, D, H, Fh, eps):
        super().__init__()
        self.H, self.eps = H, eps
        self.norm1 = nn.LayerNorm(D, eps=eps)
        self.attention = nn.Module()
        self.attention.attention = nn.Module()
        self.attention.attention.query = nn.Linear(D, D)
        self.attention.attention.key = nn.Linear(D, D)
        self.attention.attention.value = nn.Linear(D, D)
        self.attention.output = nn.Module()
        self.attention.output.dense = nn.Linear(D, D)
        self.layer_scale1 = LayerScale(D)
        self.norm2 = nn.LayerNorm(D, eps=eps)
        self.mlp = nn.Module()
        self.mlp.fc1 = nn.Linear(D, Fh)
        self.mlp.fc2 = nn.Linear(Fh, D)
        self.layer_scale2 = LayerScale(D)

    def forward(self, x):
        B, L, D = x.shape
        Dh = D // self.H
        h = self.norm1(x)
        sa = self.attention.attention
        q = sa.query(h).view(B, L, self.H, Dh).transpose(1, 2)
        k = sa.key(h).view(B, L, self.H, Dh).transpose(1, 2)
        v = sa.value(h).view(B, L, self.H, Dh).transpose(1, 2)
        o = attention(q, k, v, Dh ** -0.5).transpose(1, 2).reshape(B, L, D)
        x = x + self.layer_scale1.lambda1 * self.attention.output.dense(o)
        h = self.norm2(x)
        x = x + self.layer_scale2.lambda1 * self.mlp.fc2(F.gelu(self.mlp.fc1(h)))
        return x


class Dinov2(nn.Module):
    def __init__(self, D, depth, H, Fh, patch, image_size, registers, eps=1e-6, pos_mode="hub_offset"):
        super().__init__()
        self.patch, self.R, self.pos_mode = patch, registers, pos_mode
        self.M = image_size // patch
        self.embeddings = nn.Module()
        self.embeddings.cls_token = nn.Parameter(torch.zeros(1, 1, D))
        self.embeddings.mask_token = nn.Parameter(torch.zeros(1, D))
        if registers:
            self.embeddings.register_tokens = nn.Parameter(torch.zeros(1, registers, D))
        self.embeddings.position_embeddings = nn.Parameter(torch.zeros(1, 1 + self.M * self.M, D))
        self.embeddings.patch_embeddings = nn.Module()
        self.embeddings.patch_embeddings.projection = nn.Conv2d(3, D, kernel_size=patch, stride=patch)
        self.encoder = nn.Module()
        self.encoder.layer = nn.ModuleList([Dinov2Layer(D, H, Fh, eps) for _ in range(depth)])
        self.layernorm = nn.LayerNorm(D, eps=eps)

    def forward(self, x):  # x (B, 3, Hpx, Wpx) normalized -> final-norm patch tokens (B, N, D)
        e = self.embeddings
        B = x.shape[0]
        gh, gw = x.shape[2] // self.patch, x.shape[3] // self.patch
        t = e.patch_embeddings.projection(x).flatten(2).transpose(1, 2)
        t = torch.cat([e.cls_token.expand(B, -1, -1), t], dim=1)
        pos = e.position_embeddings
        t = t + torch.cat([pos[:, :1], interp_pos(pos[:, 1:], self.M, gh, gw, self.pos_mode)], dim=1)
        if self.R:
            t = torch.cat([t[:, :1], e.register_tokens.expand(B, -1, -1), t[:, 1:]], dim=1)
        for layer in self.encoder.layer:
            t = layer(t)
        return self.layernorm(t)[:, 1 + self.R:]


# ----------------------------------------------------------------------------------------------------------
# DINOv3 ViT (HF DINOv3ViTModel names; RoPE on patch tokens only, key without bias)

def rope_cos_sin(gh, gw, head_dim, theta):
    inv_freq = 1 / theta ** torch.arange(0, 1, 4 / head_dim, dtype=torch.float32)  # (Dh/4)
    ch = torch.arange(0.5, gh, dtype=torch.float32) / gh
    cw = torch.arange(0.5, gw, dtype=torch.float32) / gw
    coords = torch.stack(torch.meshgrid(ch, cw, indexing="ij"), dim=-1).flatten(0, 1)  # (N, 2) (y, x)
    coords = 2.0 * coords - 1.0
    angles = 2 * math.pi * coords[:, :, None] * inv_freq[None, None, :]  # (N, 2, Dh/4)
    angles = angles.flatten(1, 2).tile(2)  # (N, Dh)
    return torch.cos(angles), torch.sin(angles)


def rotate_half(x):
    x1, x2 = x[..., : x.shape[-1] // 2], x[..., x.shape[-1] // 2:]
    return torch.cat((-x2, x1), dim=-1)


class Dinov3Layer(nn.Module):
    def __init__(self, D, H, Fh, eps):
        super().__init__()
        self.H = H
        self.norm1 = nn.LayerNorm(D, eps=eps)
        self.attention = nn.Module()
        self.attention.q_proj = nn.Linear(D, D)
        self.attention.k_proj = nn.Linear(D, D, bias=False)
        self.attention.v_proj = nn.Linear(D, D)
        self.attention.o_proj = nn.Linear(D, D)
        self.layer_scale1 = LayerScale(D)
        self.norm2 = nn.LayerNorm(D, eps=eps)
        self.mlp = nn.Module()
        self.mlp.up_proj = nn.Linear(D, Fh)
        self.mlp.down_proj = nn.Linear(Fh, D)
        self.layer_scale2 = LayerScale(D)

    def forward(self, x, cos, sin):
        B, L, D = x.shape
        Dh = D // self.H
        a = self.attention
        h = self.norm1(x)
        q = a.q_proj(h).view(B, L, self.H, Dh).transpose(1, 2)
        k = a.k_proj(h).view(B, L, self.H, Dh).transpose(1, 2)
        v = a.v_proj(h).view(B, L, self.H, Dh).transpose(1, 2)
        P = L - cos.shape[0]  # prefix tokens (cls + registers) are not rotated
        q = torch.cat([q[:, :, :P], q[:, :, P:] * cos + rotate_half(q[:, :, P:]) * sin], dim=2)
        k = torch.cat([k[:, :, :P], k[:, :, P:] * cos + rotate_half(k[:, :, P:]) * sin], dim=2)
        o = attention(q, k, v, Dh ** -0.5).transpose(1, 2).reshape(B, L, D)
        x = x + self.layer_scale1.lambda1 * a.o_proj(o)
        x = x + self.layer_scale2.lambda1 * self.mlp.down_proj(F.gelu(self.mlp.up_proj(self.norm2(x))))
        return x


class Dinov3(nn.Module):
    def __init__(self, D, depth, H, Fh, patch, registers, eps=1e-5, theta=100.0):
        super().__init__()
        self.patch, self.R, self.H, self.theta = patch, registers, H, theta
        self.embeddings = nn.Module()
        self.embeddings.cls_token = nn.Parameter(torch.zeros(1, 1, D))
        self.embeddings.mask_token = nn.Parameter(torch.zeros(1, 1, D))
        self.embeddings.register_tokens = nn.Parameter(torch.zeros(1, registers, D))
        self.embeddings.patch_embeddings = nn.Conv2d(3, D, kernel_size=patch, stride=patch)
        self.layer = nn.ModuleList([Dinov3Layer(D, H, Fh, eps) for _ in range(depth)])
        self.norm = nn.LayerNorm(D, eps=eps)

    def forward(self, x):
        e = self.embeddings
        B, D = x.shape[0], e.cls_token.shape[-1]
        gh, gw = x.shape[2] // self.patch, x.shape[3] // self.patch
        t = e.patch_embeddings(x).flatten(2).transpose(1, 2)
        t = torch.cat([e.cls_token.expand(B, -1, -1), e.register_tokens.expand(B, -1, -1), t], dim=1)
        cos, sin = rope_cos_sin(gh, gw, D // self.H, self.theta)
        for layer in self.layer:
            t = layer(t, cos, sin)
        return self.norm(t)[:, 1 + self.R:]


# ----------------------------------------------------------------------------------------------------------

def randomize(model, gen):
    """Every parameter random (LayerNorm/LayerScale around 1) so no term of the forward is a no-op."""
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("lambda1") or (("norm" in name) and name.endswith("weight")):
                p.copy_(0.5 + torch.rand(p.shape, generator=gen))
            elif name.endswith("mask_token"):
                p.zero_()
            else:
                fan_in = p[0].numel() if p.dim() > 1 else p.shape[-1]
                p.copy_(torch.randn(p.shape, generator=gen) / math.sqrt(max(fan_in, 1)))


def state(model):
    return {k: v for k, v in model.state_dict().items()}


def golden(outdir):
    gen = torch.Generator().manual_seed(1234)
    rng = np.random.RandomState(1234)
    os.makedirs(outdir, exist_ok=True)

    # --- preprocessing and resampling cases, straight from torch's own kernels
    pre = {}
    img = rng.randint(0, 256, size=(2, 37, 53, 3)).astype(np.uint8)
    pre["frames"] = img
    pre["pre_28"] = preprocess(img, 28)        # downsample
    pre["pre_45"] = preprocess(img, 45)        # upsample
    plane = torch.randn(1, 3, 9, 11, generator=gen)
    pre["plane"] = plane[0]
    for mode, aa in (("bilinear", False), ("bilinear_aa", True), ("bicubic", False), ("bicubic_aa", True)):
        m = mode.split("_")[0]
        for oh, ow in ((4, 5), (17, 23)):
            kw = dict(size=(oh, ow), mode=m, align_corners=False)
            if aa:
                kw["antialias"] = True
            pre[f"{mode}_{oh}x{ow}"] = F.interpolate(plane, **kw)[0]
    pos = torch.randn(1, 37 * 37, 6, generator=gen)
    pre["pos37"] = pos[0]
    for mode in ("hub_offset", "size", "size_antialias"):
        pre[f"pos_{mode}_16x16"] = interp_pos(pos, 37, 16, 16, mode)[0]
        pre[f"pos_{mode}_12x20"] = interp_pos(pos, 37, 12, 20, mode)[0]
    write_safetensors(os.path.join(outdir, "dino_preprocess.safetensors"), pre)

    # --- tiny random-weight models in the HF naming, their inputs and expected patch tokens
    frames = rng.randint(0, 256, size=(2, 50, 60, 3)).astype(np.uint8)
    io = {"frames": frames}
    m2 = Dinov2(D=32, depth=2, H=2, Fh=64, patch=14, image_size=70, registers=0, pos_mode="hub_offset")
    randomize(m2, gen)
    write_safetensors(os.path.join(outdir, "dino_v2_tiny.safetensors"), state(m2), {"format": "pt"})
    with torch.no_grad():
        x56 = preprocess(frames, 56)  # grid 4x4 from a 5x5 table: interpolation matters
        io["v2_hub_offset_56"] = m2(x56)
        m2.pos_mode = "size"
        io["v2_size_56"] = m2(x56)
        io["v2_native_70"] = m2(preprocess(frames, 70))  # grid == table: no interpolation

    m2r = Dinov2(D=32, depth=2, H=2, Fh=64, patch=14, image_size=70, registers=4, pos_mode="size_antialias")
    randomize(m2r, gen)
    write_safetensors(os.path.join(outdir, "dino_v2reg_tiny.safetensors"), state(m2r), {"format": "pt"})
    with torch.no_grad():
        io["v2reg_size_antialias_56"] = m2r(preprocess(frames, 56))

    m3 = Dinov3(D=32, depth=2, H=2, Fh=64, patch=16, registers=4)
    randomize(m3, gen)
    write_safetensors(os.path.join(outdir, "dino_v3_tiny.safetensors"), state(m3), {"format": "pt"})
    with torch.no_grad():
        io["v3_64"] = m3(preprocess(frames, 64))
        io["v3_48x"] = m3(preprocess(frames, 48))
    write_safetensors(os.path.join(outdir, "dino_io.safetensors"), io)
    total = sum(os.path.getsize(os.path.join(outdir, f)) for f in os.listdir(outdir) if f.startswith("dino_"))
    print(f"wrote golden files to {outdir} ({total} bytes)")


def bench(B, reps, threads):
    """DINOv2-S/14 at 224 (random weights, real shapes), frames/s of preprocess + forward."""
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    m = Dinov2(D=384, depth=12, H=6, Fh=1536, patch=14, image_size=518, registers=0, pos_mode="hub_offset").eval()
    randomize(m, torch.Generator().manual_seed(0))
    frames = np.random.RandomState(0).randint(0, 256, size=(B, 224, 224, 3)).astype(np.uint8)
    with torch.no_grad():
        m(preprocess(frames, 224))  # warm-up
        best = float("inf")
        for _ in range(reps):
            t0 = time.perf_counter()
            m(preprocess(frames, 224))
            best = min(best, time.perf_counter() - t0)
    L, D, Fh, N, K = 257, 384, 1536, 256, 3 * 14 * 14
    flops = 2 * N * K * D + 12 * (2 * L * D * 3 * D + 2 * L * L * D * 2 + 2 * L * D * D + 2 * 2 * L * D * Fh)
    print(json.dumps({"case": "pytorch", "frames_per_s": B / best, "gflops": flops * B / best / 1e9,
                      "threads": threads, "torch": torch.__version__}))


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--bench":
        bench(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]))
    else:
        here = os.path.dirname(os.path.abspath(__file__))
        golden(os.path.join(here, "..", "golden"))
