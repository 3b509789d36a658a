#!/usr/bin/python3
"""convert_official.py — an official JEPA-WMs checkpoint (jepa-latest.pth.tar) → a jwm checkpoint directory.
defines: main, convert, OFFICIAL_NORM_STATS, FRAMESKIP, DINO_ENCODERS, ConvertError

  /usr/bin/python3 tools/convert_official.py --checkpoint jepa-latest.pth.tar --env wall \
      (--official-config train.yaml | --heads 16 --grid-size 16 --frames 4) \
      --encoder dinov2_vits14 --encoder-weights dinov2-small/model.safetensors --out DIR

Reads the official layout (jepa-wms-code.md §3.7): a torch.save dict with `predictor` (the AdaLN predictor's state
dict, keys prefixed `module.` by DDP), a separate `proprio_encoder` state dict (legacy name `state_encoder`), an
optional separate `action_encoder` state dict (when the action encoder is outside the predictor) and `epoch`.
Writes the model part of a jwm checkpoint directory (data/checkpoint.h, read by model_checkpoint_read):
  model.safetensors  keys by official name, the proprio encoder prefixed `proprio_encoder.`, metadata
                     `jwm.predictor_config` (model/predictor_io.h)
  norm_stats.json    data/norm_stats.h: the statistics the released checkpoints were trained with
                     (JEPA-WMs DATA_STATS, environments.md §0), or a given file
  model.json         encoder identity (a DINO architecture + the SHA-256 of its weight file, or given), frameskip
                     (A / env action dim), train_frames (the window), epoch and optimizer steps of the checkpoint
  checksums.json     size and SHA-256 of each file above, written last (jwm refuses a checkpoint without it)
The directory is built under a temporary name, fsynced and renamed at the end, so an error never leaves a
complete-looking DIR.

Model dimensions come from the tensor shapes, except those no tensor carries: attention heads, token grid and
the training window (mask size), given by the official training config (`model.predictor.pred_num_heads`,
`model.grid_size`, `model.num_frames_pred`) or by flags. Only the AdaLN predictor (the paper's JEPA-WM, variants
adaln / adaln_zero, proprio feature / token / none) converts; other layouts are refused naming the key.
Bad input → one line on stderr naming the file and key, exit status 1.
"""
import argparse
import hashlib
import json
import math
import os
import pickle
import shutil
import sys
import types

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from safetensors_io import write_safetensors  # noqa: E402

# Normalization statistics of the released checkpoints (JEPA-WMs app/plan_common/datasets/__init__.py DATA_STATS,
# computed from the reference's training datasets; Push-T actions are rel_action / 100, as our env's action).
# DROID/Franka are never normalized in the reference (identity).
OFFICIAL_NORM_STATS = {
    "wall": dict(action_mean=[-0.005565, 0.013198], action_std=[0.752333, 0.746690],
                 proprio_mean=[31.89451, 31.81402], proprio_std=[17.66352, 17.27517]),
    "pointmaze": dict(action_mean=[7.821e-5, 6.004e-4], action_std=[0.576913, 0.577588],
                      proprio_mean=[1.813056, 1.937713, -0.003928, -0.019778],
                      proprio_std=[1.005501, 0.963009, 1.680277, 1.931931]),
    "pusht": dict(action_mean=[-0.0087, 0.0068], action_std=[0.2019, 0.2002],
                  proprio_mean=[236.6155, 264.5674, -2.93032, 2.54308],
                  proprio_std=[101.1202, 87.0112, 74.84556, 74.14009]),
    "droid": dict(action_mean=[0.0] * 7, action_std=[1.0] * 7, proprio_mean=[0.0] * 7, proprio_std=[1.0] * 7),
}

# Env → frameskip f of the official configs (model action = f concatenated env actions).
FRAMESKIP = {"wall": 5, "pointmaze": 5, "pusht": 5, "droid": 1}

