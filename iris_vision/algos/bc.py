"""BC: an MLP regressing a_t from s_t."""

from __future__ import annotations

import torch

from iris_vision.algos.base import PolicyModule
from iris_vision.algos.networks import mlp


class BC(PolicyModule):
    def __init__(self, algo: dict, spec: dict, action_dim: int, env_args: dict):
        super().__init__(algo, spec, action_dim, env_args)
        self.actor = mlp(self.spec.dim, algo["actor"]["hidden"], action_dim)

    def param_groups(self):
        return [(self.actor, self.cfg["actor"]["lr"])]

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        obs = self.normalize(batch["obs"][:, 0])
        loss = ((self.actor(obs).float() - batch["actions"][:, 0]) ** 2).sum(-1).mean()
        self.optimize(loss)
        self.log("loss", loss.detach(), prog_bar=True)

    def _act(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor(obs)
