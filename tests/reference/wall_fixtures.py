#!/usr/bin/env python3
"""wall_fixtures.py — re-creates the two PyTorch-derived Wall fixtures of tests/eval/envs/test_env_wall.cpp:

  1. TEST(WallStep, MatchesTorchTranscriptionOfCheckWallIntersect): expected (x, y) after one step, and
  2. TEST(WallRender, MatchesTorchTranscriptionPixelForPixel): checksums of the 65×65 and 224×224 renders,

from a PyTorch 1.13 transcription of the reference (DINO-WM / JEPA-WMs DotWall; ../shared/reference/
environments.md §1.3 dynamics, §1.4 rendering; jepa-wms-code.md §5.1).

Run: /usr/bin/python3 tests/reference/wall_fixtures.py            (prints the rows as C++ initializers)
     /usr/bin/python3 tests/reference/wall_fixtures.py --check    (exit 1 unless every recomputed number equals the test's)

Inputs come from the test file itself: the step rows' (px, py, ax, ay) were drawn at random when the fixture was
made and that RNG was not recorded, so the script reads them (and the render positions) from test_env_wall.cpp and
recomputes only the outputs. --check compares exactly (doubles with ==; 17 significant digits parse back exactly).

Transcription notes (what decides the last bit):
- Positions and actions are float64 tensors; p2 = p1 + a·2.
- The layout is the env's: wall_x = torch.tensor(32), hole_y = torch.tensor(30) — int64 tensors — so the middle
  wall's faces (29, 35) and the door edges (26, 34) are int64 tensors, while the borders (border_wall_loc − 1 = 4,
  img_size − border_wall_loc = 60) are Python ints. Hence the 0.3 inset off a middle-wall face is
  int64 tensor ± Python float, which PyTorch evaluates in float32 (28.700000762939453, 35.29999923706055), and off
  a border it stays double (4.3, 59.7).
- Hit points are built as float64 2-vectors; the ±0.5 "noise" is torch.ones(2) · 0.5 (float32, exact) added to them
  (promotes to float64). Closest hit by torch.norm; clamp with torch.clamp; sign with torch.sign.
- Dot: float32 linspace grid minus the float64 position (→ float64), .norm(dim=-1).pow(2) / (2σσ), exp, / (2πσσ),
  / max (DotWall._render_dot's order); v = (D·255).to(uint8) (truncation); G = B = 255 − v off the walls.
- 224: the uint8 image as float32 (torchvision's resize of a uint8 tensor), F.interpolate(bilinear,
  align_corners=False), round() (half to even), back to uint8.
- Checksums are over the HWC byte order of the C++ renderer ((y·W + x)·3 + c), the reference's CHW image permuted.
"""
import math
import re
import sys

import torch
import torch.nn.functional as F

torch.set_num_threads(1)

# DEFAULT_CFG (environments.md §1.1)
IMG = 65
DOT_STD = 1.7
BORDER_WALL_LOC = 5
WALL_WIDTH = 6
DOOR_SPACE = 4
WALL_X = torch.tensor(32)  # int64, as DotWall._generate_wall's layout tensors
HOLE_Y = torch.tensor(30)


# --- §1.3 dynamics -------------------------------------------------------------------------------------------

def hit_vertical(p1, p2, w, hole):
    """Line p1→p2 against the vertical line x = w (crossing or touching). Returns the hit point or None."""
    if not (torch.sign(p1[0] - w) * torch.sign(p2[0] - w) <= 0.1):
        return None
    d = p2 - p1
    k = d[1] / d[0]
    c = p1[1] - k * p1[0]
    y = k * w + c
    if hole is None or y < hole - DOOR_SPACE or y > hole + DOOR_SPACE:
        return torch.tensor([float(w), y.item()], dtype=torch.float64)
    return None  # through the door


def hit_horizontal(p1, p2, w):
    """Line p1→p2 against the horizontal line y = w (horizontal lines have no holes)."""
    if not (torch.sign(p1[1] - w) * torch.sign(p2[1] - w) <= 0.1):
        return None
    d = p2 - p1
    k = d[1] / d[0]
    c = p1[1] - k * p1[0]
    x = (w - c) / k
    return torch.tensor([x.item(), float(w)], dtype=torch.float64)