# Frozen encoders of the official models as jwm names them (model/encoder_dino.cpp): width, patch, default
# resolution. All use ImageNet mean/std on [0,1] pixels (the JEPA-WM configs' normalization).
DINO_ENCODERS = {"dinov2_vits14": (384, 14, 224), "dinov2_vitb14": (768, 14, 224), "dinov2_vitl14": (1024, 14, 224),
                 "dinov2_vits14_reg": (384, 14, 224), "dinov2_vitb14_reg": (768, 14, 224),
                 "dinov2_vitl14_reg": (1024, 14, 224), "dinov3_vitl16": (1024, 16, 256)}
IMAGENET_MEAN, IMAGENET_STD = [0.485, 0.456, 0.406], [0.229, 0.224, 0.225]

BLOCK_TENSORS = ["norm1.weight", "norm1.bias", "attn.qkv.weight", "attn.qkv.bias", "attn.proj.weight",
                 "attn.proj.bias", "norm2.weight", "norm2.bias", "mlp.fc1.weight", "mlp.fc1.bias", "mlp.fc2.weight",
                 "mlp.fc2.bias", "adaLN_modulation.1.weight", "adaLN_modulation.1.bias"]


class ConvertError(Exception):
    pass


def fail(msg):
    raise ConvertError(msg)


def strip_module(sd, where):
    """DDP prefix `module.` off every key (keys without it are accepted too, as `clean_state_dict` does)."""
    if not isinstance(sd, dict):
        fail(f"{where} is {type(sd).__name__}, expected a state dict (mapping of names to tensors)")
    out = {}
    for k, v in sd.items():
        if not isinstance(k, str):
            fail(f"{where} has a non-string key {k!r}")
        name = k[len("module."):] if k.startswith("module.") else k
        if not isinstance(v, torch.Tensor):
            fail(f"{where} key '{k}' is {type(v).__name__}, expected a tensor")
        if name in out:
            fail(f"{where} key '{k}' duplicates '{name}' once the 'module.' prefix is removed")
        out[name] = (k, v)
    return out


class _TensorsOnlyUnpickler(pickle.Unpickler):
    """Unpickles tensors, containers and numbers only: a checkpoint never runs code. (torch 1.13's weights_only
    loader rejects the plain floats every official checkpoint holds — lr, betas, scaler state.)"""

    def find_class(self, module, name):
        if (module, name) in {("collections", "OrderedDict"), ("torch._utils", "_rebuild_tensor_v2"),
                              ("torch._utils", "_rebuild_parameter"), ("torch", "Size"), ("torch", "device")} \
                or (module == "torch" and name.endswith("Storage")):
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"global '{module}.{name}' is not allowed in a checkpoint")


_tensors_only_pickle = types.ModuleType("tensors_only_pickle")
_tensors_only_pickle.Unpickler = _TensorsOnlyUnpickler
_tensors_only_pickle.load = lambda f, **kw: _TensorsOnlyUnpickler(f, **kw).load()


def load_checkpoint(path):
    if not os.path.isfile(path):
        fail(f"{path}: checkpoint file not found")
    try:
        # torch.load itself cannot do this in 1.13: weights_only rejects floats and a pickle_module argument is
        # ignored (replaced by `pickle`), so read the zip container with the serialization internals it uses.
        with open(path, "rb") as f:
            if not torch.serialization._is_zipfile(f):
                fail(f"{path}: not a zip-format torch.save file (the format of every torch >= 1.6 checkpoint)")
            with torch.serialization._open_zipfile_reader(f) as zf:
                ck = torch.serialization._load(zf, "cpu", _tensors_only_pickle, encoding="utf-8")
    except ConvertError:
        raise
    except Exception as e:  # noqa: BLE001 — torch raises many types; report its message on one line
        msg = " ".join(str(e).split())[:200]
        fail(f"{path}: not a readable PyTorch checkpoint ({type(e).__name__}: {msg})")
    if not isinstance(ck, dict):
        fail(f"{path}: top level is {type(ck).__name__}, expected the official dict with key 'predictor'")
    if "predictor" not in ck:
        fail(f"{path}: no key 'predictor' (keys: {', '.join(sorted(map(str, ck)))}); expected jepa-latest.pth.tar")
    return ck


