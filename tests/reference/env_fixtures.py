#!/usr/bin/env python3
"""env_fixtures.py — re-creates the hard-coded Wall and PointMaze fixtures of tests/eval/envs/test_env_wall.cpp
and tests/eval/envs/test_env_pointmaze.cpp from the reference samplers re-typed in Python (numpy RandomState).

Run: /usr/bin/python3 tests/reference/env_fixtures.py            (prints the rows as C++ initializers)
     /usr/bin/python3 tests/reference/env_fixtures.py --check    (exit 1 unless they equal the tests' rows)

Sources (stated in docs/environments.md): DINO-WM DotWall.generate_random_state (DEFAULT_CFG: dot_std 1.7,
border 5, wall 32 ± 3; padding = 2·1.7, border_padding = 5 − 1 + padding), PointMazeWrapper
.sample_random_init_goal_states (generate_state: rejection sampling over the U-maze, velocities uniform in
±5.2262554), and the numpy RandomState fixtures (random_sample, standard_normal, vonmises).
"""
import re
import sys

import numpy as np

WALL_SEEDS = [0, 1, 2, 100, 199, 4851, 4294967295]
MAZE_SEEDS = [1, 2, 100, 6001, 4294967294]


def wall_generate_random_state(seed):
    rs = np.random.RandomState(seed)
    padding = 1.7 * 2
    border_padding = 5 - 1 + padding
    left_face, right_face = 32 - 3, 32 + 3
    start_x = rs.uniform(border_padding, left_face - padding)
    target_x = rs.uniform(right_face + padding, 65 - 1 - border_padding)
    start_y = rs.uniform(border_padding, 65 - 1 - border_padding)
    target_y = rs.uniform(border_padding, 65 - 1 - border_padding)
    if rs.uniform() < 0.5:
        start_x, target_x = target_x, start_x
    return start_x, start_y, target_x, target_y


def maze_generate_state(rs):
    while True:
        x = rs.uniform(0.5, 3.1)
        y = rs.uniform(0.5, 3.1)
        if ((0.5 <= x <= 1.1 or 2.5 <= x <= 3.1) and 0.5 <= y <= 3.1) or (1.1 < x < 2.5 and 2.5 <= y <= 3.1):
            break
    vx = rs.uniform(-5.2262554, 5.2262554)
    vy = rs.uniform(-5.2262554, 5.2262554)
    return [x, y, vx, vy]


def maze_sample_init_goal(seed):
    rs = np.random.RandomState(seed)
    return maze_generate_state(rs) + maze_generate_state(rs)


def rows():
    out = {"wall": [(s, *wall_generate_random_state(s)) for s in WALL_SEEDS],
           "maze": [(s, *maze_sample_init_goal(s)) for s in MAZE_SEEDS]}
    r = np.random.RandomState(7)
    out["rs7"] = list(r.random_sample(3)) + list(np.random.RandomState(7).standard_normal(3))
    out["vm7"] = list(np.random.RandomState(7).vonmises(0, 5, 3))
    return out


def main():
    r = rows()
    if "--check" not in sys.argv:
        for row in r["wall"]:
            print("{%d, %s}," % (row[0], ", ".join(repr(float(v)) for v in row[1:])))
        for row in r["maze"]:
            print("{%du, {%s}}," % (row[0], ", ".join(repr(float(v)) for v in row[1:])))
        print("RandomState(7):", [repr(float(v)) for v in r["rs7"]], "vonmises:", [repr(float(v)) for v in r["vm7"]])
        return 0
    # --check: every number must appear (to the last bit) in the C++ test sources.
    root = __file__.rsplit("/tests/", 1)[0]
    src = open(root + "/tests/eval/envs/test_env_wall.cpp").read() + open(root + "/tests/eval/envs/test_env_pointmaze.cpp").read()
    nums = [float(m) for m in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", src)]
    bad = 0
    for row in r["wall"] + r["maze"]:
        for v in row[1:]:
            if not any(n == float(v) for n in nums):
                print("missing from the tests:", row[0], repr(float(v)))
                bad += 1
    for v in r["rs7"][:3]:
        if float(v) not in nums:
            print("missing RandomState(7) value", repr(float(v)))
            bad += 1
    print("fixtures %s" % ("match" if not bad else "DIFFER (%d values)" % bad))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
