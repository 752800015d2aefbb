"""Resuming landmark pretraining compares what a run learns from and how, not how its config spells it."""

import h5py
import numpy as np
import torch

from iris_common.config import load_yaml, save_yaml
from iris_vision.scripts import pretrain_landmarks

from iris_helpers import write_lines

TINY = ["data.image_size=32", "data.batch_size=4", "data.valid_frames=4", "data.gap=[1,3]", "model.width=8",
        "model.num_landmarks=4", "trainer.val_every_steps=2", "trainer.checkpoint_every_steps=2",
        "trainer.accelerator=cpu", "trainer.precision=32-true", "trainer.channels_last=false"]


def test_a_run_begun_under_the_old_config_resumes_and_a_real_change_is_refused(tmp_path, capsys):
    rng = np.random.default_rng(0)
    frames = write_lines(tmp_path / "frames.hdf5", lengths=(12, 10),  # masks train: both demos, valid: demo_0
                         extra_obs={"frontview_image": lambda n: rng.integers(0, 256, (n, 32, 32, 3), dtype=np.uint8)})
    with h5py.File(frames, "a") as f:
        f["mask/held"] = np.array([b"demo_1"])  # another held-out split the file offers
    out = tmp_path / "landmarks"
    argv = ["--dataset", str(frames), "--out", str(out), "--quiet", *[a for s in TINY for a in ("--set", s)]]
    assert pretrain_landmarks.main([*argv, "--max-steps", "2"]) == 0
    # The run's config as written before the filter keys became null, the model gained transport and its
    # paste, and the trainer init_weights.
    saved = load_yaml(out / "config.yaml")
    saved["data"].update(train_key="train", valid_key="valid")
    del saved["model"]["transport"], saved["model"]["transport_std"], saved["model"]["paste"], saved["trainer"]["init_weights"]
    save_yaml(saved, out / "config.yaml")
    last = out / "checkpoints" / "last.ckpt"
    for setting, line in [("model.transport=true", "another config than the run's (model.transport: False -> True)"),
                          ("data.valid_key=held", "another split of the demos than the run's (data.train_key: 'train' -> "
                                                  "None, data.valid_key: 'valid' -> 'held')")]:
        assert pretrain_landmarks.main([*argv, "--set", setting, "--max-steps", "4"]) == 2
        assert f"error: {last}: resuming with {line}; fix: rerun with --config" in capsys.readouterr().err
    # null keys select the same train/valid demos, and transport false is the default the run had
    assert pretrain_landmarks.main([*argv, "--max-steps", "4"]) == 0
    assert torch.load(out / "landmarks.ckpt", weights_only=True)["global_step"] == 4
    assert (out / "logs" / "version_1").exists()  # resumed, not started again
