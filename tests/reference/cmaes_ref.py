"""cmaes_ref.py — separable CMA-ES transcribed from its sources, the reference for eval/plan's plan_cmaes
(tests/eval/plan/test_planner.cpp, Cmaes.FirstGenerationsMatchTheReference).

The official planner is nevergrad's NGOpt, which resolves to DiagonalCMA (pycma with CMA_diagonal) for this budget
(../shared/reference/jepa-wms-code.md §4.5). What is transcribed here, in numpy float64:
  * Hansen, "The CMA Evolution Strategy: A Tutorial" (arXiv:1604.00772), Table 1 defaults with c_m = 1:
    mu = floor(lambda/2), w_i = ln(mu + 1/2) - ln i normalized (= ln((lambda+1)/2) - ln i for the even lambda used
    here), mu_eff, c_sigma, d_sigma, c_c, c_1, c_mu (alpha_mu = 2), E||N(0, I)||; the updates of m, p_sigma (with
    h_sigma), p_c, C and sigma of §4 ("Algorithm summary"), with C diagonal so C^(-1/2) is elementwise;
  * Ros & Hansen 2008 ("A simple modification in CMA-ES achieving linear time and space complexity"): the
    diagonal covariance and the learning rates c_1, c_mu multiplied by (n + 2)/3 (c_mu capped at 1 - c_1).
Start: m = 0, sigma = var_scale, C = 1, p_sigma = p_c = 0 (the planner's zero initial action sequence). The
returned action sequence is the mean (pycma's xfavorite).

The normal draws are jwm's (base/rng.h: SplitMix64 keyed by rng_key(seed, 0x434d41), Box-Muller), reproduced
here bit for bit, one per coordinate, candidates in order; a candidate is float32(m + sigma sqrt(C) z) and its cost
float32 of the double-precision objective (Rosenbrock; a far sphere, where h_sigma turns 0) of those
float32 values (what the C++ test's cost function computes);
ranking is stable (ties keep the lower index), as plan_cmaes ranks.

Writes tests/golden/cmaes_sep.json: per generation the candidates, their costs and the mean, sigma and C after
the update. Run: /usr/bin/python3 tests/reference/cmaes_ref.py
"""
import json
import math
import os

import numpy as np

M64 = (1 << 64) - 1


def splitmix64(state):
    state = (state + 0x9E3779B97F4A7C15) & M64
    z = state
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M64
    return state, z ^ (z >> 31)


def rng_key(a, b, c=0, d=0):
    s, k = 0x6A09E667F3BCC909, 0
    for v in (a, b, c, d):
        s ^= v
        s, k = splitmix64(s)
        s = k
    return k


class Normal:
    def __init__(self, key):
        self.s = key

    def uniform(self):
        self.s, x = splitmix64(self.s)
        return (x >> 11) * 2.0 ** -53

    def __call__(self):
        u1 = 1.0 - self.uniform()
        u2 = self.uniform()
        return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def rosenbrock(x):
    x = x.astype(np.float64)
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def far_sphere(x):
    """sum (x - 3)^2 from sigma 0.05: the mean keeps moving one way, ||p_sigma|| grows and h_sigma turns 0."""
    return float(np.sum((x.astype(np.float64) - 3.0) ** 2))


OBJECTIVES = {"rosenbrock": rosenbrock, "far_sphere": far_sphere}


def sep_cmaes(n, lam, sigma0, seed, generations, f):
    mu = lam // 2
    w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    w /= w.sum()
    mueff = 1.0 / np.sum(w ** 2)
    cs = (mueff + 2) / (n + mueff + 5)
    ds = 1 + 2 * max(0.0, math.sqrt((mueff - 1) / (n + 1)) - 1) + cs
    cc = (4 + mueff / n) / (n + 4 + 2 * mueff / n)
    c1 = 2 / ((n + 1.3) ** 2 + mueff)
    cmu = min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + mueff))
    c1 = min(1.0, c1 * (n + 2) / 3)          # Ros & Hansen: the separable learning rates, x (n + 2)/3
    cmu = min(1 - c1, cmu * (n + 2) / 3)
    chin = math.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n * n))

    m, sigma, C = np.zeros(n), sigma0, np.ones(n)
    ps, pc = np.zeros(n), np.zeros(n)
    draw = Normal(rng_key(seed, 0x434D41))
    gens = []
    for g in range(generations):
        z = np.array([[draw() for _ in range(n)] for _ in range(lam)])  # (lam, n)
        y = np.sqrt(C) * z                                               # x = m + sigma y
        x = (m + sigma * y).astype(np.float32)
        cost = np.array([f(xi) for xi in x], dtype=np.float32)
        order = np.argsort(cost, kind="stable")[:mu]
        yw = w @ y[order]                                                # sum_i w_i y_{i:lam}
        m = m + sigma * yw
        ps = (1 - cs) * ps + math.sqrt(cs * (2 - cs) * mueff) * (yw / np.sqrt(C))
        hs = np.linalg.norm(ps) / math.sqrt(1 - (1 - cs) ** (2 * (g + 1))) < (1.4 + 2 / (n + 1)) * chin
        pc = (1 - cc) * pc + (1.0 if hs else 0.0) * math.sqrt(cc * (2 - cc) * mueff) * yw
        dh = (0.0 if hs else 1.0) * cc * (2 - cc)
        C = (1 + c1 * dh - c1 - cmu * w.sum()) * C + c1 * pc ** 2 + cmu * (w @ y[order] ** 2)
        sigma = sigma * math.exp((cs / ds) * (np.linalg.norm(ps) / chin - 1))
        gens.append({"candidates": x.astype(np.float64).flatten().tolist(), "costs": cost.astype(np.float64).tolist(),
                     "mean": m.tolist(), "sigma": sigma, "C": C.tolist(), "hsig": bool(hs)})
    return {"mueff": mueff, "c_sigma": cs, "d_sigma": ds, "c_c": cc, "c_1": c1, "c_mu": cmu, "generations": gens}


def main():
    cases = []
    for objective, L, A, lam, sigma0, seed, G in (("rosenbrock", 2, 2, 8, 0.5, 3, 8), ("far_sphere", 3, 2, 10, 0.05, 5, 12)):
        case = {"L": L, "A": A, "samples": lam, "var_scale": sigma0, "seed": seed, "objective": objective}
        case.update(sep_cmaes(L * A, lam, sigma0, seed, G, OBJECTIVES[objective]))
        cases.append(case)
    path = os.path.join(os.path.dirname(__file__), "..", "golden", "cmaes_sep.json")
    with open(path, "w") as f:
        json.dump({"cases": cases, "numpy": np.__version__}, f, indent=1, sort_keys=True)
    print("wrote", os.path.normpath(path))


if __name__ == "__main__":
    main()
