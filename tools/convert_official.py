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
import io
import json
import math
import os
import pickle
import re
import shutil
import stat
import struct
import sys
import zipfile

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


# dtype of each storage class a checkpoint may name (torch.<Name>Storage), with its element size.
STORAGE_DTYPES = {"FloatStorage": (torch.float32, 4), "DoubleStorage": (torch.float64, 8),
                  "HalfStorage": (torch.float16, 2), "BFloat16Storage": (torch.bfloat16, 2),
                  "LongStorage": (torch.int64, 8), "IntStorage": (torch.int32, 4), "ShortStorage": (torch.int16, 2),
                  "CharStorage": (torch.int8, 1), "ByteStorage": (torch.uint8, 1), "BoolStorage": (torch.bool, 1)}

# Inflated-size budget of the whole zip: torch.save stores its records uncompressed, so a real checkpoint inflates
# to its own size; a re-zipped one (deflated float weights) to little more. Anything beyond this is a zip bomb.
INFLATE_RATIO, INFLATE_SLACK = 4, 64 << 20
# Values an unpickled checkpoint may hold in all (containers count their items): bounds a pickle whose memo
# references multiply a small file into a huge tree (the same budget as YAML aliases below).
MAX_TREE_VALUES = 1 << 22


def short(v, n=80):
    """A value for an error message: one line (a tensor prints over several), at most n characters."""
    return " ".join(str(v).split())[:n]


def is_int(v):
    """An integer that is not a bool (True is an int to Python; no checkpoint field means it)."""
    return isinstance(v, int) and not isinstance(v, bool)


class _StorageType:
    def __init__(self, name):
        self.name, (self.dtype, self.size) = name, STORAGE_DTYPES[name]


class _Storage:
    """One storage record of the zip, read whole: a flat tensor of `numel` elements."""

    def __init__(self, flat, key):
        self.flat, self.key = flat, key


def _rebuild_tensor_v2(storage, offset, size, stride, requires_grad=False, hooks=None, *rest):
    """torch._utils._rebuild_tensor_v2 with every field checked: the view lies inside its storage."""
    if not isinstance(storage, _Storage):
        raise ConvertError(f"a tensor's storage is {type(storage).__name__}, expected a storage record")
    where = f"tensor on storage record 'data/{storage.key}'"
    if not is_int(offset) or offset < 0:
        raise ConvertError(f"{where}: storage offset {offset!r}: expected an integer >= 0")
    if not isinstance(size, tuple) or not isinstance(stride, tuple) or len(size) != len(stride) or len(size) > 16 \
            or not all(is_int(v) and 0 <= v < (1 << 62) for v in size + stride):
        raise ConvertError(f"{where}: size {size!r} / stride {stride!r}: expected two tuples of as many integers >= 0")
    numel = math.prod(size)
    extent = offset + sum((n - 1) * st for n, st in zip(size, stride)) + 1 if numel else 0
    if numel > storage.flat.numel():  # stride 0 would let a 4-byte record be viewed as 2^40 elements
        raise ConvertError(f"{where}: view of {list(size)} has {numel} elements, more than the record's "
                           f"{storage.flat.numel()}")
    if extent > storage.flat.numel():
        raise ConvertError(f"{where}: view of {list(size)} at offset {offset} reaches element {extent}, but the "
                           f"record holds {storage.flat.numel()}")
    return torch.as_strided(storage.flat, size, stride, offset) if numel else storage.flat.new_empty(size)


def _rebuild_parameter(data, requires_grad=False, hooks=None, *rest):
    if not isinstance(data, torch.Tensor):
        raise ConvertError(f"a parameter holds {type(data).__name__}, expected a tensor")
    return data


