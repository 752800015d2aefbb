"""One home per setting: evaluation settings (EvalConfig and configs/eval.yaml, everything else
overrides), the algorithm registry, ablation configs derived from IRIS's. No training here."""

import re
import subprocess
import sys

import pytest
import yaml

from iris_common.config import apply_overrides, load_yaml
from iris_vision.algos import ALGOS, algo_class, check_algo
from iris_vision.algos.base import PolicyModule
from iris_vision.algos.config import algo_config, load_config
from iris_vision.eval.config import EvalConfig, eval_config, load_eval_config, selection_config
from iris_vision.eval.evaluate import rollout_evaluator
from iris_vision.experiment.runner import TRAIN_EVAL_SEED, load_experiment
from iris_vision.scripts import train_iris

from conftest import ROOT

EXPERIMENT = {"name": "p", "dataset": "d.hdf5", "algos": ["bc"], "seeds": [0], "subsets": ["train"]}


# --- evaluation settings ---------------------------------------------------------------------------
def test_eval_yaml_holds_the_defaults_and_the_selection_instances():
    shipped = load_yaml(ROOT / "configs" / "eval.yaml")
    assert EvalConfig().seed == eval_config().seed == shipped["seed"] == 1000  # the test's instances
    assert selection_config().seed == TRAIN_EVAL_SEED == shipped["selection"]["seed"] == 5000
    assert selection_config().episodes == EvalConfig().episodes  # selection: changes only what it names
    # the training config's rollout: holds only overrides; the seed is configs/eval.yaml's
    assert "seed" not in load_yaml(ROOT / "configs" / "iris" / "base.yaml")["rollout"]


def test_every_shipped_evaluation_section_is_overrides_of_the_schema():
    for path in sorted((ROOT / "configs" / "iris").glob("*.yaml")):
        selection_config((str(path), load_yaml(path).get("rollout")))
    for path in sorted((ROOT / "configs" / "experiments").glob("*.yaml")):
        if "name" in load_yaml(path):  # an experiment, not one of their training files
            cfg = load_experiment(path)
            assert cfg["train_eval"]["seed"] == TRAIN_EVAL_SEED


def test_training_time_rollouts_resolve_as_before():
    """train.eval_every > 0 in train_iris.py: the same settings base.yaml's rollout: gave when it held the seed."""
    base = selection_config(("rollout", load_config("iris")["rollout"]), workers=0, progress=False)
    assert (base.episodes, base.seed, base.horizon, base.num_envs, base.workers) == (20, 5000, 400, 10, 0)
    assert base == EvalConfig(episodes=20, seed=5000, horizon=400, num_envs=10, workers=0, progress=False)
    gr = selection_config(("rollout", load_config("iris", ["configs/iris/graph_reach.yaml"])["rollout"]))
    assert (gr.episodes, gr.seed, gr.horizon, gr.num_envs) == (20, 5000, 10000, 20)
    # any field may be set there, the seed included, though base.yaml does not list it
    cfg = load_config("bc", overrides=["rollout.seed=6000", "rollout.precision=bf16"])
    assert selection_config(("rollout", cfg["rollout"])).seed == 6000
    with pytest.raises(ValueError, match=r"^--set rollout: unknown evaluation setting 'episdoes'; fix: use one of episodes"):
        rollout_evaluator(load_config("bc", overrides=["rollout.episdoes=3"]), "--set rollout")


