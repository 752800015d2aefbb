"""robomimic HDF5 layout: round trip and every validation error."""

import logging

import h5py
import numpy as np
import pytest

from iris_vision.data.robomimic_hdf5 import (
    DatasetError,
    Demo,
    demo_names,
    open_dataset,
    read_demo,
    read_env_args,
    read_masks,
    write_dataset,
)


def make_demo(n=5, with_images=False):
    obs = {"robot0_eef_pos": np.random.rand(n, 3), "object-state": np.random.rand(n, 10)}
    if with_images:
        obs["frontview_image"] = np.random.randint(0, 255, (n, 8, 8, 3), dtype=np.uint8)
    return Demo(actions=np.random.uniform(-1, 1, (n, 7)), rewards=np.zeros(n), dones=np.eye(1, n, n - 1)[0].astype(int),
                states=np.random.rand(n, 32), obs=obs, next_obs={k: v.copy() for k, v in obs.items()},
                model_file="<mujoco/>", attrs={"strategy": "left"})


ENV_ARGS = {"env_name": "Lift", "type": 1, "env_kwargs": {"robots": ["Panda"]}}


@pytest.fixture
def good(tmp_path):
    path = tmp_path / "good.hdf5"
    demos = [make_demo(5, True) for _ in range(11)]
    write_dataset(path, demos, ENV_ARGS, masks={"train": [f"demo_{i}" for i in range(10)], "valid": ["demo_10"]})
    return path, demos


def test_round_trip(good):
    path, demos = good
    assert not path.with_name(path.name + ".partial").exists()
    with open_dataset(path, require_states=True, image_keys=["frontview_image"], image_size=8) as f:
        assert demo_names(f)[:3] == ["demo_0", "demo_1", "demo_2"] and demo_names(f)[-1] == "demo_10"
        assert read_env_args(f) == ENV_ARGS
        assert f["data"].attrs["total"] == 55
        assert read_masks(f) == {"train": [f"demo_{i}" for i in range(10)], "valid": ["demo_10"]}
        back = read_demo(f, "demo_3")
        assert f["data/demo_3"].attrs["num_samples"] == 5
    src = demos[3]
    assert np.array_equal(back.actions, src.actions) and np.array_equal(back.states, src.states)
    assert all(np.array_equal(back.obs[k], src.obs[k]) for k in src.obs)
    assert back.model_file == "<mujoco/>" and back.attrs["strategy"] == "left"


def corrupt(path, edit):
    with h5py.File(path, "r+") as f:
        edit(f)


