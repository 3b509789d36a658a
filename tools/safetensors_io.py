"""safetensors_io.py — the safetensors file format in plain Python (struct + json + numpy), for the converter and
the PyTorch references (Debian has no `safetensors` package).
defines: DTYPES, to_bytes, write_safetensors, read_safetensors

Layout: u64 little-endian header size, JSON header (metadata first, then the tensors in file order) padded with
spaces to a multiple of 8, then the byte buffer. The C++ reader is model/safetensors.h.
"""
import json
import os
import struct

import numpy as np
import torch

DTYPES = {"F64": ("<f8", 8), "F32": ("<f4", 4), "F16": ("<f2", 2), "I64": ("<i8", 8), "U8": ("u1", 1),
          "BF16": (None, 2)}


def to_bytes(t, dtype):
    """A torch tensor or numpy array → its bytes as `dtype` (little-endian)."""
    if isinstance(t, np.ndarray):
        assert dtype != "BF16", "BF16 from numpy"
        return np.ascontiguousarray(t.astype(DTYPES[dtype][0])).tobytes()
    t = t.detach().cpu().contiguous()
    if dtype == "BF16":
        return t.to(torch.bfloat16).view(torch.int16).numpy().astype("<i2").tobytes()
    return np.ascontiguousarray(t.numpy().astype(DTYPES[dtype][0])).tobytes()


def write_safetensors(path, entries, metadata, fsync=False, metadata_last=False):
    """entries: list of (name, tensor or numpy array, dtype) in file order; metadata: dict str → str, or None for
    none. The header lists the metadata first (metadata_last=True: after the tensors, as dino_ref.py's files do).

    Writes path + ".partial" and renames it, so `path` is never a half-written file; fsync=True also flushes the
    data to disk before the rename (for checkpoints that must survive a crash)."""
    header = {}
    if metadata is not None and not metadata_last:
        header["__metadata__"] = {k: str(v) for k, v in sorted(metadata.items())}
    blobs, off, seen = [], 0, set()
    for name, t, dtype in entries:
        assert name not in seen, name
        seen.add(name)
        b = to_bytes(t, dtype)
        shape = list(t.shape)
        assert len(b) == int(np.prod(shape, dtype=np.int64)) * DTYPES[dtype][1], name
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    if metadata is not None and metadata_last:
        header["__metadata__"] = {k: str(v) for k, v in sorted(metadata.items())}
    h = json.dumps(header, separators=(",", ":")).encode("utf-8")
    h += b" " * ((8 - len(h) % 8) % 8)
    tmp = path + ".partial"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for b in blobs:
            f.write(b)
        if fsync:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)


def read_safetensors(path):
    """→ (dict name → float64 tensor, metadata)."""
    with open(path, "rb") as f:
        raw = f.read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n])
    meta = header.pop("__metadata__", {})
    buf = raw[8 + n:]
    out = {}
    for name, e in header.items():
        b, end = e["data_offsets"]
        if e["dtype"] == "BF16":
            i16 = torch.from_numpy(np.frombuffer(buf[b:end], dtype="<i2").copy())
            t = i16.view(torch.bfloat16).double()
        else:
            t = torch.from_numpy(np.frombuffer(buf[b:end], dtype=DTYPES[e["dtype"]][0]).astype(np.float64))
        out[name] = t.reshape(e["shape"])
    return out, meta