def test_an_unknown_evaluation_key_is_refused_naming_file_and_key(tmp_path, capsys):
    path = tmp_path / "exp.yaml"
    path.write_text(yaml.safe_dump({**EXPERIMENT, "final_eval": {"episodes": 5, "epsiodes": 50}}))
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: final_eval: unknown evaluation setting 'epsiodes'; fix: "):
        load_experiment(path)
    path.write_text(yaml.safe_dump({**EXPERIMENT, "train_eval": {"seeds": 5000}}))
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: train_eval: unknown evaluation setting 'seeds'"):
        load_experiment(path)
    path.write_text(yaml.safe_dump(EXPERIMENT))
    with pytest.raises(ValueError, match=r"^--set final_eval: unknown evaluation setting 'episode'"):
        load_experiment(path, ["final_eval.episode=3"])
    with pytest.raises(ValueError, match=r"^--set train_eval: 3 is not a mapping of evaluation settings"):
        load_experiment(path, ["train_eval=3"])
    # a key of the schema may be set although the section does not list it; the selection seed stays recorded
    cfg = load_experiment(path, ["final_eval.seed=2000", "train_eval={episodes: 3}"])
    assert cfg["final_eval"] == {"seed": 2000} and cfg["train_eval"] == {"seed": 5000, "episodes": 3}

    # evaluate.py's --config file and --set
    own = tmp_path / "eval.yaml"
    own.write_text("episodes: 3\nnum_env: 2\n")
    with pytest.raises(ValueError, match=rf"^{re.escape(str(own))}: unknown evaluation setting 'num_env'"):
        load_eval_config(own)
    own.write_text("episodes: 3\n")
    assert load_eval_config(own, ["precision=bf16"], seed=7) == EvalConfig(episodes=3, precision="bf16", seed=7)
    with pytest.raises(ValueError, match="unknown key 'episode'"):
        load_eval_config(own, ["episode=3"])

    # train_iris.py: a --config file's rollout: by the file's name, before any training
    task = tmp_path / "task.yaml"
    task.write_text("rollout:\n  episdoes: 3\n")
    argv = ["--dataset", str(tmp_path / "absent.hdf5"), "--out", str(tmp_path / "run"), "--config", str(task), "--quiet"]
    assert train_iris.main(argv) == 2
    assert f"error: {task}: rollout: unknown evaluation setting 'episdoes'; fix: " in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_algo_eval_sets_one_algorithms_acting_settings_and_nothing_of_the_protocol(tmp_path):
    from iris_vision.experiment.runner import final_eval_config, train_eval_config

    path = tmp_path / "exp.yaml"
    exp = {**EXPERIMENT, "algos": ["iris", "bc_rnn"], "final_eval": {"episodes": 50, "num_envs": 5},
           "algo_eval": {"iris": {"goal_samples": 10}, "bc_rnn": None}}
    path.write_text(yaml.safe_dump(exp))
    cfg = load_experiment(path)
    for settings in (final_eval_config, train_eval_config):
        assert settings(cfg, "iris").goal_samples == 10 and settings(cfg, "bc_rnn").goal_samples is None
        assert settings(cfg, "iris").seed == settings(cfg, "bc_rnn").seed == settings(cfg).seed
    assert final_eval_config(cfg, "iris").episodes == final_eval_config(cfg, "bc_rnn").episodes == 50
    assert cfg["algo_eval"]["bc_rnn"] == {}  # an empty section
    assert load_experiment(path, ["algo_eval={iris: {goal_samples: 5}}"])["algo_eval"] == {"iris": {"goal_samples": 5}}
    one = load_experiment(path, ["algos=[bc_rnn]"])  # one model of the table's config: IRIS's section unused
    assert final_eval_config(one, "bc_rnn").goal_samples is None and one["algos"] == ["bc_rnn"]

    for section, message in [({"bc_rn": {"num_envs": 2}}, r"algo_eval: unknown algorithm 'bc_rn'"),
                             ({"bc": {"goal_sample": 10}}, r"algo_eval.bc: unknown evaluation setting 'goal_sample'"),
                             ({"iris": {"horizon": 400}}, r"algo_eval.iris: 'horizon' is the protocol's, the same for every"),
                             ({"iris": {"goal_sample": 10}}, r"algo_eval.iris: unknown evaluation setting 'goal_sample'"),
                             ([{"iris": {}}], r"'algo_eval': .* is not a mapping of algorithm to evaluation settings")]:
        path.write_text(yaml.safe_dump({**exp, "algo_eval": section}))
        with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: {message}"):
            load_experiment(path)


def test_selection_seeds_still_may_not_overlap_the_test(tmp_path):
    path = tmp_path / "exp.yaml"
    path.write_text(yaml.safe_dump({**EXPERIMENT, "eval_every": 5, "select": "best", "final_eval": {"episodes": 50}}))
    assert load_experiment(path)["train_eval"]["seed"] == 5000
    with pytest.raises(ValueError, match=r"seeds 1040\.\.1139 \(train_eval\) overlap the test seeds 1000\.\.1049"):
        load_experiment(path, ["train_eval.seed=1040"])  # train_eval.episodes: configs/eval.yaml's 100


