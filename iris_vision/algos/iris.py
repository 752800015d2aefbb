"""IRIS (Mandlekar et al. 2020, Algorithm 1) and its two ablations.

Training, on length-T windows s_t..s_{t+T} with goal s_g = s_{t+T}:
  low level   pi(a | s, s_g), an LSTM imitating a_t..a_{t+T-1}       (lines 4-5)
  goals       cVAE E(s_g, s_t), D(z, s_t) with beta_g-weighted KL     (lines 6-7)
  value       action cVAE p(a | s) and Q(s, a) with a target copy    (lines 8-12, value.py)
Acting: every T steps sample M goals from the prior, keep the one of highest V(s_g), hold it for
T steps while the LSTM acts, then re-plan.
  iris_no_q          goals from the cVAE, one sample, no value selection
  iris_no_goal_vae   a deterministic network regresses s_{t+T} from s_t (no cVAE, no value)

`goal.residual: true` expresses a goal relative to the current state, g - s_t, scaled by the
spread of T-step displacements: in a few steps a state moves little against its whole range, so in
absolute coordinates the cVAE's reconstruction term can ignore the spread of goals (the KL wins)
and the low level would have to read a tiny g - s_t out of two nearly equal inputs.
"""

from __future__ import annotations

import torch

from iris_vision.algos.base import PolicyModule
from iris_vision.algos.bc_rnn import masked_action_loss
from iris_vision.algos.networks import CVAE, LSTMActor, mlp
from iris_vision.algos.value import ActionValue, window_transition


class IRIS(PolicyModule):
    use_value = True
    goal_vae = True

    def __init__(self, algo: dict, spec: dict, action_dim: int, env_args: dict):
        super().__init__(algo, spec, action_dim, env_args)
        d, a, g = self.spec.dim, algo["actor"], algo["goal"]
        self.actor = LSTMActor(2 * d, action_dim, a["lstm_hidden"], a["lstm_layers"], a.get("mlp") or ())
        self.goals = CVAE(d, d, g["latent_dim"], g["hidden"]) if self.goal_vae else mlp(d, g["hidden"], d)
        self.value = ActionValue(d, action_dim, algo) if self.use_value else None
        self.residual = bool(g.get("residual", False))
        self.register_buffer("goal_scale", torch.ones(d))  # T-step displacement std (normalised units)
        self.reset()

    def fit_stats(self, dm) -> None:
        super().fit_stats(dm)
        if self.residual:
            self.goal_scale.copy_((dm.displacement_std(self.cfg["horizon"]) / self.obs_std).clamp(min=1e-4))

    def to_code(self, goal: torch.Tensor, s_t: torch.Tensor) -> torch.Tensor:
        """Goal as the goal networks model it and the low level reads it."""
        return (goal - s_t) / self.goal_scale if self.residual else goal

    def from_code(self, code: torch.Tensor, s_t: torch.Tensor) -> torch.Tensor:
        return s_t + code * self.goal_scale if self.residual else code

    def param_groups(self):
        c = self.cfg
        groups = [(self.actor, c["actor"]["lr"]), (self.goals, c["goal"]["lr"])]
        if self.value is not None:
            groups += [(self.value.action_vae, c["action_vae"]["lr"]), (self.value.critics.online, c["critic"]["lr"])]
        return groups

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        c, T = self.cfg, self.cfg["horizon"]
        obs = self.normalize(batch["obs"])
        s_t, goal = obs[:, 0], obs[:, T]
        # Low level: imitate the window's actions towards its own last state.
        with self.precision("actor"):
            pred, _ = self.actor(torch.cat([obs[:, :T], self.to_code(goal.unsqueeze(1).expand(-1, T, -1), obs[:, :T])], dim=-1))
        actor_loss = masked_action_loss(pred, batch["actions"][:, :T], batch["mask"][:, :T])  # windows may be longer (n_step > T)
        # Goals: states T steps ahead of s_t.
        code = self.to_code(goal, s_t)
        with self.precision("goals"):
            if self.goal_vae:
                goal_loss, goal_logs = self.goals.loss(code, s_t, c["goal"]["beta"])
                logs = {"goal_recon": goal_logs["recon"], "goal_kl": goal_logs["kl"]}
            else:
                goal_loss, logs = ((self.goals(s_t).float() - code) ** 2).sum(-1).mean(), {}
        loss = actor_loss + goal_loss
        if self.value is not None:
            tr = window_transition(obs, batch, c["critic"]["n_step"], c["critic"]["gamma"])
            value_loss, value_logs = self.value.losses(tr, precision=self.precision)
            loss = loss + value_loss
            logs.update(value_logs)
        # The losses touch disjoint networks, so one backward pass updates each by its own loss.
        self.optimize(loss)
        if self.value is not None:
            self.value.critics.update_target(c["critic"]["tau"])
        self.log_dict({"loss": loss.detach(), "actor_loss": actor_loss.detach(), "goal_loss": goal_loss.detach(), **logs},
                      prog_bar=True)

    # --- acting -----------------------------------------------------------------------------
    def reset(self) -> None:
        self._state, self._goal, self._t = None, None, 0
        self.last_proposal: tuple[torch.Tensor, torch.Tensor | None] | None = None

    def current_goal(self) -> torch.Tensor | None:
        """The goal held for the current T steps in raw observation units (B, D), for videos; None before acting."""
        return None if self._goal is None else self._goal.float() * self.obs_std + self.obs_mean

    def propose_goals(self, obs: torch.Tensor) -> torch.Tensor:
        """The goal to hold for the next T steps, (B, D) normalised. The cVAE's candidates (B, M, D) and
        their values (B, M; None without a value) stay in `last_proposal` (scripts/trace_goals.py reads them)."""
        if not self.goal_vae:
            return self.from_code(self.goals(obs), obs)
        if self.value is None:
            candidates = self.from_code(self.goals.sample(obs, 1), obs.unsqueeze(1))
            self.last_proposal = (candidates, None)
            return candidates[:, 0]
        m = self.cfg["goal"]["num_samples"]
        candidates = self.from_code(self.goals.sample(obs, m), obs.unsqueeze(1))  # (B, M, D)
        v = self.value.value(candidates.reshape(-1, obs.shape[1]), self.cfg["critic"]["value_action_samples"])
        v = v.reshape(len(obs), m)
        self.last_proposal = (candidates, v)
        return candidates[torch.arange(len(obs)), v.argmax(1)]

    def _act(self, obs: torch.Tensor) -> torch.Tensor:
        if self._t % self.cfg["horizon"] == 0:
            self._goal, self._state = self.propose_goals(obs), None
        out, self._state = self.actor(torch.cat([obs, self.to_code(self._goal, obs)], dim=-1).unsqueeze(1), self._state)
        self._t += 1
        return out[:, 0]


class IRISNoQ(IRIS):
    use_value = False


class IRISNoGoalVAE(IRIS):
    use_value = False
    goal_vae = False
