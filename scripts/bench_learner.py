#!/usr/bin/python3
"""The PPO minibatch update of `cotrain bench learner` in Python PyTorch (Debian's python3-torch).

The same loss as learner/ppo.h (clipped surrogate, KL penalty, clipped value loss, entropy), the
same two tanh MLPs (policy with mean and log-std outputs, value), torch.optim.Adam, one thread.
Rows are random with the packed batch's layout (obs dim 6). Prints "seconds_per_update S", the
best of --repeats timings of --updates updates. Run by `cotrain bench learner` beside its own
figures, so that the ratio is measured in one sitting.
"""
import math
import os

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import torch  # noqa: E402

HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def mlp(inp, hidden, out):
    layers, prev = [], inp
    for h in hidden:
        layers += [torch.nn.Linear(prev, h), torch.nn.Tanh()]
        prev = h
    layers.append(torch.nn.Linear(prev, out))
    return torch.nn.Sequential(*layers)


def main(argv=None):
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--hidden", type=cli_common.positive_int, default=64)
    ap.add_argument("--minibatch", type=cli_common.positive_int, default=512)
    ap.add_argument("--updates", type=cli_common.positive_int, default=200)
    ap.add_argument("--repeats", type=cli_common.positive_int, default=5)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    d = 6
    pi, vf = mlp(d, [a.hidden] * 2, 2), mlp(d, [a.hidden] * 2, 1)
    opt = torch.optim.Adam(list(pi.parameters()) + list(vf.parameters()), lr=1e-5, eps=1e-5)
    n = 4 * a.minibatch
    rows = torch.rand(n, d + 6) * 2 - 1
    clip, vf_clip, kl_coeff, vf_coeff, ent_coeff = 0.2, 1e4, 0.2, 1.0, 0.0
    best = float("inf")
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        for u in range(a.updates):
            start = (u * a.minibatch) % (n - a.minibatch + 1)
            r = rows[start:start + a.minibatch]
            obs = r[:, :d]
            act, old_logp, old_mean, old_ls = r[:, d:d + 1], r[:, d + 1:d + 2], r[:, d + 2:d + 3], r[:, d + 3:d + 4]
            adv, vt = r[:, d + 4:d + 5], r[:, d + 5:d + 6]
            out = pi(obs)
            mean, log_std = out[:, :1], out[:, 1:2]
            value = vf(obs)
            z = (act - mean) * torch.exp(-log_std)
            logp = -0.5 * z * z - log_std - HALF_LOG_2PI
            ratio = torch.exp(logp - old_logp)
            surr = torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - clip, 1 + clip))
            dm = old_mean - mean
            kl = (log_std - old_ls + (torch.exp(2 * old_ls) + dm * dm) * (0.5 * torch.exp(-2 * log_std)) - 0.5).mean()
            err = value - vt
            vf_loss = torch.clamp(err * err, max=vf_clip).mean()
            ent = (log_std + 0.5 + HALF_LOG_2PI).mean()
            total = vf_coeff * vf_loss - surr.mean() + kl_coeff * kl - ent_coeff * ent
            opt.zero_grad()
            total.backward()
            _ = surr.mean().item() + kl.item() + vf_loss.item() + ent.item()
            opt.step()
        best = min(best, (time.perf_counter() - t0) / a.updates)
    print("seconds_per_update %.9f" % best)
    return 0


if __name__ == "__main__":
    cli_common.run(main)