class _CheckpointUnpickler(pickle._Unpickler):
    """Unpickles tensors, containers and numbers only: a checkpoint never runs code, and every storage is read from
    its zip record by this loader, bounded by the size the record declares (torch's own reader copies `numel`
    elements whatever the record holds: a short record gave a SIGSEGV or heap memory in the weights).
    The pure-Python unpickler, not the C one: C pickle sizes its memo table by the largest index a PUT names, so a
    LONG_BINPUT of 2^31 in a 4 kB pickle made it allocate 16 GiB (tests/tools/fuzz_convert_official.py); Python's
    memo is a dict. Its cost is nothing beside the tensors (a 4 kB pickle per checkpoint)."""

    def __init__(self, f, records):
        super().__init__(f, encoding="utf-8")
        self.records, self.storages = records, {}

    def find_class(self, module, name):
        if (module, name) == ("collections", "OrderedDict"):
            return super().find_class(module, name)
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor_v2
        if (module, name) == ("torch._utils", "_rebuild_parameter"):
            return _rebuild_parameter
        if (module, name) == ("torch", "Size"):
            return tuple
        if module == "torch" and name in STORAGE_DTYPES:
            return _StorageType(name)
        raise pickle.UnpicklingError(f"global '{module}.{name}' is not allowed in a checkpoint")

    def persistent_load(self, pid):
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] in ("storage", b"storage")):
            raise ConvertError(f"persistent id {short(pid)}: expected ('storage', type, key, location, numel)")
        _, st, key, _location, numel = pid
        if not isinstance(st, _StorageType) or not isinstance(key, str) or not is_int(numel) or numel < 0:
            raise ConvertError(f"storage record {short(pid)}: expected (storage type, key, location, numel >= 0)")
        if not re.fullmatch(r"[A-Za-z0-9_.]{1,64}", key):  # torch names them 0, 1, ...; a name is quoted in errors
            raise ConvertError(f"storage key {short(repr(key))}: expected a record name (letters, digits, '_', '.')")
        if key in self.storages:
            got = self.storages[key]
            if got.flat.dtype != st.dtype or got.flat.numel() != numel:
                raise ConvertError(f"storage record 'data/{key}' is declared twice, as {got.flat.numel()} x "
                                   f"{got.flat.dtype} and as {numel} x {st.dtype}")
            return got
        info = self.records.get(f"data/{key}")
        if info is None:
            raise ConvertError(f"storage record 'data/{key}' is missing from the zip")
        if info.file_size != numel * st.size:
            raise ConvertError(f"storage record 'data/{key}' holds {info.file_size} bytes, but its {st.name} "
                               f"declares {numel} elements ({numel * st.size} bytes)")
        buf = bytearray(self.zf.read(info))  # zipfile checks the CRC and never returns more than file_size
        if len(buf) != info.file_size:
            raise ConvertError(f"storage record 'data/{key}': read {len(buf)} of {info.file_size} bytes")
        flat = torch.frombuffer(buf, dtype=st.dtype) if numel else torch.empty(0, dtype=st.dtype)
        self.storages[key] = _Storage(flat, key)
        return self.storages[key]


def tree_check_size(obj, what, budget=MAX_TREE_VALUES):
    """Counts the values of a loaded tree, shared references counted each time they are reached (as json.dumps and
    every walk reaches them), and fails beyond `budget`: an alias or memo bomb is an error within a second."""
    stack, n = [obj], 0
    while stack:
        v = stack.pop()
        n += 1
        if n > budget:
            fail(f"{what}: expands to more than {budget} values (repeated aliases or references?)")
        if isinstance(v, dict):
            stack.extend(v.keys())
            stack.extend(v.values())
        elif isinstance(v, (list, tuple)):
            stack.extend(v)


def open_regular(path, what):
    """Opens an input file for reading: a regular file, or one line (a FIFO would block open() forever)."""
    try:
        st = os.stat(path)
    except OSError as e:
        fail(f"{path}: {what} not found ({e.strerror})")
    if not stat.S_ISREG(st.st_mode):
        fail(f"{path}: {what} is not a regular file")
    try:
        return open(path, "rb")
    except OSError as e:
        fail(f"{path}: cannot open {what} ({e.strerror})")


def read_torch_zip(f, file_size, src):
    """The dict a zip-format torch.save wrote to `f` (file_size bytes), every record bounded before it is read."""
    try:
        zf = zipfile.ZipFile(f)
        infos = zf.infolist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, NotImplementedError, struct.error) as e:
        fail(f"{src}: not a zip-format torch.save file, the format of every torch >= 1.6 checkpoint "
             f"({' '.join(str(e).split())[:120]})")
    names = [i.filename for i in infos]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        fail(f"{src}: zip record '{dup}' appears twice")
    pkl = [n for n in names if n.endswith("/data.pkl") and n.count("/") == 1]
    if len(pkl) != 1:
        fail(f"{src}: expected one '<name>/data.pkl' record in the zip, found {len(pkl)}")
    prefix = pkl[0][:-len("data.pkl")]
    budget = INFLATE_RATIO * file_size + INFLATE_SLACK
    total = 0
    for i in infos:
        if i.header_offset + i.compress_size > file_size or i.compress_size < 0 or i.file_size < 0:
            fail(f"{src}: zip record '{i.filename}' declares {i.compress_size} bytes at offset {i.header_offset}, "
                 f"beyond the file's {file_size} bytes")
        total += i.file_size
    if total > budget:
        fail(f"{src}: the zip's records inflate to {total} bytes, more than {INFLATE_RATIO} x the file's {file_size} "
             f"bytes + {INFLATE_SLACK >> 20} MiB (torch.save stores them uncompressed: a zip bomb?)")
    records = {n[len(prefix):]: i for n, i in zip(names, infos) if n.startswith(prefix)}
    try:
        up = _CheckpointUnpickler(io.BytesIO(zf.read(records["data.pkl"])), records)
        up.zf = zf
        ck = up.load()
        tree_check_size(ck, f"{src}: data.pkl")
    except ConvertError as e:
        fail(f"{src}: {e}")
    except RecursionError:
        fail(f"{src}: data.pkl nests too deeply")
    except Exception as e:  # noqa: BLE001 — a damaged pickle or zip raises many types; report it on one line
        msg = " ".join(str(e).split())[:200]
        fail(f"{src}: not a readable PyTorch checkpoint ({type(e).__name__}: {msg})")
    return ck