CASES = {
    "missing data group": (lambda f: f.move("data", "other"), "no 'data' group", {}),
    "missing actions": (lambda f: f["data/demo_2"].__delitem__("actions"), "demo_2: 'actions'", {}),
    "length mismatch": (lambda f: (f["data/demo_1/obs"].__delitem__("robot0_eef_pos"),
                                   f["data/demo_1/obs"].create_dataset("robot0_eef_pos", data=np.zeros((4, 3)))),
                        "demo_1: 'obs/robot0_eef_pos': has 4 rows", {}),
    "nan in actions": (lambda f: f["data/demo_4/actions"].__setitem__((2, 1), np.nan), "demo_4: 'actions': contains NaN", {}),
    "inf in obs": (lambda f: f["data/demo_0/next_obs/object-state"].__setitem__((1, 0), np.inf), "'next_obs/object-state'", {}),
    "states missing": (lambda f: f["data/demo_5"].__delitem__("states"), "demo_5: 'states'", {"require_states": True}),
    "model_file missing": (lambda f: f["data/demo_5"].attrs.__delitem__("model_file"), "model_file", {"require_states": True}),
    "image dtype": (lambda f: (f["data/demo_6/obs"].__delitem__("frontview_image"),
                               f["data/demo_6/obs"].create_dataset("frontview_image", data=np.zeros((5, 8, 8, 3), np.float32))),
                    "demo_6: 'obs/frontview_image': is float32", {"image_keys": ["frontview_image"]}),
    "image size": (lambda f: None, "images are 8x8, expected 128x128", {"image_keys": ["frontview_image"], "image_size": 128}),
    "image missing": (lambda f: f["data/demo_7/obs"].__delitem__("frontview_image"), "render_images.py",
                      {"image_keys": ["frontview_image"]}),
    "bad env_args": (lambda f: f["data"].attrs.__setitem__("env_args", "{not json"), "env_args", {}),
    "total mismatch": (lambda f: f["data"].attrs.__setitem__("total", 3), "['total'] is 3", {}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_validation_errors_name_file_demo_key_and_fix(good, case):
    path, _ = good
    edit, expected, kwargs = CASES[case]
    corrupt(path, edit)
    with pytest.raises(DatasetError) as err:
        open_dataset(path, **kwargs)
    message = str(err.value)
    assert str(path) in message and expected in message and "fix:" in message


def test_a_mask_naming_absent_demos_is_a_warning_naming_the_mask(good, caplog):
    """robomimic's dataset_states_to_obs.py --n K copies every mask of the full file: the file still
    opens, with one warning per mask however often it is opened (a split that uses the mask is
    refused: tests/test_sequence.py)."""
    path, _ = good
    corrupt(path, lambda f: (f["mask"].__delitem__("valid"), f["mask"].create_dataset("valid", data=[b"demo_10", b"demo_99"])))
    for _ in range(2):
        with open_dataset(path) as f:
            assert read_masks(f)["valid"] == ["demo_10", "demo_99"]
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and f"{path}: 'mask/valid' names demos the file lacks (demo_99)" in warnings[0]


def test_not_hdf5_and_truncated(tmp_path, good):
    text = tmp_path / "notes.hdf5"
    text.write_text("hello")
    with pytest.raises(DatasetError, match="not a readable HDF5 file"):
        open_dataset(text)
    path, _ = good
    truncated = tmp_path / "truncated.hdf5"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 3])
    with pytest.raises(DatasetError, match="truncated"):
        open_dataset(truncated)
    with pytest.raises(DatasetError, match="no such file"):
        open_dataset(tmp_path / "absent.hdf5")


def test_failed_write_leaves_nothing(tmp_path):
    path = tmp_path / "out.hdf5"

    def demos():
        yield make_demo()
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_dataset(path, demos(), ENV_ARGS)
    assert not path.exists() and not path.with_name("out.hdf5.partial").exists()


def _with_masks(path, n: int, masks: dict) -> str:
    write_dataset(path, [make_demo(3) for _ in range(n)], ENV_ARGS, masks=masks)
    return str(path)


def test_split_filter_keys_null_are_robomimic_s_train_valid_else_every_tenth_demo(tmp_path):
    from landmark.frames import split_demos

    names = [f"demo_{i}" for i in range(25)]
    both = _with_masks(tmp_path / "both.hdf5", 25, {"train": names[5:], "valid": names[:5], "best_10": names[:3]})
    assert split_demos(both) == (names[5:], names[:5])  # null keys: robomimic's split, as the file has it
    assert split_demos(both, "best_10", "valid") == (names[:3], names[:5])
    assert split_demos(both, train_key="best_10") == (names[:3], names[:5])  # the other, null, is its robomimic name
    tenth = (sorted(set(names) - {"demo_0", "demo_10"}, key=lambda n: int(n[5:])), ["demo_0", "demo_10"])
    # no valid split (a small collection): every tenth demo is held out, as with no filter keys at all
    assert split_demos(_with_masks(tmp_path / "train_only.hdf5", 25, {"train": names}), None, None) == tenth
    assert split_demos(_with_masks(tmp_path / "none.hdf5", 25, {})) == tenth


def test_split_filter_keys_named_must_exist(tmp_path):
    from landmark.frames import split_demos

    names = [f"demo_{i}" for i in range(12)]
    train_only = _with_masks(tmp_path / "train_only.hdf5", 12, {"train": names})
    # "valid" named explicitly is required like any key: before, it fell back to every tenth demo in silence
    with pytest.raises(DatasetError, match=r"'mask': has no mask/valid \(its filter keys: \['train'\]\); fix: name filter keys"):
        split_demos(train_only, "train", "valid")
    with pytest.raises(DatasetError, match=r"has no mask/trian \(its filter keys: \['train'\]\)"):
        split_demos(train_only, "trian")
    with pytest.raises(DatasetError, match=r"has 1 demo and no mask/train \+ mask/valid"):
        split_demos(_with_masks(tmp_path / "one.hdf5", 1, {}))
