"""official_checkpoint.py — checkpoints in the official JEPA-WMs layout, written from the PyTorch reference with
random weights, plus the reference's outputs, for the converter test (tests/tools/test_convert_official.cpp).
defines: main, official_layout, unroll_ref

  /usr/bin/python3 tests/reference/official_checkpoint.py --out DIR

Writes into DIR (which must exist):
  jepa-latest.pth.tar  the official layout (jepa-wms-code.md §3.7): torch.save dict {predictor: state dict with the
                       DDP prefix `module.`, proprio_encoder: its own state dict (also `module.`), opt, scaler, epoch};
                       action encoder inside the predictor (action_encoder_inpred, as every paper AdaLN config).
  jepa-ext.pth.tar     the same weights with the other accepted spellings: action encoder outside the predictor
                       (a separate `action_encoder` ProprioceptiveEmbedding, Conv1d weight (D, A, 1)), the legacy
                       `state_encoder` key for the proprio encoder, keys without `module.`.
  train.yaml           the model section of an official training config (heads, grid, window, AdaLN).
  encoder.json         an encoder identity matching the predictor's 3x3 x 20 features (the converter's
                       --encoder-identity; the real models name a DINO encoder and its weight file instead).
  bad_*.pth.tar        broken checkpoints for the error tests (missing / misshapen / extra / non-finite tensor,
                       no predictor, a proprio MLP, not a checkpoint at all, and bad_code: a pickle that would run
                       `touch code_ran` if the loader executed pickled code).
  expected.safetensors the reference's inputs and outputs, float64: `param.<name>` every parameter (float32 values),
                       teacher forcing `tf.{z,a,q}` → `tf.{vis,prop}`, and an autoregressive unroll with window 2
                       `unroll.{z0,q0,a}` → `unroll.{vis,prop}` (see unroll_ref).

Model: the paper's AdaLN predictor with proprio feature, small: E=20, P=24, Qe=4 → D=28, 2 heads (Dh=14: RoPE
4/4/4 + 2 unrotated channels), depth 2, F = 4·D (the official MLP ratio), square grid 3×3 (the official code assumes
GH = GW), window 3, Wall dims A = 2·5 = 10, Q = 2. Weights drawn as tests/reference/gen_golden.py's `randomize`
(not the init, so every path carries signal) and rounded to float32, which is what the official files store;
all arithmetic in float64. Deterministic (fixed seed, one thread).
"""
import argparse
import json
import os
import sys
import zipfile

import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "..", "tools"))
from gen_golden import f32_exact, randomize  # noqa: E402
from predictor_ref import Config, PredictorRef  # noqa: E402
from safetensors_io import write_safetensors  # noqa: E402

CFG = dict(variant="adaln", encoder_dim=20, embed_dim=24, depth=2, heads=2, mlp_hidden=4 * 28, frames=3, grid_h=3,
           grid_w=3, action_dim=10, proprio="feature", proprio_dim=2, proprio_embed_dim=4, ln_eps=1e-6)
B, T = 2, 3          # teacher forcing: samples, frames (= the window)
S, H, WP = 3, 4, 2   # unroll: candidates, plan horizon, predictor context window W^p
EPOCH = 7


class CodeOnLoad:
    """Pickles as a call of os.system: a loader that runs pickled code would execute it."""

    def __reduce__(self):
        return (os.system, ("touch code_ran",))


def official_layout(model):
    """The torch.save dict of the official trainer (float32 tensors, as it stores them)."""
    sd = {k: v.detach().float().clone() for k, v in model.state_dict().items()}
    pred = {"module." + k: v for k, v in sd.items() if not k.startswith("proprio_encoder.")}
    prop = {"module." + k[len("proprio_encoder."):]: v for k, v in sd.items() if k.startswith("proprio_encoder.")}
    opt = {"state": {0: {"step": torch.tensor(12.0), "exp_avg": torch.zeros(3)}},
           "param_groups": [{"lr": 5e-4, "weight_decay": 1e-7, "params": [0]}]}
    return {"predictor": pred, "proprio_encoder": prop, "opt": opt, "scaler": None, "epoch": EPOCH}


def external_action_layout(ck):
    """The same weights, action encoder outside the predictor (Conv1d k=1), legacy key, no DDP prefix."""
    pred = {k[len("module."):]: v for k, v in ck["predictor"].items()}
    w, b = pred.pop("action_encoder.weight"), pred.pop("action_encoder.bias")
    return {"predictor": pred, "action_encoder": {"patch_embed.weight": w[:, :, None].clone(), "patch_embed.bias": b},
            "state_encoder": {k[len("module."):]: v for k, v in ck["proprio_encoder"].items()}, "epoch": EPOCH}


