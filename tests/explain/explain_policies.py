"""Synthetic TorchScript policies with the SPEC 10 interface, for the explain tests."""
import json
import math

import torch
from torch import nn


class ThetaRule(nn.Module):
    """Observer: mean = -1 iff atan2(sin, cos) of the track angle < threshold, else +1."""

    def __init__(self, threshold: float = 0.3, sin_idx: int = 3, cos_idx: int = 4):
        super().__init__()
        self.threshold = threshold
        self.sin_idx = sin_idx
        self.cos_idx = cos_idx

    @torch.jit.export
    def distribution(self, obs: torch.Tensor):
        theta = torch.atan2(obs[:, self.sin_idx:self.sin_idx + 1], obs[:, self.cos_idx:self.cos_idx + 1])
        mean = torch.where(theta < self.threshold, -torch.ones_like(theta), torch.ones_like(theta))
        return mean, torch.zeros_like(mean) - 1.0

    def forward(self, obs: torch.Tensor):
        mean, log_std = self.distribution(obs)
        return torch.clamp(mean, -1.0, 1.0)


class Linear(nn.Module):
    """mean = obs @ w + b (unclamped mean, clamped forward)."""

    def __init__(self, w, b: float = 0.1):
        super().__init__()
        self.w = nn.Parameter(torch.tensor(w, dtype=torch.float32).reshape(-1, 1), requires_grad=False)
        self.b = b

    @torch.jit.export
    def distribution(self, obs: torch.Tensor):
        mean = obs.matmul(self.w) + self.b
        return mean, torch.zeros_like(mean)

    def forward(self, obs: torch.Tensor):
        mean, log_std = self.distribution(obs)
        return torch.clamp(mean, -1.0, 1.0)


class Mlp(nn.Module):
    """Same shape as cotrain's export: tanh MLP, 2 outputs (mean, log_std)."""

    def __init__(self, n: int, hidden: int = 64, seed: int = 0):
        super().__init__()
        g = torch.Generator().manual_seed(seed)
        self.l1 = nn.Linear(n, hidden)
        self.l2 = nn.Linear(hidden, hidden)
        self.l3 = nn.Linear(hidden, 2)
        with torch.no_grad():
            for l in (self.l1, self.l2, self.l3):
                l.weight.copy_(torch.randn(l.weight.shape, generator=g) * (1.5 / math.sqrt(l.in_features)))
                l.bias.copy_(torch.randn(l.bias.shape, generator=g) * 0.1)

    @torch.jit.export
    def distribution(self, obs: torch.Tensor):
        h = torch.tanh(self.l1(obs))
        h = torch.tanh(self.l2(h))
        h = self.l3(h)
        return h.narrow(1, 0, 1), h.narrow(1, 1, 1)

    def forward(self, obs: torch.Tensor):
        mean, log_std = self.distribution(obs)
        return torch.clamp(mean, -1.0, 1.0)


OBS_NAMES = {"observer": ["omega_O/omega_O_max", "kappa", "d_tilde/d_max", "sin(theta_tilde)",
                          "cos(theta_tilde)", "S/S_max"],
             "target": ["omega_T/omega_T_max", "d/d_max", "sin(theta_O)", "cos(theta_O)"]}


def meta(agent):
    return {"agent": agent, "observation_names": OBS_NAMES[agent], "observation_dim": len(OBS_NAMES[agent]),
            "action_range": [-1.0, 1.0],
            "env": {"kappa_base": 1.05, "entropy_max": 50.0, "d_max": 5000.0,
                    "observer": {"omega_min": -0.25, "omega_max": 0.25, "speed": 50.0},
                    "target": {"omega_min": -0.75, "omega_max": 0.75, "speed": 20.0}}}


def save(module, path, agent=None):
    """torch.jit.script + save; with meta.json iff agent is given."""
    sm = torch.jit.script(module)
    if agent:
        torch.jit.save(sm, path, _extra_files={"meta.json": json.dumps(meta(agent))})
    else:
        torch.jit.save(sm, path)
    return path
