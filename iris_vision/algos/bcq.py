"""BCQ (Fujimoto et al. 2019): an action cVAE proposes dataset-like actions, a perturbation actor
nudges them by at most Phi, critics pick the best. Acting: decode N actions, perturb, take argmax Q."""

from __future__ import annotations

import copy

import torch
from torch import nn

from iris_vision.algos.base import PolicyModule
from iris_vision.algos.networks import mlp
from iris_vision.algos.value import ActionValue, window_transition


class Perturbation(nn.Module):
    """a + Phi * tanh(f(s, a)), clipped to the action box."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: list[int], phi: float):
        super().__init__()
        self.net = mlp(obs_dim + action_dim, hidden, action_dim)
        self.phi = phi

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        delta = self.phi * torch.tanh(self.net(torch.cat([obs, action], dim=-1)))
        return (action + delta).clamp(-1.0, 1.0)


class BCQ(PolicyModule):
    def __init__(self, algo: dict, spec: dict, action_dim: int, env_args: dict):
        super().__init__(algo, spec, action_dim, env_args)
        self.value = ActionValue(self.spec.dim, action_dim, algo)
        self.actor = Perturbation(self.spec.dim, action_dim, algo["actor"]["hidden"], algo["actor"]["phi"])
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)

    def param_groups(self):
        c = self.cfg
        return [(self.value.action_vae, c["action_vae"]["lr"]), (self.value.critics.online, c["critic"]["lr"]),
                (self.actor, c["actor"]["lr"])]

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        c = self.cfg
        tr = window_transition(self.normalize(batch["obs"]), batch, c["critic"]["n_step"], c["critic"]["gamma"])
        value_loss, logs = self.value.losses(tr, perturb=self.actor_target, precision=self.precision)
        # The actor climbs Q; the critics must not descend along with it.
        self.value.critics.online.requires_grad_(False)
        sampled = self.value.action_vae.sample(tr["obs"], 1)[:, 0].detach()
        actor_loss = -self.value.critics.q(tr["obs"], self.actor(tr["obs"], sampled))[0].mean()
        self.value.critics.online.requires_grad_(True)
        self.optimize(value_loss + actor_loss)
        tau = c["critic"]["tau"]
        self.value.critics.update_target(tau)
        with torch.no_grad():
            for p_t, p in zip(self.actor_target.parameters(), self.actor.parameters()):
                p_t.lerp_(p, tau)
        self.log_dict({"loss": value_loss.detach(), "actor_loss": actor_loss.detach(), **logs}, prog_bar=True)

    def _act(self, obs: torch.Tensor) -> torch.Tensor:
        n = self.cfg["actor"]["action_samples"]
        s = obs.unsqueeze(1).expand(-1, n, -1)
        a = self.actor(s, self.value.action_vae.sample(obs, n))
        best = self.value.critics.q(s, a)[0].argmax(1)
        return a[torch.arange(len(a)), best]