def load_checkpoint(path):
    with open_regular(path, "checkpoint file") as f:
        ck = read_torch_zip(f, os.fstat(f.fileno()).st_size, path)
    if not isinstance(ck, dict):
        fail(f"{path}: top level is {type(ck).__name__}, expected the official dict with key 'predictor'")
    if "predictor" not in ck:
        fail(f"{path}: no key 'predictor' (keys: {', '.join(sorted(map(str, ck)))[:200]}); expected jepa-latest.pth.tar")
    return ck


def read_official_config(path):
    """→ (dict heads, grid, frames, variant; the model section) from the official training YAML."""
    import yaml  # Debian python3-yaml; only needed with --official-config
    try:
        with open_regular(path, "official config file") as f:
            y = yaml.safe_load(f)
    except yaml.YAMLError as e:
        fail(f"{path}: not valid YAML ({' '.join(str(e).split())[:200]})")
    except (RecursionError, UnicodeDecodeError) as e:
        fail(f"{path}: not valid YAML ({type(e).__name__})")
    # Aliases are shared, not copied, by safe_load: the tree is small in memory, but the model section is written
    # into model.json, where json.dumps expands every alias (a 1 kB alias bomb was a MemoryError after 72 s).
    tree_check_size(y, path, budget=100000)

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
    if isinstance(factor, bool) or not isinstance(factor, (int, float)) or not math.isfinite(factor):
        fail(f"{path}: key 'model.predictor.init_scale_factor_adaln' = {factor!r}: expected a finite number")

    def dim(keys):
        v = get(keys)
        if not is_int(v) or not 1 <= v <= 4096:
            fail(f"{path}: key '{'.'.join(keys)}' = {v!r}: expected an integer 1..4096")
        return v
    dims = dict(heads=dim(["model", "predictor", "pred_num_heads"]), grid=dim(["model", "grid_size"]),
                frames=dim(["model", "num_frames_pred"]), variant="adaln_zero" if factor == 0 else "adaln")
    json_check(y["model"], f"{path}: key 'model'")
    return dims, y["model"]


def json_check(v, where):
    """v is plain JSON (it is copied into model.json): dicts with string keys, lists, strings, finite numbers, bools,
    null. (YAML also gives dates, bytes and .nan, which json.dumps would refuse or write as invalid JSON.)"""
    if isinstance(v, dict):
        for k, x in v.items():
            if not isinstance(k, str):
                fail(f"{where}: key {k!r} is not a string")
            json_check(x, f"{where}.{k}")
    elif isinstance(v, list):
        for i, x in enumerate(v):
            json_check(x, f"{where}[{i}]")
    elif isinstance(v, float) and not math.isfinite(v):
        fail(f"{where} = {v!r}: expected a finite number")
    elif not (v is None or isinstance(v, (str, int, float, bool))):
        fail(f"{where} is {type(v).__name__}: expected JSON (mapping, list, string, number, bool or null)")


def number_list(v, where, n=None, positive=False):
    """A list of finite numbers (not bools, not strings), of length n if given, all > 0 if positive."""
    ok = isinstance(v, list) and (n is None or len(v) == n) and len(v) > 0 and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and (x > 0 or not positive)
        and abs(x) < 3e38 for x in v)  # float32 range: jwm stores them as float
    if not ok:
        fail(f"{where} = {short(v)}: expected {'a list of' if n is None else f'{n}'} finite "
             f"{'positive ' if positive else ''}numbers")
    return v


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
    def no_constant(c):
        fail(f"{path}: {what} holds {c}: expected finite numbers (JSON has no NaN or Infinity)")
    try:
        with open_regular(path, what) as f:
            obj = json.loads(f.read(1 << 24).decode("utf-8"), parse_constant=no_constant)
    except (OSError, ValueError, RecursionError) as e:
        fail(f"{path}: cannot read {what} ({' '.join(str(e).split())[:160]})")
    if not isinstance(obj, dict):
        fail(f"{path}: {what} is not a JSON object")
    for k in keys:
        if k not in obj:
            fail(f"{path}: missing key '{k}' in {what}")
    return obj


