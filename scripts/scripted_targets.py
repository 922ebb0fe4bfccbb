#!/usr/bin/python3
"""Hand-written target policies as TorchScript files (docs/model.md, "export/"), for `cotrain eval`.

They probe what hurts a tracker (docs/training.md, "What makes a target an adversary"):

  circle.pt          a = +1 every step: the tightest turn (0.75 rad/s, radius 27 m)
  straight.pt        a = 0 every step
  seek_circle.pt     turn toward the observer (a = clip(3 theta_O / pi)) while it is farther than
                     1000 m, circle (a = +1) once it is nearer

Usage: /usr/bin/python3 scripts/scripted_targets.py OUT_DIR
then, for example: build/bin/cotrain eval --observer p --target p,ts:OUT_DIR/circle.pt ...
"""
import json
import math
import os
import sys

import torch

import cli_common  # scripts/: one-line errors, exit 2

D_MAX = 5000.0  # m, env.d_max: the target's observation holds d / d_max


class Constant(torch.nn.Module):
    def __init__(self, action: float):
        super().__init__()
        self.action = action

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.full((obs.shape[0], 1), self.action)

    @torch.jit.export
    def distribution(self, obs: torch.Tensor):
        mean = self.forward(obs)
        return mean, torch.zeros_like(mean)


class SeekCircle(torch.nn.Module):
    def __init__(self, gain: float, radius_m: float):
        super().__init__()
        self.gain = gain
        self.radius_m = radius_m

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        theta = torch.atan2(obs[:, 2:3], obs[:, 3:4])  # bearing of the observer, rad
        seek = torch.clamp(self.gain * theta / math.pi, -1.0, 1.0)
        near = obs[:, 1:2] * 5000.0 <= self.radius_m  # obs[1] = d / D_MAX
        return torch.where(near, torch.ones_like(seek), seek)

    @torch.jit.export
    def distribution(self, obs: torch.Tensor):
        mean = self.forward(obs)
        return mean, torch.zeros_like(mean)


def main() -> int:
    if sys.argv[1:2] in (["-h"], ["--help"]):
        print(__doc__.strip())
        return 0
    if len(sys.argv) != 2 or sys.argv[1].startswith("-"):
        cli_common.fail("expected one argument, the output directory, got %s "
                        "(see scripted_targets.py --help)" % (" ".join(sys.argv[1:]) or "none"))
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    meta = {"agent": "target", "scripted": True,
            "observations": ["omega_T/omega_T_max", "d/d_max", "sin theta_O", "cos theta_O"],
            "action_range": [-1.0, 1.0]}
    for name, module in [("circle", Constant(1.0)), ("straight", Constant(0.0)),
                         ("seek_circle", SeekCircle(3.0, 1000.0))]:
        path = os.path.join(out, name + ".pt")
        torch.jit.save(torch.jit.script(module), path,
                       _extra_files={"meta.json": json.dumps(dict(meta, policy=name))})
        print(path)
    return 0


if __name__ == "__main__":
    cli_common.run(main)
