#!/usr/bin/python3
"""fuzz_convert_official.py — a bounded random-mutation fuzz loop over tools/convert_official.py's record table.
defines: main, record_table, build_zip, mutate

  /usr/bin/python3 tests/tools/fuzz_convert_official.py [--inputs 10000] [--seed 1]   (ctest: tools_fuzz_convert_official)

The seed input is the official-layout checkpoint of tests/reference/official_checkpoint.py (random weights). Its zip
is taken apart into the record table (name → bytes: data.pkl, one record per storage, version), and each input
mutates that table — storage records cut, extended, dropped, duplicated or renamed; bytes of the pickle (which
holds every storage's type, key and numel and every tensor's offset, size and stride) flipped, inserted, deleted
or overwritten with boundary integers; records deflated — and zips it again with valid CRCs (a few inputs also
flip bytes of the zip's own headers). Each input goes through the converter's reader (read_torch_zip) and, when
that accepts it, through every check of the conversion short of writing (convert(..., write=False)).

A finding is any exception other than the converter's one-line ConvertError, or an input taking over 5 s; the
harness prints the input's index and seed and exits 1 (rerun with --only N to reproduce one). Inputs are made
from one SplitMix-free Python RNG seeded per input, so a run is reproducible.
"""
import argparse
import io
import os
import random
import struct
import sys
import time
import types
import warnings
import zipfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "..")
sys.path.insert(0, os.path.join(ROOT, "tools"))
sys.path.insert(0, os.path.join(ROOT, "tests", "reference"))

import torch  # noqa: E402

import convert_official as co  # noqa: E402
from gen_golden import randomize  # noqa: E402
from official_checkpoint import CFG, official_layout  # noqa: E402
from predictor_ref import Config, PredictorRef  # noqa: E402

BOUNDARY = [0, 1, 2, 0x7f, 0x80, 0xff, 0xffff, 0x7fffffff, 0xffffffff, 1 << 62, (1 << 63) - 1, 1 << 63, (1 << 64) - 1]


def seed_checkpoint():
    """The official layout's torch.save bytes (what official_checkpoint.py writes as jepa-latest.pth.tar)."""
    torch.manual_seed(0)
    model = PredictorRef(Config(**CFG)).double()
    randomize(model, torch.Generator().manual_seed(4242))
    buf = io.BytesIO()
    torch.save(official_layout(model), buf)
    return buf.getvalue()


def record_table(data):
    """[(name, bytes)] of a zip, in file order."""
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        return [(i.filename, z.read(i)) for i in z.infolist()]


def build_zip(table, deflate=()):
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as z:
        for name, b in table:
            z.writestr(zipfile.ZipInfo(name), b, zipfile.ZIP_DEFLATED if name in deflate else zipfile.ZIP_STORED)
    return out.getvalue()


def mutate_bytes(rng, b):
    b = bytearray(b)
    for _ in range(rng.choice((1, 1, 2, 4, 8))):
        op = rng.randrange(6)
        pos = rng.randrange(len(b) + 1)
        if op == 0 and b:  # flip a bit
            b[min(pos, len(b) - 1)] ^= 1 << rng.randrange(8)
        elif op == 1 and b:  # overwrite a byte
            b[min(pos, len(b) - 1)] = rng.randrange(256)
        elif op == 2:  # insert bytes
            b[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 5)))
        elif op == 3 and b:  # delete bytes
            del b[pos:pos + rng.randrange(1, 5)]
        elif op == 4:  # a boundary integer, little-endian, over 1, 4 or 8 bytes (pickle's BININT1/BININT/LONG1)
            w = rng.choice((1, 4, 8))
            v = rng.choice(BOUNDARY) & ((1 << (8 * w)) - 1)
            b[pos:pos + w] = v.to_bytes(w, "little")
        else:  # duplicate a slice
            n = rng.randrange(1, 32)
            b[pos:pos] = b[max(0, pos - n):pos]
    return bytes(b)


