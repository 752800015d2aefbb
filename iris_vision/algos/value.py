"""The value learner IRIS and BCQ share: an action cVAE p(a | s) and a critic ensemble Q(s, a)
with a target copy, trained on n-step transitions cut from the end of each window.

Target (Algorithm 1, lines 10-11): R + gamma^k * max over M decoded actions a_i of Q'(s', a_i),
no bootstrap when a terminal step lies within the transition. n = 1 is the paper's update.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import torch
from torch import nn

from iris_vision.algos.networks import CVAE, Critics


def window_transition(obs: torch.Tensor, batch: dict[str, torch.Tensor], n: int, gamma: float) -> dict[str, torch.Tensor]:
    """The last n valid steps of each window as one transition (s_u, a_u, R, s', discount), where
    s' = s_{t+T} (the goal), R = sum_j gamma^j r_{u+j} and discount = gamma^k * (1 - done).
    `obs` is the (normalised) window observation tensor (B, T+1, D)."""
    lengths = batch["mask"].sum(1).long()  # valid steps per window (< T only for short demos)
    u = (lengths - n).clamp(min=0)
    rows = torch.arange(len(u))
    j = torch.arange(n).unsqueeze(0)
    steps = (u.unsqueeze(1) + j).clamp(max=batch["mask"].shape[1] - 1)
    valid = (u.unsqueeze(1) + j < lengths.unsqueeze(1)).float()
    r = batch["rewards"][rows.unsqueeze(1), steps] * valid
    done = (batch["dones"][rows.unsqueeze(1), steps] * valid).amax(1)
    ret = (r * gamma ** j.float()).sum(1)
    k = (lengths - u).float()
    return {"obs": obs[rows, u], "action": batch["actions"][rows, u], "return": ret,
            "next_obs": obs[rows, lengths], "discount": gamma**k * (1.0 - done)}


class ActionValue(nn.Module):
    def __init__(self, obs_dim: int, action_dim: int, cfg: dict):
        super().__init__()
        self.cfg = cfg
        latent = cfg["action_vae"].get("latent_dim") or 2 * action_dim
        self.action_vae = CVAE(action_dim, obs_dim, latent, cfg["action_vae"]["hidden"], squash=True)
        self.critics = Critics(obs_dim, action_dim, cfg["critic"]["hidden"], cfg["critic"]["num"])

    def losses(self, tr: dict[str, torch.Tensor], perturb: Callable | None = None,
               precision: Callable[[str], contextlib.AbstractContextManager] | None = None) -> tuple[torch.Tensor, dict]:
        """Action-cVAE ELBO on (a, s) plus the TD loss of every critic. `perturb(s, a)` (BCQ's target
        actor) adjusts the decoded actions of the target. `precision(name)` (PolicyModule.precision)
        sets the precision of the networks trained here ("value") and of the target ("value_target")."""
        precision = precision or (lambda name: contextlib.nullcontext())
        with precision("value"):
            vae_loss, vae_logs = self.action_vae.loss(tr["action"], tr["obs"], self.cfg["action_vae"]["beta"])
        with precision("value_target"):
            target = self.td_target(tr, perturb)
        with precision("value"):
            q = self.critics.q(tr["obs"], tr["action"])
        td = ((q - target.unsqueeze(0)) ** 2).mean(1).sum()
        logs = {"q": q.mean().detach(), "td": td.detach(), "action_recon": vae_logs["recon"], "action_kl": vae_logs["kl"]}
        return vae_loss + td, logs

    @torch.no_grad()
    def td_target(self, tr: dict[str, torch.Tensor], perturb: Callable | None = None) -> torch.Tensor:
        """R + discount * max_i Q'(s', a_i), a_i decoded from p(a | s'); discount is 0 past a terminal."""
        m = self.cfg["critic"]["target_action_samples"]
        s_next = tr["next_obs"].unsqueeze(1).expand(-1, m, -1)
        a_next = self.action_vae.sample(tr["next_obs"], m)
        if perturb is not None:
            a_next = perturb(s_next, a_next)
        q_next = Critics.mix(self.critics.q_target(s_next, a_next), self.cfg["critic"]["ensemble_lambda"]).amax(1)
        return tr["return"] + tr["discount"] * q_next

    @torch.no_grad()
    def value(self, obs: torch.Tensor, num_actions: int, chunk: int = 8192) -> torch.Tensor:
        """V(s) = max over `num_actions` decoded actions of Q(s, a) (ensemble-mixed); (N, D) -> (N,).
        Chunked: goal selection asks for B x M states at once."""
        out = []
        for part in obs.split(chunk):
            a = self.action_vae.sample(part, num_actions)
            s = part.unsqueeze(1).expand(-1, num_actions, -1)
            out.append(Critics.mix(self.critics.q(s, a), self.cfg["critic"]["ensemble_lambda"]).amax(1))
        return torch.cat(out)