def wall_step(p1, a):
    """One DotWall.step: p2 = p1 + 2a, then check_wall_intersect(p1, p2). p1, a: float64 (2,) tensors."""
    p2 = p1 + a * 2
    left_face, right_face = WALL_X - WALL_WIDTH // 2, WALL_X + WALL_WIDTH // 2  # int64 tensors 29, 35
    door_lo, door_hi = HOLE_Y - DOOR_SPACE, HOLE_Y + DOOR_SPACE                 # int64 tensors 26, 34

    # Door-frame edges first (no clamping on this path).
    if p2[1] - p1[1] > 0 and p2[1] > door_hi and p1[1] < door_hi:
        h = hit_horizontal(p1, p2, door_hi)
        if h is not None and left_face <= h[0] and h[0] <= right_face:
            noise = torch.ones(2) * 0.5
            noise[1] = noise[1].abs() * -1
            return h + noise
    if p2[1] - p1[1] < 0 and p2[1] < door_lo and p1[1] > door_lo:
        h = hit_horizontal(p1, p2, door_lo)
        if h is not None and left_face <= h[0] and h[0] <= right_face:
            noise = torch.ones(2) * 0.5
            noise[1] = noise[1].abs()
            return h + noise

    # Bounding walls of the room containing p1.
    left, left_hole = BORDER_WALL_LOC - 1, None
    right, right_hole = IMG - BORDER_WALL_LOC, None
    if WALL_X > p1[0]:
        right, right_hole = left_face, HOLE_Y
    else:
        left, left_hole = right_face, HOLE_Y
    top, bottom = BORDER_WALL_LOC - 1, IMG - BORDER_WALL_LOC

    v = hit_vertical(p1, p2, left, left_hole)
    if v is None:
        v = hit_vertical(p1, p2, right, right_hole)
    h = hit_horizontal(p1, p2, top)
    if h is None:
        h = hit_horizontal(p1, p2, bottom)

    if v is not None:
        v_noise = torch.ones(2) * 0.5
        v_noise[0] = v_noise[0].abs() * torch.sign(p1[0] - v[0])
    if h is not None:
        h_noise = torch.ones(2) * 0.5
        h_noise[1] = h_noise[1].abs() * torch.sign(p1[1] - h[1])

    if v is not None and h is not None:
        hit, noise = (v, v_noise) if torch.norm(p1 - v) < torch.norm(p1 - h) else (h, h_noise)
    elif v is not None:
        hit, noise = v, v_noise
    elif h is not None:
        hit, noise = h, h_noise
    else:
        return p2

    q = hit + noise
    q[0] = torch.clamp(q[0], min=left, max=right)
    q[1] = torch.clamp(q[1], min=top, max=bottom)
    if q[0] <= left:
        q[0] = left + 0.3
    if q[0] >= right:
        q[0] = right - 0.3
    if q[1] <= top:
        q[1] = top + 0.3
    if q[1] >= bottom:
        q[1] = bottom - 0.3
    return q


# --- §1.4 rendering ------------------------------------------------------------------------------------------

def render_walls():
    """(65, 65) float mask, row = y, col = x: 1 on the middle wall (outside the door) and on the border lines."""
    r = torch.arange(0, IMG)
    gx, gy = torch.meshgrid(r, r, indexing="xy")
    half = WALL_WIDTH // 2
    wall = (gx >= WALL_X - half) & (gx <= WALL_X + half)
    door = (HOLE_Y - DOOR_SPACE <= gy) & (gy <= HOLE_Y + DOOR_SPACE)
    res = (wall & ~door).float()
    res[:, BORDER_WALL_LOC - 1] = 1
    res[:, -BORDER_WALL_LOC] = 1
    res[BORDER_WALL_LOC - 1, :] = 1
    res[-BORDER_WALL_LOC, :] = 1
    return res


def render_dot(pos):
    """(65, 65) float64 Gaussian at integer pixel coordinates, divided by its grid maximum. pos: float64 (2,)."""
    lin = torch.linspace(0, IMG - 1, steps=IMG)  # float32 (default dtype), exact integers
    xx, yy = torch.meshgrid(lin, lin, indexing="xy")
    c = torch.stack([xx, yy], dim=-1)  # (65, 65, 2) float32; minus the float64 position → float64
    img = torch.exp(-(c - pos).norm(dim=-1).pow(2) / (2 * DOT_STD * DOT_STD)) / (2 * math.pi * DOT_STD * DOT_STD)
    return img / img.max()


def channels_to_img(wall_img, dot_img):
    """(3, 65, 65) uint8: white, walls black, elsewhere (255, 255 − v, 255 − v) with v = uint8(255·D)."""
    h, w = wall_img.shape
    rgb = torch.ones((3, h, w), dtype=torch.uint8) * 255
    wall_mask = wall_img == 1
    rgb[:, wall_mask] = torch.tensor([0, 0, 0], dtype=torch.uint8).unsqueeze(1)
    free = wall_img == 0
    v = (dot_img * 255).to(torch.uint8)
    rgb[1, free] = 255 - v[free]
    rgb[2, free] = 255 - v[free]
    return rgb


def render(pos, size):
    """HWC uint8 (size, size, 3) frame of the dot at pos (a pair of Python floats)."""
    chw = channels_to_img(render_walls(), render_dot(torch.tensor(pos, dtype=torch.float64)))
    if size != IMG:
        x = chw.unsqueeze(0).to(torch.float32)
        x = F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False)
        chw = x.round().squeeze(0).to(torch.uint8)
    return chw.permute(1, 2, 0).contiguous()