def mutate(rng, table):
    """One mutated input: the zip bytes."""
    table = list(table)
    deflate = set()
    storages = [i for i, (n, _) in enumerate(table) if "/data/" in n]
    pkl = next(i for i, (n, _) in enumerate(table) if n.endswith("/data.pkl"))
    for _ in range(rng.choice((1, 1, 1, 2, 3))):
        op = rng.randrange(9)
        i = rng.choice(storages)
        name, b = table[i]
        if b is None:  # dropped by an earlier mutation of this input
            continue
        if op <= 2:  # the pickle: storage declarations, tensor views, keys, values
            table[pkl] = (table[pkl][0], mutate_bytes(rng, table[pkl][1]))
        elif op == 3:  # a storage record cut short or extended
            n = rng.choice((0, 1, len(b) // 2, len(b) - 1, len(b) + 1, 2 * len(b)))
            table[i] = (name, (b * 3)[:n])
        elif op == 4:  # a storage record dropped
            table[i] = (name + ".gone", b) if rng.random() < 0.5 else (name, None)
        elif op == 5:  # two records under one name, or a record renamed onto another's key
            j = rng.choice(storages)
            table.append((table[j][0], b)) if rng.random() < 0.5 else table.__setitem__(i, (table[j][0], b))
        elif op == 6:  # storage bytes rewritten (NaN, Inf, garbage): values the converter must check
            table[i] = (name, mutate_bytes(rng, b) if rng.random() < 0.5 else b"\xff" * len(b))
        elif op == 7:  # deflated records (the reader must bound what they inflate to)
            deflate.add(name)
        else:  # another prefix or a stray record
            table.append((rng.choice(("other/data.pkl", "jepa-latest/data/999", "x")), b[:64]))
    data = build_zip([(n, b) for n, b in table if b is not None], deflate)
    if rng.random() < 0.05:  # the zip's own headers and directory
        data = mutate_bytes(rng, data)
    return data


def run_one(data, args):
    """→ (the finding or None, whether the input converted)."""
    t0 = time.monotonic()
    converted = False
    try:
        ck = co.read_torch_zip(io.BytesIO(data), len(data), "fuzz.pth.tar")
        if isinstance(ck, dict) and "predictor" in ck:
            co.convert(args, ck=ck, write=False)
            converted = True
    except co.ConvertError as e:
        if "\n" in str(e):
            return f"a multi-line error: {str(e)!r}", False
    except Exception as e:  # noqa: BLE001 — anything else is a finding
        return f"{type(e).__name__}: {' '.join(str(e).split())[:300]}", False
    if time.monotonic() - t0 > 5:
        return f"took {time.monotonic() - t0:.1f} s", converted
    return None, converted


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--inputs", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--only", type=int, default=None, help="run input N only")
    a = ap.parse_args()
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")  # zipfile warns of the duplicate names the mutations make on purpose
    table = record_table(seed_checkpoint())
    enc = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"fuzz_convert_encoder_{os.getpid()}.json")
    with open(enc, "w") as f:
        f.write('{"name": "test_tiny", "weights_hash": "builtin:test_tiny", "resolution": 42, '
                '"mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225], "grid": [3, 3], "width": 20}')
    args = types.SimpleNamespace(checkpoint="fuzz.pth.tar", out="unused", env="wall", norm_stats=None,
                                 official_config=None, heads=2, grid_size=3, frames=3, encoder="dinov2_vits14",
                                 encoder_weights=None, resolution=None, encoder_identity=enc, variant=None)
    # The seed input itself must convert: otherwise every input would stop at the same early check.
    assert run_one(build_zip(table), args) == (None, True), run_one(build_zip(table), args)
    t0 = time.monotonic()
    accepted = findings = 0
    indices = [a.only] if a.only is not None else range(a.inputs)
    for n in indices:
        rng = random.Random(a.seed * 1000003 + n)
        data = mutate(rng, table)
        f, converted = run_one(data, args)
        accepted += converted  # harmless mutations (e.g. a flipped bit inside a float) convert
        if f is not None:
            findings += 1
            print(f"fuzz_convert_official: finding at input {n} (--seed {a.seed} --only {n}): {f}")
            if findings >= 10:
                break
    os.remove(enc)
    dt = time.monotonic() - t0
    print(f"fuzz_convert_official: {len(indices)} inputs in {dt:.1f} s, {accepted} converted, {findings} findings")
    return 1 if findings else 0


if __name__ == "__main__":
    sys.exit(main())
