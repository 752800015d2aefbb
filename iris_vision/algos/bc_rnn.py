"""BC-RNN: an LSTM regressing a_t from s_t..s_0 over length-T windows. At test time the memory
is cleared every T steps, as it was at the start of every training window (robomimic's rnn_horizon)."""

from __future__ import annotations

import torch

from iris_vision.algos.base import PolicyModule
from iris_vision.algos.networks import LSTMActor


def masked_action_loss(pred: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Sum over action dims of the squared error, averaged over the valid (unpadded) steps."""
    return (((pred.float() - actions) ** 2).sum(-1) * mask).sum() / mask.sum().clamp(min=1.0)


class BCRNN(PolicyModule):
    def __init__(self, algo: dict, spec: dict, action_dim: int, env_args: dict):
        super().__init__(algo, spec, action_dim, env_args)
        a = algo["actor"]
        self.actor = LSTMActor(self.spec.dim, action_dim, a["lstm_hidden"], a["lstm_layers"])
        self.reset()

    def param_groups(self):
        return [(self.actor, self.cfg["actor"]["lr"])]

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        T = self.cfg["horizon"]
        pred, _ = self.actor(self.normalize(batch["obs"][:, :T]))
        loss = masked_action_loss(pred, batch["actions"], batch["mask"])
        self.optimize(loss)
        self.log("loss", loss.detach(), prog_bar=True)

    def reset(self) -> None:
        self._state, self._t = None, 0

    def _act(self, obs: torch.Tensor) -> torch.Tensor:
        if self._t % self.cfg["horizon"] == 0:
            self._state = None
        out, self._state = self.actor(obs.unsqueeze(1), self._state)
        self._t += 1
        return out[:, 0]
