"""precision: auto trains on any CPU: bf16 where the CPU runs it natively (AMX, AVX512-BF16), fp32 elsewhere,
where oneDNN has no bf16 LSTM. bf16 asked for where it is not native is refused with the fix, before any work."""

import pytest

from iris_common import precision
from iris_common.precision import native_bf16, resolve_precision
from iris_vision.algos.config import load_config
from iris_vision.scripts import train_iris
from iris_vision.training.run import train

from iris_helpers import tiny_config, write_lines


@pytest.fixture(scope="module")
def lines(tmp_path_factory):
    return write_lines(tmp_path_factory.mktemp("d") / "lines.hdf5", lengths=(30, 25, 3))


def test_iris_trains_at_the_shipped_precision_on_this_cpu(lines, tmp_path):
    """The LSTM under bf16 autocast failed in oneDNN on CPUs without native bf16; the shipped default must train anywhere."""
    shipped = load_config("iris")["train"]["precision"]
    model = train(tiny_config("iris", precision=shipped, max_steps=4), lines, tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "policy.ckpt").exists()
    assert model.trainer.precision == ("bf16-mixed" if native_bf16() else "32-true")


def test_auto_is_bf16_only_where_native_and_bf16_elsewhere_is_refused(monkeypatch):
    monkeypatch.setattr(precision, "native_bf16", lambda device="cpu": True)
    assert resolve_precision("auto", "cpu", "train.precision") == "bf16-mixed"
    assert resolve_precision("bf16-mixed", "cpu", "train.precision") == "bf16-mixed"
    monkeypatch.setattr(precision, "native_bf16", lambda device="cpu": False)
    assert resolve_precision("auto", "cpu", "train.precision") == "32-true"
    assert resolve_precision("32-true", "cpu", "train.precision") == "32-true"
    refused = r"trainer.precision=bf16-mixed: this cpu has no native bf16.*fix: --set trainer.precision=auto"
    with pytest.raises(ValueError, match=refused):
        resolve_precision("bf16-mixed", "cpu", "trainer.precision")


@pytest.mark.skipif(native_bf16(), reason="this CPU runs bf16 natively, so bf16 is not refused here")
def test_train_iris_refuses_bf16_without_native_support_before_writing_anything(lines, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["--dataset", str(lines), "--algo", "iris", "--out", str(out), "--max-steps", "2",
            "--set", "train.precision=bf16-mixed", "--quiet"]
    assert train_iris.main(argv) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no native bf16" in err[0] and "fix: --set train.precision=auto" in err[0]
    assert not (out / "config.yaml").exists()