def rezip(src, dst, edit):
    """Copies the zip `src` to `dst` record by record (valid CRCs), `edit(name, data)` → new data or None (drop)."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zo:
        for info in zi.infolist():
            data = edit(info.filename, zi.read(info))
            if data is not None:
                zo.writestr(info.filename, data)


def write_bad_zips(d):
    """Checkpoints whose zip records lie (issue 21 class 8): each is a valid zip with correct CRCs."""
    good = os.path.join(d, "jepa-latest.pth.tar")
    # A storage record shorter than the numel its pickle declares: torch's reader copied past its end.
    rezip(good, os.path.join(d, "bad_short.pth.tar"), lambda n, b: b[:len(b) // 2] if n.endswith("/data/3") else b)
    # A zip bomb: an extra record of zeros, deflated 1000:1, inflating to 256 MiB (above 4 x the file + 64 MiB).
    rezip(good, os.path.join(d, "bad_bomb.pth.tar"), lambda n, b: b)
    with zipfile.ZipFile(os.path.join(d, "bad_bomb.pth.tar"), "a", zipfile.ZIP_DEFLATED) as z:
        with z.open("jepa-latest/extra", "w", force_zip64=True) as f:
            zeros = bytes(1 << 20)
            for _ in range(256):
                f.write(zeros)


def write_bad_side_files(d, cfg):
    """Norm stats, encoder identities and official configs with one bad field each."""
    ns = {"action_mean": [0.0, 0.0], "action_std": [1.0, 1.0], "proprio_mean": [0.0, 0.0], "proprio_std": [1.0, 1.0]}
    with open(os.path.join(d, "ns_good.json"), "w") as f:
        json.dump(ns, f)
    with open(os.path.join(d, "ns_nan.json"), "w") as f:
        f.write(json.dumps(ns).replace('"proprio_mean": [0.0', '"proprio_mean": [NaN'))
    with open(os.path.join(d, "ns_string.json"), "w") as f:
        json.dump({**ns, "action_mean": ["0.1", 0.0]}, f)
    enc = {"name": "test_tiny", "weights_hash": "builtin:test_tiny", "resolution": 42, "mean": [0.485, 0.456, 0.406],
           "std": [0.229, 0.224, 0.225], "grid": [cfg.grid_h, cfg.grid_w], "width": cfg.E}
    with open(os.path.join(d, "enc_nan.json"), "w") as f:
        f.write(json.dumps(enc).replace('"mean": [0.485', '"mean": [NaN'))
    # A billion-laughs alias bomb in the model section: 10 levels of 10 aliases, 10^10 values once expanded.
    lines = ["model:", "  grid_size: 3", "  num_frames_pred: 3", "  predictor: {pred_type: AdaLN, pred_num_heads: 2}",
             "  l0: &l0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 10):
        lines.append(f"  l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]")
    with open(os.path.join(d, "bomb.yaml"), "w") as f:
        f.write("\n".join(lines) + "\n")


def unroll_ref(model, z0, q0, a):
    """The reference's EncPredWM.unroll with ctxt_window = WP and proprio_mode = predict_proprio.

    z0 (S, 1, N, E) context frame, q0 (S, 1, Q) its normalized proprio, a (S, H, A) the plan's model actions.
    Step h appends action h, runs the predictor on the last WP frames / actions / proprio embeddings and appends its
    last output frame: the predicted visual tokens and the predicted per-token proprio embedding (normalized by
    predictor_norm, not re-encoded), fed back as they are. → vis (S, H, N, E), prop (S, H, N, Qe)."""
    c = model.cfg
    zs = [z0]
    qs = [model.encode_proprio(q0)[:, :, None, :].expand(S, 1, c.N, c.Qe)]  # context: the encoded raw proprio, tiled
    vis, prop = [], []
    for h in range(H):
        lo = max(0, h + 1 - WP)
        zw, qw, aw = torch.cat(zs, 1)[:, lo:], torch.cat(qs, 1)[:, lo:], a[:, lo:h + 1]
        v, p = model.forward_qe(zw, aw, qw)
        zs.append(v[:, -1:])
        qs.append(p[:, -1:])
        vis.append(v[:, -1])
        prop.append(p[:, -1])
    return torch.stack(vis, 1), torch.stack(prop, 1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = Config(**CFG)
    g = torch.Generator().manual_seed(4242)
    model = PredictorRef(cfg).double()
    randomize(model, g)

    def rnd(*shape):
        return f32_exact(torch.randn(*shape, generator=g, dtype=torch.float64))

    d = args.out
    ck = official_layout(model)
    torch.save(ck, os.path.join(d, "jepa-latest.pth.tar"))
    torch.save(external_action_layout(ck), os.path.join(d, "jepa-ext.pth.tar"))
    with open(os.path.join(d, "train.yaml"), "w") as f:
        f.write(f"""# model section of an official training config (configs/vjepa_wm/...), reduced