def optimizer_steps(opt, src):
    """Optimizer steps taken, from the AdamW state's per-parameter `step` (0 when the checkpoint has none)."""
    try:
        steps = [v.get("step", 0) for v in opt["state"].values() if isinstance(v, dict)]
    except (TypeError, KeyError, AttributeError, ValueError):
        return 0
    best = 0
    for x in steps:
        if isinstance(x, torch.Tensor) and x.numel() == 1 and (x.is_floating_point() or not x.dtype == torch.bool):
            x = x.item()
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not (0 <= x <= 1e15) or x != int(x):
            fail(f"{src}: key 'opt.state.*.step' = {short(x)}: expected an integer 0..10^15 (optimizer steps)")
        best = max(best, int(x))
    return best


def encoder_identity(args, E, grid):
    """The frozen encoder the predictor expects (model.json `encoder`, data/checkpoint.h): a DINO architecture by
    name with its weight file's SHA-256 (what jwm records when it loads that file), or an explicit identity."""
    if args.encoder_identity:
        enc = read_json_object(args.encoder_identity, "the encoder identity",
                               ("name", "weights_hash", "resolution", "mean", "std", "grid", "width"))
        where = args.encoder_identity
        for k in ("name", "weights_hash"):
            if not isinstance(enc[k], str) or not enc[k]:
                fail(f"{where}: key '{k}' = {short(enc[k])}: expected a non-empty string")
        for k in ("resolution", "width"):
            if not is_int(enc[k]) or not 1 <= enc[k] <= 1 << 16:
                fail(f"{where}: key '{k}' = {short(enc[k])}: expected an integer 1..65536")
        number_list(enc["mean"], f"{where}: key 'mean'", 3)
        number_list(enc["std"], f"{where}: key 'std'", 3, positive=True)
        if not isinstance(enc["grid"], list) or len(enc["grid"]) != 2 or not all(
                is_int(g) and 1 <= g <= 4096 for g in enc["grid"]):
            fail(f"{where}: key 'grid' = {short(enc['grid'])}: expected two integers 1..4096")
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


def convert(args, ck=None, write=True):
    """Converts args.checkpoint (or the already loaded dict `ck`); write=False validates everything and stops before
    the output (the fuzz harness, tests/tools/fuzz_convert_official.py)."""
    src = args.checkpoint
    if ck is None:
        ck = load_checkpoint(src)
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
        if not 1 <= dims[k] <= 4096:
            fail(f"{ {'grid': '--grid-size'}.get(k, '--' + k)} = {dims[k]}: expected an integer 1..4096")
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
            number_list(stats[k], f"{args.norm_stats}: key '{k}'", positive=k.endswith("std"))
        for q in ("action", "proprio"):
            if len(stats[q + "_mean"]) != len(stats[q + "_std"]):
                fail(f"{args.norm_stats}: key '{q}_std' has {len(stats[q + '_std'])} entries, '{q}_mean' "
                     f"{len(stats[q + '_mean'])}: expected one std per mean")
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

    encoder = encoder_identity(args, E, grid)
    epoch = ck.get("epoch")
    if not is_int(epoch) or not 0 <= epoch <= 1000000:
        fail(f"{src}: key 'epoch' = {short(epoch)}: expected an integer 0..10^6 (epochs completed)")
    step = optimizer_steps(ck.get("opt"), src)
    if not write:
        return None

    # Output: build DIR.partial-<pid>, then rename to DIR.
    out = args.out.rstrip("/")
    if not out:
        fail(f"--out '{args.out}': expected a new directory's path")
    if os.path.lexists(out):  # also a dangling symlink: rename() would not replace it with a directory
        fail(f"{out}: already exists{' (a dangling symlink)' if not os.path.exists(out) else ''}; refusing to "
             "overwrite (remove it or choose another --out)")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        fail(f"{out}: parent directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        fail(f"{out}: parent directory {parent} is not writable")
    tmp = f"{out}.partial-{os.getpid()}"
    sha = sha256_file(args.checkpoint)
    model_json = {"format": "jwm-model-checkpoint", "version": 1, "encoder": encoder, "frameskip": frameskip,
                  "train_frames": cfg["frames"], "epoch": epoch, "step": step,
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
    except OSError as e:  # a full disk, a directory made read-only meanwhile: one line, nothing left behind
        shutil.rmtree(tmp, ignore_errors=True)
        fail(f"{out}: cannot write the checkpoint ({e.strerror or e}{': ' + str(e.filename) if e.filename else ''})")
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
        print(f"convert_official: error: {short(e, 2000)}", file=sys.stderr)  # one line, whatever it quotes
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
