"""adam_ref.py — torch.optim.Adam on a fixed objective, the reference for the Adam planner's update
(tests/eval/plan/test_planner.cpp, AdamPlanner.MatchesTorchAdam).

Objective over a (L=3, A=2) action tensor a (float32): f(a) = sum(w * (a - c)^2) + 0.1 * sum(a^4).
From a = 0, 40 steps of torch.optim.Adam(lr, betas=(0.9, 0.995), eps=1e-8) (the reference AdamPlanner's
hyperparameters); writes every iterate and loss. Run: /usr/bin/python3 tests/reference/adam_ref.py
"""
import json
import os

import torch

torch.manual_seed(0)
w = torch.tensor([[1.0, 0.5], [2.0, 0.25], [1.5, 3.0]], dtype=torch.float32)
c = torch.tensor([[0.7, -1.2], [0.3, 2.0], [-0.8, 0.1]], dtype=torch.float32)
lr = 0.05
a = torch.zeros(3, 2, dtype=torch.float32, requires_grad=True)
opt = torch.optim.Adam([a], lr=lr, betas=(0.9, 0.995), eps=1e-8)
iterates, losses = [], []
for _ in range(40):
    opt.zero_grad()
    loss = (w * (a - c) ** 2).sum() + 0.1 * (a ** 4).sum()
    loss.backward()
    losses.append(float(loss))
    opt.step()
    iterates.append(a.detach().flatten().tolist())
out = {"w": w.flatten().tolist(), "c": c.flatten().tolist(), "lr": lr, "betas": [0.9, 0.995], "eps": 1e-8,
       "losses": losses, "iterates": iterates, "torch": torch.__version__}
path = os.path.join(os.path.dirname(__file__), "..", "golden", "adam_planner.json")
with open(path, "w") as f:
    json.dump(out, f, indent=1, sort_keys=True)
print("wrote", os.path.normpath(path))
