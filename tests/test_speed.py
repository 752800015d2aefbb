"""configs/iris/iris.yaml is robomimic 0.3.0's IRIS at its sizes (its actor's MLP included), and the
small task configs that merge over it keep their networks."""

import pytest
import torch
from torch import nn

from iris_vision.algos.config import load_config
from iris_vision.algos.networks import LSTMActor


def test_actor_mlp_follows_the_lstm_and_an_empty_one_is_the_old_linear_head():
    assert list(LSTMActor(6, 2, 8, 1).state_dict()) == ["lstm.weight_ih_l0", "lstm.weight_hh_l0", "lstm.bias_ih_l0",
                                                         "lstm.bias_hh_l0", "head.weight", "head.bias"]
    actor = LSTMActor(6, 2, 8, 1, [32, 16])
    assert [m.out_features for m in actor.head if isinstance(m, nn.Linear)] == [32, 16, 2]
    out, _ = actor(torch.randn(3, 5, 6))
    assert out.shape == (3, 5, 2)


def test_iris_defaults_are_robomimic_s():
    """configs/iris/iris.yaml against robomimic 0.3.0's own IRIS config, where robomimic is installed."""
    pytest.importorskip("robomimic", reason='robomimic is an optional extra: pip install -e ".[robomimic]"')
    from robomimic.config import config_factory

    rm, ours = config_factory("iris"), load_config("iris")
    a, planner, value = ours["algo"], rm.algo.value_planner.planner, rm.algo.value_planner.value
    assert (ours["train"]["batch_size"], a["horizon"]) == (rm.train.batch_size, rm.train.seq_length) == (100, 10)
    assert a["horizon"] == planner.subgoal_horizon == rm.algo.actor.rnn.horizon
    actor = rm.algo.actor
    assert (a["actor"]["lstm_hidden"], a["actor"]["lstm_layers"], tuple(a["actor"]["mlp"])) == \
        (actor.rnn.hidden_dim, actor.rnn.num_layers, tuple(actor.actor_layer_dims)) == (400, 2, (1024, 1024))
    assert actor.rnn.rnn_type == "LSTM" and a["actor"]["lr"] == actor.optim_params.policy.learning_rate.initial
    vae = planner.vae
    assert tuple(a["goal"]["hidden"]) == tuple(vae.encoder_layer_dims) == tuple(vae.decoder_layer_dims) == (300, 400)
    assert (a["goal"]["latent_dim"], a["goal"]["beta"], a["goal"]["num_samples"]) == \
        (vae.latent_dim, vae.kl_weight, rm.algo.value_planner.num_samples)
    assert not vae.prior.learn and a["goal"]["lr"] == planner.optim_params.goal_network.learning_rate.initial
    assert tuple(a["critic"]["hidden"]) == tuple(value.critic.layer_dims) == (300, 400)
    c = a["critic"]
    assert (c["num"], c["ensemble_lambda"], c["gamma"], c["tau"], c["n_step"]) == \
        (value.critic.ensemble.n, value.critic.ensemble.weight, value.discount, value.target_tau, value.n_step)
    assert (c["target_action_samples"], c["value_action_samples"]) == \
        (value.critic.num_action_samples, value.critic.num_action_samples_rollout)
    assert c["lr"] == value.optim_params.critic.learning_rate.initial
    sampler = value.action_sampler.vae
    assert tuple(a["action_vae"]["hidden"]) == tuple(sampler.encoder_layer_dims) == tuple(sampler.decoder_layer_dims)
    assert a["action_vae"]["latent_dim"] is None and sampler.latent_dim == 2 * 7  # null = 2 x action dim
    assert a["action_vae"]["lr"] == value.optim_params.action_sampler.learning_rate.initial
    # The deliberate differences, documented beside them in iris.yaml:
    assert (a["action_vae"]["beta"], sampler.kl_weight) == (0.5, 1.0)
    assert not vae.decoder.reconstruction_sum_across_elements  # robomimic averages; the cVAEs here sum