def checksum(img):
    """(byte sum, Σ (i+1)·byte mod 2³²) over the flattened HWC bytes, as image_checksum in the test."""
    b = img.reshape(-1).to(torch.int64)
    i = torch.arange(1, b.numel() + 1, dtype=torch.int64)
    return int(b.sum()), int((b * i).sum()) % (1 << 32)


# --- the test file's rows ------------------------------------------------------------------------------------

NUM = r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?"


def test_body(src, name):
    """Source text of TEST(<name>) up to the next TEST."""
    start = src.find("TEST(%s)" % name)
    if start < 0:
        raise SystemExit("wall_fixtures: TEST(%s) not found in test_env_wall.cpp" % name)
    end = src.find("\nTEST(", start + 1)
    return src[start:end if end > 0 else len(src)]


def parse_rows(src):
    step_body = test_body(src, "WallStep, MatchesTorchTranscriptionOfCheckWallIntersect")
    step = [tuple(float(v) for v in m.groups())
            for m in re.finditer(r"\{(%s), (%s), (%s), (%s), (%s), (%s)\}," % ((NUM,) * 6), step_body)]
    render_body = test_body(src, "WallRender, MatchesTorchTranscriptionPixelForPixel")
    rend = [(float(m.group(1)), float(m.group(2))) + tuple(int(m.group(k)) for k in range(3, 7))
            for m in re.finditer(r"\{(%s), (%s), (\d+)u?, (\d+)u?, (\d+)u?, (\d+)u?\}," % (NUM, NUM), render_body)]
    # the exact single-coordinate checks of the inset test: EXPECT_EQ(wall_step({px, py}, ax, ay).x, value);
    inset_body = test_body(src, "WallStep, MiddleWallInsetIsFloat32AsInTheReference")
    inset = [(float(m.group(1)), float(m.group(2)), float(m.group(3)), float(m.group(4)), m.group(5), float(m.group(6)))
             for m in re.finditer(r"EXPECT_EQ\(wall_step\(\{(%s), (%s)\}, (%s), (%s)\)\.([xy]), (%s)\);" % ((NUM,) * 5),
                                  inset_body)]
    if not step or not rend or len(inset) < 4:
        raise SystemExit("wall_fixtures: no rows parsed (step %d, render %d, inset %d): has the test's layout changed?"
                         % (len(step), len(rend), len(inset)))
    return step, rend, inset


def cu(v):
    return "%d%s" % (v, "u" if v > 0x7FFFFFFF else "")


def main():
    root = __file__.rsplit("/tests/", 1)[0]
    src = open(root + "/tests/eval/envs/test_env_wall.cpp").read()
    step_rows, render_rows, inset_rows = parse_rows(src)
    check = "--check" in sys.argv

    bad = 0
    step_ok = 0
    for r in step_rows:
        q = wall_step(torch.tensor(r[0:2], dtype=torch.float64), torch.tensor(r[2:4], dtype=torch.float64))
        x, y = q[0].item(), q[1].item()
        if not check:
            print("{%s}," % ", ".join("%.17g" % v for v in (*r[0:4], x, y)))
        elif x == r[4] and y == r[5]:
            step_ok += 1
        else:
            bad += 1
            print("step row (%r, %r) + 2*(%r, %r): got (%r, %r), test has (%r, %r); diff (%.3g, %.3g)"
                  % (*r[0:4], x, y, r[4], r[5], x - r[4], y - r[5]))

    inset_ok = 0
    for r in inset_rows:  # the float32 inset off the middle wall, the double one off the borders
        q = wall_step(torch.tensor(r[0:2], dtype=torch.float64), torch.tensor(r[2:4], dtype=torch.float64))
        got = q[0 if r[4] == "x" else 1].item()
        if not check:
            print("EXPECT_EQ(wall_step({%r, %r}, %r, %r).%s, %.17g);" % (*r[0:5], got))
        elif got == r[5]:
            inset_ok += 1
        else:
            bad += 1
            print("inset (%r, %r) + 2*(%r, %r): %s = %r, test has %r" % (*r[0:5], got, r[5]))

    render_ok = 0
    for r in render_rows:
        s65 = checksum(render(r[0:2], 65))
        s224 = checksum(render(r[0:2], 224))
        if not check:
            print("{%r, %r, %s, %s, %s, %s}," % (r[0], r[1], cu(s65[0]), cu(s65[1]), cu(s224[0]), cu(s224[1])))
            continue
        for size, got, want in ((65, s65, r[2:4]), (224, s224, r[4:6])):
            if got == tuple(want):
                render_ok += 1
            else:
                bad += 1
                print("render (%r, %r) at %d: got %s, test has %s" % (r[0], r[1], size, got, tuple(want)))
    if not check:
        return 0
    print("step rows: %d/%d match; inset checks: %d/%d match; render checksums: %d/%d match; %s"
          % (step_ok, len(step_rows), inset_ok, len(inset_rows), render_ok, 2 * len(render_rows),
             "fixtures match" if not bad else
             "fixtures DIFFER (%d)" % bad))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
