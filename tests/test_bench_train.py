"""benchmarks/bench_train.py's pieces that decide what is compared (no timing here: ratios are measured
in benchmarks/, on an idle machine, never asserted in a test)."""

import sys

import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
import bench_train  # noqa: E402


def test_block_rates_skip_the_warmup():
    stamps = [0.0, 5.0, 6.0, 7.0, 8.0, 10.0]  # start, then the end of steps 1..5
    assert bench_train.block_rates(stamps, warmup=1, steps=2) == [1.0, 2 / 3]


def test_robomimic_runs_its_default_iris_on_our_keys_without_rollouts(tmp_path):
    pytest.importorskip("robomimic", reason='robomimic is an optional extra: pip install -e ".[robomimic]"')
    from iris_vision.algos.config import load_config

    cfg = bench_train.robomimic_config(tmp_path / "f.hdf5", tmp_path / "out", steps=7, epochs=3, keys=bench_train.ROBOMIMIC_KEYS)
    e, t, a = cfg["experiment"], cfg["train"], cfg["algo"]
    assert not e["rollout"]["enabled"] and not e["validate"] and not e["save"]["enabled"] and not t["cuda"]
    assert (e["epoch_every_n_steps"], t["num_epochs"], t["data"]) == (7, 3, str(tmp_path / "f.hdf5"))
    planner, value = cfg["observation"]["value_planner"]["planner"], cfg["observation"]["value_planner"]["value"]
    for modalities in (planner["modalities"]["obs"], planner["modalities"]["subgoal"], value["modalities"]["obs"],
                       cfg["observation"]["actor"]["modalities"]["obs"]):
        assert modalities["low_dim"] == bench_train.ROBOMIMIC_KEYS
    ours = load_config("iris")["algo"]  # the sizes both sides train at
    assert a["actor"]["actor_layer_dims"] == ours["actor"]["mlp"]
    assert a["actor"]["rnn"]["hidden_dim"] == ours["actor"]["lstm_hidden"]
    assert a["value_planner"]["value"]["critic"]["layer_dims"] == ours["critic"]["hidden"]
    assert a["value_planner"]["planner"]["vae"]["encoder_layer_dims"] == ours["goal"]["hidden"]
    assert t["batch_size"] == load_config("iris")["train"]["batch_size"] and t["seq_length"] == ours["horizon"]


def test_the_step_flop_count_includes_the_lstm_layers_torch_cannot_count():
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    lstm, x = torch.nn.LSTM(5, 7, num_layers=2, batch_first=True), torch.randn(3, 4, 5, requires_grad=True)
    with FlopCounterMode(display=False, custom_mapping=bench_train.lstm_flop_formulas()) as counter:
        lstm(x)[0].sum().backward()
    steps, gates = 3 * 4, 4 * 7  # (B * T) rows through each layer's 4H gates
    forward = 2 * steps * gates * (5 + 7) + 2 * steps * gates * (7 + 7)
    assert counter.get_total_flops() == 3 * forward  # forward, then twice it backward