model:
  grid_size: {cfg.grid_h}
  num_frames_pred: {cfg.frames}
  tubelet_size_enc: 1
  action_conditioning: token
  proprio_encoding: feature
  proprio_encoder: {{proprio_tokens: 0, proprio_emb_dim: {cfg.Qe}, prop_mlp: false, proprio_encoder_inpred: false}}
  predictor: {{tubelet_size: 1, pred_num_heads: {cfg.heads}, pred_depth: {cfg.depth}, pred_embed_dim: {cfg.P},
              pred_type: AdaLN, use_SiLU: false, use_rope: true}}
""")

    # The identity of a (fictitious) encoder giving this predictor's 3x3 x 20 features (model.json `encoder`).
    with open(os.path.join(d, "encoder.json"), "w") as f:
        json.dump({"name": "test_tiny", "weights_hash": "builtin:test_tiny", "resolution": 42,
                   "mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225], "grid": [cfg.grid_h, cfg.grid_w],
                   "width": cfg.E}, f)

    # Broken checkpoints: each differs from the good one in one place.
    def bad(name, edit):
        c = {k: (dict(v) if isinstance(v, dict) else v) for k, v in ck.items()}
        edit(c)
        torch.save(c, os.path.join(d, f"bad_{name}.pth.tar"))
    bad("missing", lambda c: c["predictor"].pop("module.predictor_blocks.1.mlp.fc2.weight"))
    bad("shape", lambda c: c["predictor"].update({"module.predictor_blocks.0.attn.qkv.weight": torch.zeros(84, 27)}))
    bad("extra", lambda c: c["predictor"].update({"module.pos_embed": torch.zeros(1, 27, 28)}))
    bad("nan", lambda c: c["predictor"].update(
        {"module.predictor_norm.bias": torch.full((cfg.D,), float("nan"))}))
    bad("nopredictor", lambda c: c.pop("predictor"))
    bad("proprio_mlp", lambda c: c["proprio_encoder"].update({"module.mlp.0.weight": torch.zeros(4, 4)}))
    torch.save({**ck, "hook": CodeOnLoad()}, os.path.join(d, "bad_code.pth.tar"))
    with open(os.path.join(d, "bad_text.pth.tar"), "w") as f:
        f.write("this is not a checkpoint\n")
    for name, epoch in (("epoch_huge", 1e30), ("epoch_2p63", 2 ** 63), ("epoch_true", True)):
        bad(name, lambda c, e=epoch: c.update({"epoch": e}))
    write_bad_zips(d)
    write_bad_side_files(d, cfg)

    # Reference outputs.
    with torch.no_grad():
        z, a, q = rnd(B, T, cfg.N, cfg.E), rnd(B, T, cfg.action_dim), rnd(B, T, cfg.proprio_dim)
        vis, prop, _ = model.forward(z, a, q)
        z0, q0, ua = rnd(S, 1, cfg.N, cfg.E), rnd(S, 1, cfg.proprio_dim), rnd(S, H, cfg.action_dim)
        uvis, uprop = unroll_ref(model, z0, q0, ua)
    entries = [("param." + n, p, "F32") for n, p in model.named_parameters()]
    entries += [("tf.z", z, "F32"), ("tf.a", a, "F32"), ("tf.q", q, "F32"), ("tf.vis", vis, "F64"),
                ("tf.prop", prop, "F64"), ("unroll.z0", z0, "F32"), ("unroll.q0", q0, "F32"), ("unroll.a", ua, "F32"),
                ("unroll.vis", uvis, "F64"), ("unroll.prop", uprop, "F64")]
    meta = {"config": cfg.to_json(), "epoch": str(EPOCH), "unroll": f"S={S} H={H} WP={WP}",
            "generator": "tests/reference/official_checkpoint.py", "torch": torch.__version__}
    write_safetensors(os.path.join(d, "expected.safetensors"), entries, meta)
    print(f"{d}: official-layout checkpoints and expected outputs (D={cfg.D}, {sum(p.numel() for p in model.parameters())}"
          " parameters)")


if __name__ == "__main__":
    main()