def test_selection_and_test_horizons_are_compared_as_the_evaluations_run(tmp_path, monkeypatch):
    from iris_vision.eval import config

    from iris_helpers import write_lines

    lines = write_lines(tmp_path / "lines.hdf5")  # Graph Reach: the task's horizon is 10000
    path = tmp_path / "exp.yaml"
    path.write_text(yaml.safe_dump({**EXPERIMENT, "dataset": str(lines), "eval_every": 5, "select": "best"}))
    assert load_experiment(path, ["train_eval.horizon=10000"])  # final_eval unset: the task's, the same
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: train_eval.horizon 400 differs from final_eval.horizon "
                                         r"10000 \(unset: the task's, \S+eval.yaml: horizons\); .* set train_eval.horizon and"):
        load_experiment(path, ["train_eval.horizon=400"])
    # a horizon in configs/eval.yaml's selection: is the one train_eval runs with
    monkeypatch.setattr(config, "SELECTION", {**config.SELECTION, "horizon": 300})
    with pytest.raises(ValueError, match=r"train_eval.horizon 300 \(\S+eval.yaml: selection\) differs from final_eval.horizon "
                                         r"10000 \(unset: the task's"):
        load_experiment(path)
    assert load_experiment(path, ["final_eval.horizon=300"])
    # train_eval never runs: no horizon to match, nor a dataset to read for it
    path.write_text(yaml.safe_dump({**EXPERIMENT, "train_eval": {"horizon": 400}}))
    assert load_experiment(path)["train_eval"]["horizon"] == 400


# --- algorithms ------------------------------------------------------------------------------------
def test_one_registry_names_every_algorithm_and_its_config():
    algo_files = {p.stem for p in (ROOT / "configs" / "iris").glob("*.yaml")} - {"base", "graph_reach"}
    assert set(ALGOS) == algo_files
    for name in ALGOS:
        assert issubclass(algo_class(name), PolicyModule) and load_config(name)["algo"]["name"] == name
    with pytest.raises(ValueError, match=r"^x\.yaml: 'algos': unknown algorithm 'irs'; fix: choose among iris, iris_no_q"):
        check_algo("irs", "x.yaml: 'algos'")
    with pytest.raises(ValueError, match="unknown algorithm 'irs'"):
        load_config("irs")


def test_a_task_file_naming_an_unknown_algorithm_is_refused(tmp_path):
    task = tmp_path / "task.yaml"
    task.write_text("algos:\n  iris_noq:\n    goal: {lr: 1.0e-3}\n")  # its settings would be dropped without a word
    with pytest.raises(ValueError, match=rf"^{re.escape(str(task))}: 'algos': unknown algorithm 'iris_noq'"):
        load_config("iris", [task])


def test_train_iris_reads_the_registry_without_importing_torch():
    code = ("import sys; from iris_vision.scripts import train_iris; from iris_vision.algos import ALGOS; "
            "assert 'torch' not in sys.modules, 'torch imported'; print(train_iris.ALGOS is ALGOS)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == "True", out.stderr


def test_iris_no_goal_vae_is_iris_yaml_and_its_differences():
    """It derives from iris.yaml, as iris_no_q does: no copied section to drift from IRIS's."""
    own = load_yaml(ROOT / "configs" / "iris" / "iris_no_goal_vae.yaml")
    assert own == {"derive": "iris"}  # the regressor reads goal.hidden, lr and residual: IRIS's, unchanged
    assert algo_config("iris_no_goal_vae") == algo_config("iris")
    iris, ablation = load_config("iris")["algo"], load_config("iris_no_goal_vae")["algo"]
    assert {**iris, "name": "iris_no_goal_vae"} == ablation
    # a task file's own section for it still applies over IRIS's settings
    gr = load_config("iris_no_goal_vae", ["configs/iris/graph_reach.yaml"])["algo"]
    assert gr["goal"]["hidden"] == [256, 256] and gr["goal"]["residual"] is True and gr["actor"]["lstm_hidden"] == 128
    assert gr["horizon"] == iris["horizon"] == 10


# --- overrides -------------------------------------------------------------------------------------
def test_an_override_that_is_not_yaml_is_one_line_naming_it_and_quoted_lists_work():
    cfg = {"train_overrides": [], "data": {"obs_keys": None}}
    with pytest.raises(ValueError, match=r"override 'train_overrides=\[a=1,k=\[x\]\]': the value is not YAML.*quote"):
        apply_overrides(cfg, ["train_overrides=[a=1,k=[x]]"])
    out = apply_overrides(cfg, ["train_overrides=[a=1, 'data.obs_keys=[x,y]']", "data.obs_keys=[x, y]"])
    assert out["train_overrides"] == ["a=1", "data.obs_keys=[x,y]"] and out["data"]["obs_keys"] == ["x", "y"]
    assert apply_overrides(out, out["train_overrides"][1:])["data"]["obs_keys"] == ["x", "y"]