def read_official_config(path):
    """→ (dict heads, grid, frames, variant; the model section) from the official training YAML."""
    import yaml  # Debian python3-yaml; only needed with --official-config
    if not os.path.isfile(path):
        fail(f"{path}: official config file not found")
    try:
        with open(path) as f:
            y = yaml.safe_load(f)
    except yaml.YAMLError as e:
        fail(f"{path}: not valid YAML ({' '.join(str(e).split())[:200]})")

    def get(keys, default=None, required=True):
        node = y
        for k in keys:
            if not isinstance(node, dict) or k not in node:
                if required:
                    fail(f"{path}: missing key '{'.'.join(keys)}'")
                return default
            node = node[k]
        return node

    pred_type = get(["model", "predictor", "pred_type"])
    if pred_type != "AdaLN":
        fail(f"{path}: key 'model.predictor.pred_type' = {pred_type!r}: only 'AdaLN' (the JEPA-WM predictor) converts")
    tub = get(["model", "predictor", "tubelet_size"], 1, required=False)
    if tub != 1:
        fail(f"{path}: key 'model.predictor.tubelet_size' = {tub!r}: expected 1")
    if get(["model", "proprio_encoder", "proprio_encoder_inpred"], False, required=False):
        fail(f"{path}: key 'model.proprio_encoder.proprio_encoder_inpred' is true: the AdaLN predictor asserts it false")
    factor = get(["model", "predictor", "init_scale_factor_adaln"], 10, required=False)
    dims = dict(heads=int(get(["model", "predictor", "pred_num_heads"])), grid=int(get(["model", "grid_size"])),
                frames=int(get(["model", "num_frames_pred"])), variant="adaln_zero" if factor == 0 else "adaln")
    return dims, y["model"]


def shape_of(entry):
    return list(entry[1].shape)


