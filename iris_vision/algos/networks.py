"""Networks shared by the algorithms: MLPs, a conditional VAE, an LSTM actor and critic ensembles.

They know nothing of datasets or losses beyond their own (the cVAE's ELBO terms); the algorithms
in this package wire them together.
"""

from __future__ import annotations

import copy

import torch
from torch import nn


def mlp(in_dim: int, hidden: list[int], out_dim: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(in_dim, h), nn.ReLU()]
        in_dim = h
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class CVAE(nn.Module):
    """p(x | c) as a conditional VAE: E(x, c) -> N(mu, sigma), D(z, c) -> x. Sampling at test time
    draws z from the N(0, I) prior. `squash` bounds decoded values in [-1, 1] (actions)."""

    def __init__(self, x_dim: int, cond_dim: int, latent_dim: int, hidden: list[int], squash: bool = False):
        super().__init__()
        self.latent_dim = latent_dim
        self.squash = squash
        self.encoder = mlp(x_dim + cond_dim, hidden, 2 * latent_dim)
        self.decoder = mlp(latent_dim + cond_dim, hidden, x_dim)

    def decode(self, z: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        out = self.decoder(torch.cat([z, cond], dim=-1))
        return torch.tanh(out) if self.squash else out

    def loss(self, x: torch.Tensor, cond: torch.Tensor, beta: float) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Reconstruction (squared error summed over dims) + beta * KL(q(z | x, c) || N(0, I)), batch means."""
        mu, log_var = self.encoder(torch.cat([x, cond], dim=-1)).float().chunk(2, dim=-1)
        log_var = log_var.clamp(-10.0, 6.0)  # keeps exp() finite early in training
        z = mu + torch.randn_like(mu) * (0.5 * log_var).exp()
        recon = ((self.decode(z, cond).float() - x) ** 2).sum(-1).mean()
        kl = (0.5 * (mu**2 + log_var.exp() - 1.0 - log_var).sum(-1)).mean()
        return recon + beta * kl, {"recon": recon.detach(), "kl": kl.detach()}

    def sample(self, cond: torch.Tensor, num: int) -> torch.Tensor:
        """`num` samples per condition row: (B, C) -> (B, num, x_dim)."""
        cond = cond.unsqueeze(1).expand(-1, num, -1)
        z = torch.randn(*cond.shape[:-1], self.latent_dim, device=cond.device, dtype=cond.dtype)
        return self.decode(z, cond)


class LSTMActor(nn.Module):
    """a_t = head(LSTM([s_t, cond])): cond is the goal for IRIS's low level, nothing for BC-RNN.

    `mlp_hidden`: ReLU layers between the LSTM and the output layer (robomimic's RNN actor: (1024, 1024));
    empty, the head is the single linear layer it always was (same parameters, same state-dict keys)."""

    def __init__(self, in_dim: int, action_dim: int, hidden: int, layers: int, mlp_hidden: list[int] | tuple = ()):
        super().__init__()
        self.lstm = nn.LSTM(in_dim, hidden, num_layers=layers, batch_first=True)
        self.head = mlp(hidden, list(mlp_hidden), action_dim) if mlp_hidden else nn.Linear(hidden, action_dim)

    def forward(self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None = None):
        """x (B, T, in_dim) -> actions (B, T, A), new (h, c)."""
        out, state = self.lstm(x, state)
        return self.head(out), state


class EnsembleMLP(nn.Module):
    """`num` MLPs of one shape on the same input, as stacked weights: one batched matmul (baddbmm) per
    layer for the whole ensemble instead of one matmul per member. x (..., in) -> (num, ..., out).

    Initialised from `num` separate mlp()s built in turn, so a seed gives the same weights (and
    leaves the RNG where) the ModuleList of MLPs it replaces did. weights[l]: (num, in, out),
    biases[l]: (num, 1, out)."""

    def __init__(self, in_dim: int, hidden: list[int], out_dim: int, num: int):
        super().__init__()
        linears = [[m for m in mlp(in_dim, hidden, out_dim) if isinstance(m, nn.Linear)] for _ in range(num)]
        depth = len(hidden) + 1
        self.num = num
        self.weights = nn.ParameterList(nn.Parameter(torch.stack([net[i].weight.detach().t() for net in linears]).contiguous())
                                        for i in range(depth))
        self.biases = nn.ParameterList(nn.Parameter(torch.stack([net[i].bias.detach() for net in linears]).unsqueeze(1))
                                       for i in range(depth))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        lead = x.shape[:-1]
        h = x.reshape(1, -1, x.shape[-1]).expand(self.num, -1, -1)
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            h = torch.baddbmm(b, h, w)
            if i < len(self.weights) - 1:
                h = torch.relu(h)
        return h.reshape(self.num, *lead, h.shape[-1])

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        legacy_to_stacked(state_dict, prefix, self.num, len(self.weights))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)


def legacy_to_stacked(state_dict: dict, prefix: str, num: int, depth: int) -> None:
    """Checkpoints written before the stacked ensemble hold `<prefix><k>.<2 l>.weight` / `.bias` per
    member (a ModuleList of nn.Sequential MLPs); stack them in place into `<prefix>weights.<l>` /
    `<prefix>biases.<l>`, so those checkpoints load into EnsembleMLP unchanged in value."""
    if f"{prefix}0.0.weight" not in state_dict:
        return
    for layer in range(depth):
        ws = [state_dict.pop(f"{prefix}{k}.{2 * layer}.weight") for k in range(num)]
        bs = [state_dict.pop(f"{prefix}{k}.{2 * layer}.bias") for k in range(num)]
        state_dict[f"{prefix}weights.{layer}"] = torch.stack([w.t() for w in ws]).contiguous()
        state_dict[f"{prefix}biases.{layer}"] = torch.stack(bs).unsqueeze(1)


class Critics(nn.Module):
    """An ensemble of Q(s, a) MLPs (stacked, one batched matmul per layer) with a Polyak-averaged target copy."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: list[int], num: int):
        super().__init__()
        self.online = EnsembleMLP(obs_dim + action_dim, hidden, 1, num)
        self.target = copy.deepcopy(self.online)
        self.target.requires_grad_(False)

    @staticmethod
    def _q(nets: EnsembleMLP, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return nets(torch.cat([obs, action], dim=-1)).squeeze(-1).float()  # (num, ...)

    def q(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self._q(self.online, obs, action)

    def q_target(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self._q(self.target, obs, action)

    @staticmethod
    def mix(qs: torch.Tensor, lam: float) -> torch.Tensor:
        """BCQ's soft clipped double-Q: lam * min + (1 - lam) * max over the ensemble."""
        return lam * qs.min(0).values + (1.0 - lam) * qs.max(0).values

    @torch.no_grad()
    def update_target(self, tau: float) -> None:
        torch._foreach_lerp_(list(self.target.parameters()), list(self.online.parameters()), tau)
