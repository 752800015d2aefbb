"""benchmarks/bench_lstm.py compares like with like: its written-out LSTM is nn.LSTM's function (no timing here)."""

import sys

import torch

from conftest import ROOT

sys.path.insert(0, str(ROOT / "benchmarks"))
import bench_lstm  # noqa: E402


def test_written_out_lstm_computes_what_nn_lstm_computes():
    torch.manual_seed(0)
    ref = torch.nn.LSTM(5, 8, 2, batch_first=True)
    mine = bench_lstm.WrittenOutLSTM(5, 8, 2)
    with torch.no_grad():
        for layer, (w_in, w_rec) in enumerate(zip(mine.input, mine.recurrent)):
            w_in.weight.copy_(getattr(ref, f"weight_ih_l{layer}"))
            w_in.bias.copy_(getattr(ref, f"bias_ih_l{layer}") + getattr(ref, f"bias_hh_l{layer}"))
            w_rec.weight.copy_(getattr(ref, f"weight_hh_l{layer}"))
    x = torch.randn(3, 4, 5)
    assert torch.allclose(mine(x), ref(x)[0], atol=1e-5)