def sha256_file(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def fsync_path(path):
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_json_synced(path, obj):
    with open(path, "w") as f:
        f.write(json.dumps(obj, indent=2) + "\n")
        f.flush()
        os.fsync(f.fileno())


def write_checksums(d):
    """<d>/checksums.json as jwm's checkpoint_checksums_write lays it out (data/checkpoint.h), with a "sha256"
    digest per file (hashlib; jwm verifies either "digest64" or "sha256"): every regular file of d but itself."""
    files = {}
    for name in sorted(os.listdir(d)):
        p = os.path.join(d, name)
        if name == "checksums.json" or not os.path.isfile(p):
            continue
        files[name] = {"size": os.path.getsize(p), "sha256": sha256_file(p)}
    write_json_synced(os.path.join(d, "checksums.json"), {"format": "jwm-checksums", "format_version": 1, "files": files})


def read_json_object(path, what, keys):
    """A JSON object with at least `keys`; errors name the file and the key."""
    try:
        with open(path) as f:
            obj = json.load(f)
    except (OSError, ValueError) as e:
        fail(f"{path}: cannot read {what} ({' '.join(str(e).split())[:160]})")
    if not isinstance(obj, dict):
        fail(f"{path}: {what} is not a JSON object")
    for k in keys:
        if k not in obj:
            fail(f"{path}: missing key '{k}' in {what}")
    return obj


def optimizer_steps(opt):
    """Optimizer steps taken, from the AdamW state's per-parameter `step` (0 when the checkpoint has none)."""
    try:
        steps = [v.get("step", 0) for v in opt["state"].values() if isinstance(v, dict)]
        return int(max((float(x) for x in steps), default=0))
    except (TypeError, KeyError, AttributeError, ValueError):
        return 0


def encoder_identity(args, E, grid):
    """The frozen encoder the predictor expects (model.json `encoder`, data/checkpoint.h): a DINO architecture by
    name with its weight file's SHA-256 (what jwm records when it loads that file), or an explicit identity."""
    if args.encoder_identity:
        enc = read_json_object(args.encoder_identity, "the encoder identity",
                               ("name", "weights_hash", "resolution", "mean", "std", "grid", "width"))
        where = args.encoder_identity
    else:
        name = args.encoder
        if name not in DINO_ENCODERS:
            fail(f"--encoder {name}: expected one of {', '.join(DINO_ENCODERS)} (or --encoder-identity FILE)")
        width, patch, res0 = DINO_ENCODERS[name]
        res = args.resolution or res0
        if res % patch:
            fail(f"--resolution {res}: not a multiple of {name}'s patch size {patch}")
        if not args.encoder_weights:
            fail(f"--encoder-weights not given: the model.safetensors of {name} that jwm will encode with "
                 "(its SHA-256 identifies the encoder), or --encoder-identity FILE")
        if not os.path.isfile(args.encoder_weights):
            fail(f"{args.encoder_weights}: encoder weight file not found")
        enc = {"name": name, "weights_hash": sha256_file(args.encoder_weights), "resolution": res,
               "mean": IMAGENET_MEAN, "std": IMAGENET_STD, "grid": [res // patch, res // patch], "width": width}
        where = f"--encoder {name} --resolution {res}"
    if enc["width"] != E or list(enc["grid"]) != [grid, grid]:
        fail(f"{where}: encoder gives {enc['grid'][0]}x{enc['grid'][1]} tokens x {enc['width']} but the checkpoint's "
             f"predictor takes {grid}x{grid} x {E}")
    return enc


def convert(args):
    ck = load_checkpoint(args.checkpoint)
    src = args.checkpoint
    pred = strip_module(ck["predictor"], f"{src}: 'predictor'")
    prop_key = "proprio_encoder" if "proprio_encoder" in ck else ("state_encoder" if "state_encoder" in ck else None)
    prop = strip_module(ck[prop_key], f"{src}: '{prop_key}'") if prop_key and ck[prop_key] is not None else None
    act_ext = strip_module(ck["action_encoder"], f"{src}: 'action_encoder'") \
        if ck.get("action_encoder") is not None else None

    # Dimensions no tensor carries.
    dims = dict(heads=args.heads, grid=args.grid_size, frames=args.frames, variant=args.variant)
    model_section = None
    if args.official_config:
        oc, model_section = read_official_config(args.official_config)
        for k, v in oc.items():
            if dims[k] is not None and dims[k] != v:
                flag = {"grid": "--grid-size"}.get(k, "--" + k)
                fail(f"{flag} {dims[k]} contradicts {args.official_config} ({k} = {v})")
            dims[k] = v
    missing = [{"grid": "--grid-size"}.get(k, "--" + k) for k in ("heads", "grid", "frames") if dims[k] is None]
    if missing:
        fail(f"{' '.join(missing)} not given: the checkpoint's tensors do not carry "
             "them; pass --official-config (the run's training YAML) or the flags")
    for k in ("heads", "grid", "frames"):
        if dims[k] <= 0:
            fail(f"{ {'grid': '--grid-size'}.get(k, '--' + k)} = {dims[k]}: expected a positive integer")
    variant = dims["variant"] or "adaln"

    def need(name, where=pred, label="predictor"):
        if name not in where:
            fail(f"{src}: '{label}' has no key '{name}' (with or without 'module.'): not an AdaLN JEPA-WM predictor")
        return where[name]

    if any(k.startswith("transformer.layers.") for k in pred):
        fail(f"{src}: 'predictor' key 'transformer.layers.0...' is the DINO-WM ViTPredictor, which jwm does not load")
    P, E = shape_of(need("predictor_embed.weight"))
    depth = 0
    while f"predictor_blocks.{depth}.norm1.weight" in pred:
        depth += 1
    if depth == 0:
        need("predictor_blocks.0.norm1.weight")
    (D,) = shape_of(need("predictor_blocks.0.norm1.weight"))
    F_ = shape_of(need("predictor_blocks.0.mlp.fc1.weight"))[0]
    need("predictor_blocks.0.adaLN_modulation.1.weight")

    # Action encoder: inside the predictor (Linear) or outside (ProprioceptiveEmbedding Conv1d, kernel 1 = Linear).
    if "action_encoder.weight" in pred:
        if act_ext is not None:
            fail(f"{src}: action encoder both inside 'predictor' and as a separate 'action_encoder'")
        aw, ab = pred["action_encoder.weight"], need("action_encoder.bias")
    elif act_ext is not None:
        for k in act_ext:
            if k not in ("patch_embed.weight", "patch_embed.bias"):
                fail(f"{src}: 'action_encoder' key '{act_ext[k][0]}' is not supported (only patch_embed: no action MLP)")
        aw = need("patch_embed.weight", act_ext, "action_encoder")
        ab = need("patch_embed.bias", act_ext, "action_encoder")
        if aw[1].dim() != 3 or aw[1].shape[2] != 1:
            fail(f"{src}: 'action_encoder' key '{aw[0]}' has shape {list(aw[1].shape)}, expected (D, A, 1)")
        aw = (aw[0], aw[1][:, :, 0])
    else:
        fail(f"{src}: no action encoder: neither 'predictor' key 'action_encoder.weight' nor a separate 'action_encoder'")
    A = aw[1].shape[1]

    # Proprio encoder (always outside the AdaLN predictor): Conv1d(Q → Qe, kernel 1).
    if prop is not None:
        for k in prop:
            if k not in ("patch_embed.weight", "patch_embed.bias"):
                fail(f"{src}: '{prop_key}' key '{prop[k][0]}' is not supported (only patch_embed: no proprio MLP)")
        pw = need("patch_embed.weight", prop, prop_key)
        pb = need("patch_embed.bias", prop, prop_key)
        if pw[1].dim() != 3 or pw[1].shape[2] != 1:
            fail(f"{src}: '{prop_key}' key '{pw[0]}' has shape {list(pw[1].shape)}, expected (Qe, Q, 1)")
        Qe, Q = pw[1].shape[0], pw[1].shape[1]
        if D == P + Qe:
            proprio = "feature"
        elif D == P and Qe == D:
            proprio = "token"
        else:
            fail(f"{src}: '{prop_key}' embeds to Qe = {Qe} but the predictor width D = {D} with embed P = {P} "
                 "matches neither proprio feature (D = P + Qe) nor token (Qe = D = P)")
    else:
        if D != P:
            fail(f"{src}: predictor width D = {D} != embed P = {P} but the checkpoint has no 'proprio_encoder'")
        proprio, Q, Qe = "none", 2, 16  # unused dims, kept at the config defaults

    grid = dims["grid"]
    cfg = dict(variant=variant, encoder_dim=E, embed_dim=P, depth=depth, heads=dims["heads"], mlp_hidden=F_,
               frames=dims["frames"], grid_h=grid, grid_w=grid, action_dim=A, action_embed_dim=10, proprio=proprio,
               proprio_dim=Q, proprio_embed_dim=Qe, ln_eps=1e-6)
    if D % cfg["heads"]:
        fail(f"heads = {cfg['heads']} does not divide the checkpoint's width D = {D}")

    # Every tensor the jwm parameter table expects, with its shape (docs/predictor.md "Parameters").
    expect = []
    if proprio != "none":
        expect += [("proprio_encoder.patch_embed.weight", [Qe, Q, 1], pw), ("proprio_encoder.patch_embed.bias", [Qe], pb)]
    expect += [("predictor_embed.weight", [P, E], None), ("predictor_embed.bias", [P], None),
               ("action_encoder.weight", [D, A], aw), ("action_encoder.bias", [D], ab)]
    block_shapes = {"norm1.weight": [D], "norm1.bias": [D], "attn.qkv.weight": [3 * D, D], "attn.qkv.bias": [3 * D],
                    "attn.proj.weight": [D, D], "attn.proj.bias": [D], "norm2.weight": [D], "norm2.bias": [D],
                    "mlp.fc1.weight": [F_, D], "mlp.fc1.bias": [F_], "mlp.fc2.weight": [D, F_], "mlp.fc2.bias": [D],
                    "adaLN_modulation.1.weight": [6 * D, D], "adaLN_modulation.1.bias": [6 * D]}
    for i in range(depth):
        expect += [(f"predictor_blocks.{i}.{t}", block_shapes[t], None) for t in BLOCK_TENSORS]
    expect += [("predictor_norm.weight", [D], None), ("predictor_norm.bias", [D], None),
               ("predictor_proj.weight", [E, P], None), ("predictor_proj.bias", [E], None)]

    used = set()
    entries = []
    for name, shape, given in expect:
        key, t = given if given is not None else need(name)
        if given is None:
            used.add(name)
        if list(t.shape) != shape:
            fail(f"{src}: key '{key}' has shape {list(t.shape)}, expected {shape} (E={E} P={P} D={D} F={F_} A={A})")
        if not t.is_floating_point():
            fail(f"{src}: key '{key}' has dtype {t.dtype}, expected a floating-point tensor")
        t = t.float()
        if not torch.isfinite(t).all():
            fail(f"{src}: key '{key}' has non-finite values")
        entries.append((name, t, "F32"))
    used.update(["action_encoder.weight", "action_encoder.bias"])
    extra = sorted(pred[k][0] for k in pred if k not in used)
    if extra:
        fail(f"{src}: 'predictor' key '{extra[0]}' is not part of the AdaLN predictor jwm loads"
             + (f" (and {len(extra) - 1} more)" if len(extra) > 1 else ""))

    # Normalization statistics.
    if args.norm_stats:
        stats = read_json_object(args.norm_stats, "normalization statistics",
                                 ("action_mean", "action_std", "proprio_mean", "proprio_std"))
        for k in ("action_mean", "action_std", "proprio_mean", "proprio_std"):
            if not isinstance(stats[k], list):
                fail(f"{args.norm_stats}: key '{k}' is not an array of numbers")
        note = f"from {os.path.basename(args.norm_stats)}"
    else:
        stats = OFFICIAL_NORM_STATS[args.env]
        note = (f"official JEPA-WMs DATA_STATS for {args.env} (the released checkpoints' training statistics)"
                if args.env != "droid" else "identity (the reference never normalizes DROID)")
    a_env = len(stats["action_mean"])
    if A % a_env:
        fail(f"{src}: action encoder input A = {A} is not a multiple of the {a_env} action dims of the statistics "
             f"(A = frameskip x env action dim)")
    frameskip = A // a_env
    if args.env and frameskip != FRAMESKIP[args.env]:
        fail(f"{src}: action encoder input A = {A} = {frameskip} x {a_env} env action dims, but the official {args.env} "
             f"models use frameskip {FRAMESKIP[args.env]} (A = {FRAMESKIP[args.env] * a_env})")
    if proprio != "none" and Q != len(stats["proprio_mean"]):
        fail(f"{src}: '{prop_key}' input Q = {Q} but the statistics have {len(stats['proprio_mean'])} proprio dims")
    for k in ("action_std", "proprio_std"):
        if any(not (isinstance(v, (int, float)) and v > 0 and math.isfinite(v)) for v in stats[k]):
            fail(f"{args.norm_stats or args.env}: '{k}' has a non-positive or non-finite entry")

    encoder = encoder_identity(args, E, grid)

    # Output: build DIR.partial-<pid>, then rename to DIR.
    out = args.out.rstrip("/")
    if os.path.exists(out):
        fail(f"{out}: already exists; refusing to overwrite (remove it or choose another --out)")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        fail(f"{out}: parent directory {parent} does not exist")
    tmp = f"{out}.partial-{os.getpid()}"
    sha = sha256_file(args.checkpoint)
    epoch = ck.get("epoch")
    if not isinstance(epoch, int) or epoch < 0:
        fail(f"{src}: key 'epoch' = {epoch!r}: expected a non-negative integer (epochs completed)")
    model_json = {"format": "jwm-model-checkpoint", "version": 1, "encoder": encoder, "frameskip": frameskip,
                  "train_frames": cfg["frames"], "epoch": epoch, "step": optimizer_steps(ck.get("opt")),
                  "run_config": {"converted_from": {"file": os.path.basename(args.checkpoint), "sha256": sha,
                                                    "tool": "tools/convert_official.py"},
                                 "official_model_config": model_section}}
    try:
        os.makedirs(tmp)
        meta = {"jwm.predictor_config": json.dumps(cfg, sort_keys=True), "format": "pt",
                "jwm.converted_from": f"{os.path.basename(args.checkpoint)} sha256 {sha}"}
        write_safetensors(os.path.join(tmp, "model.safetensors"), entries, meta, fsync=True)
        ns = {"format": "jwm-norm-stats", "version": 1, "action_mean": stats["action_mean"],
              "action_std": stats["action_std"], "proprio_mean": stats["proprio_mean"],
              "proprio_std": stats["proprio_std"], "action_rows": 0, "proprio_rows": 0, "note": note}
        write_json_synced(os.path.join(tmp, "norm_stats.json"), ns)
        write_json_synced(os.path.join(tmp, "model.json"), model_json)
        write_checksums(tmp)  # last: jwm refuses a checkpoint without them (data/checkpoint.h)
        fsync_path(tmp)
        os.rename(tmp, out)
        fsync_path(parent)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    n_params = sum(e[1].numel() for e in entries)
    return (f"{out}: {len(entries)} tensors, {n_params} parameters (E={E} P={P} D={D} depth={depth} heads={cfg['heads']} "
            f"F={F_} grid={grid}x{grid} frames={cfg['frames']} A={A} proprio={proprio} Q={Q} Qe={Qe}), "
            f"epoch {epoch}, frameskip {frameskip}, encoder {encoder['name']}, statistics: {note}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--checkpoint", required=True, help="official jepa-latest.pth.tar (or jepa-e<N>.pth.tar)")
    ap.add_argument("--out", required=True, help="output checkpoint directory (must not exist)")
    ap.add_argument("--env", choices=sorted(OFFICIAL_NORM_STATS),
                    help="official normalization statistics to store (environments.md §0)")
    ap.add_argument("--norm-stats", help="instead of --env: a norm_stats.json (data/norm_stats.h format) to store")
    ap.add_argument("--official-config", help="the run's official training YAML (heads, grid, frames, AdaLN init)")
    ap.add_argument("--heads", type=int, help="attention heads (model.predictor.pred_num_heads; paper: 16)")
    ap.add_argument("--grid-size", type=int, dest="grid_size", help="token grid side (model.grid_size; paper: 16)")
    ap.add_argument("--frames", type=int, help="training window / mask size (model.num_frames_pred; paper: 4)")
    ap.add_argument("--encoder", default="dinov2_vits14",
                    help="frozen encoder the predictor was trained on (default dinov2_vits14, the paper's sims)")
    ap.add_argument("--encoder-weights", dest="encoder_weights",
                    help="that encoder's model.safetensors, as given to `jwm cache --weights` (hashed)")
    ap.add_argument("--resolution", type=int, help="encoder input resolution (default: the encoder's, 224 for DINOv2)")
    ap.add_argument("--encoder-identity", dest="encoder_identity",
                    help="instead of --encoder/--encoder-weights: a JSON encoder identity (model.json 'encoder')")
    ap.add_argument("--variant", choices=["adaln", "adaln_zero"],
                    help="recorded variant (init only; default adaln, or from --official-config)")
    args = ap.parse_args(argv)
    try:
        if (args.env is None) == (args.norm_stats is None):
            fail("give exactly one of --env (official statistics) and --norm-stats FILE")
        print(convert(args))
    except ConvertError as e:
        print(f"convert_official: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
