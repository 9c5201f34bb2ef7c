"""The config schemas (``gp_jax.configs.schema``): every key of every config file has a rule
that its defaults pass; a value out of its range, an unknown key and values that do not go
together are refused before any work, naming the key, the value and what is allowed: in one
line on the command line, as a ``ConfigError`` (exit status 2) in the library."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest
from absl import flags

from gp_jax import configs, experiment, train

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
# every config file with every argument it takes, and the experiment kind it is for
VARIANTS = [
    *[("dnf_wce.py", a, "records") for a in ("", "quick", "original", "dinov2", "dinov2,quick")],
    *[("dnf_ce.py", a, "records") for a in ("", "original,quick")],
    *[("20bn_wce.py", a, "twentybn") for a in ("", "quick", "original", "dinov2,quick")],
    *[("20bn_ce.py", a, "twentybn") for a in ("", "original,quick")],
    *[("gridworld.py", a, "gridworld") for a in ("", "quick")],
    ("closed_loop.py", "", "closed_loop"),
]
FILES = {"records": "dnf_wce.py", "twentybn": "20bn_ce.py", "gridworld": "gridworld.py"}
FILES["closed_loop"] = "closed_loop.py"


def _config(kind: str, **values):
    """The default config of ``kind`` with dotted ``values`` (``{"data.num_workers": 2}``)."""
    config = configs.load(CONFIGS / FILES[kind])
    config.update_from_flattened_dict(values)
    return config


@pytest.mark.parametrize(("path", "arg", "kind"), VARIANTS)
def test_every_key_of_every_config_file_has_a_rule_its_default_passes(path, arg, kind):
    config = configs.load(CONFIGS / path, arg)
    assert set(configs.leaf_values(config)) <= set(configs.schema(kind).rules)
    assert configs.validate(config, kind) is config


BAD_VALUES = [
    ("records", "learning_rate", -1.0, "a finite number > 0"),
    ("records", "learning_rate", math.nan, "a finite number > 0"),
    ("records", "learning_rate", math.inf, "a finite number > 0"),
    ("records", "learning_rate", 0.0, "a finite number > 0"),
    ("records", "num_epochs", 0, "an integer >= 1"),
    ("records", "num_epochs", -1, "an integer >= 1"),
    ("records", "batch_size", 0, "an integer >= 1"),
    ("records", "data.eval_batch_size", -1, "an integer >= 0"),
    ("records", "data.num_workers", -1, "an integer >= 0"),
    ("records", "data.eval_frames", "last", "one of 'first', 'all', 'random'"),
    ("records", "dtype", "float16", "one of 'float32', 'bfloat16'"),
    ("records", "mode", "predict", "one of 'train', 'report'"),
    ("records", "eval_target", "state", "one of 'labels'"),
    ("records", "cb_beta", 1.0, "< 0 (from the counts) or in [0, 1)"),
    ("records", "lr_decay_factor", 0.0, "> 0 and <= 1"),
    ("records", "weight_decay", -0.1, ">= 0"),
    ("records", "grad_clip_norm", math.nan, "a finite number"),
    ("records", "seed", -1, "an integer >= 0"),
    ("records", "model.backbone.blocks", (1, 0, 1), "a tuple of integers >= 1"),
    ("records", "model.head_width", 2, "an integer >= 4"),
    ("records", "distributed.num_processes", -1, "an integer >= 0"),
    ("records", "box_evidence.margin", -1.0, ">= 0"),
    ("twentybn", "predict.split", "dev", "one of 'train', 'val', 'test'"),
    ("twentybn", "predict.count", 0, "an integer >= 1"),
    ("gridworld", "models", "oracle,nope", "of oracle, dnf_ce, half_dnf"),
    ("gridworld", "models", "oracle,oracle", "none twice"),
    ("gridworld", "models", " , ", "at least one"),
    ("gridworld", "eval_target", "labels", "one of 'state'"),
    ("gridworld", "generate.train", 0, "an integer >= 1"),
    ("closed_loop", "loop.fail", 1.5, "a finite number >= 0 and <= 1"),
    ("closed_loop", "loop.strategy", "dfs", "one of 'bfs', 'ucs', 'astar', 'greedy'"),
    ("closed_loop", "loop.time_limit", 0.0, "> 0"),
    ("closed_loop", "episodes", 0, "an integer >= 1"),
    ("closed_loop", "perceiver", "model", "one of 'auto', 'true'"),
]


@pytest.mark.parametrize(("kind", "key", "value", "allowed"), BAD_VALUES)
def test_a_value_out_of_its_range_is_refused_naming_key_value_and_what_is_allowed(
    kind, key, value, allowed
):
    with pytest.raises(configs.ConfigError) as error:
        configs.validate(_config(kind, **{key: value}), kind)
    message = str(error.value)
    assert message.startswith(f"config.{key}={value!r}: expected ") and allowed in message
    assert "\n" not in message


def test_values_that_do_not_go_together_are_refused_naming_each():
    cases = [
        ("records", {"loss": "ce", "loss_weighting": "class_balanced"}, "'ce' with 'none'"),
        ("records", {"model_name": "tiny"}, "a preset is chosen in the config file"),
        ("records", {"model.backbone.frozen": False, "model.backbone.batch_norm": "adapted"},
         "only on a frozen backbone"),
        ("records", {"distributed.num_processes": 2, "distributed.process_id": 2},
         "process_id < num_processes"),
        ("records", {"model.backbone.num_stages": 4, "model.backbone.blocks": (1, 1, 1)},
         "a block count for each"),
        ("gridworld", {"input.width": 32}, "square renderings"),
    ]  # fmt: skip
    for kind, values, why in cases:
        with pytest.raises(configs.ConfigError, match=why) as error:
            configs.validate(_config(kind, **values), kind)
        for key, value in values.items():
            assert f"config.{key}={value!r}" in str(error.value)


def test_a_key_the_schema_lacks_is_refused_at_every_depth():
    config = _config("records")
    config.data.num_workrs = 2  # unlocked, as a Python caller may have it
    with pytest.raises(configs.ConfigError, match="did you mean 'data.num_workers'"):
        configs.validate(config, "records")
    # another kind's file is not this command's config
    with pytest.raises(configs.ConfigError, match="config of the records experiment"):
        configs.validate(configs.load(CONFIGS / "gridworld.py"), "records")
    # a value where the schema has a group; a group replaced whole, a key short
    config = _config("records")
    del config["data"]
    config.data = 3
    with pytest.raises(configs.ConfigError, match=r"config.data=3: expected a group"):
        configs.validate(config, "records")
    config = _config("records")
    config.data = {"num_workers": 1}
    with pytest.raises(configs.ConfigError, match=r"no key 'data.eval_batch_size'"):
        configs.validate(config, "records")


def test_enumerated_rules_are_the_experiments_own_names():
    from gp_jax.envs.gridworld import experiment as gridworld

    words = configs.schema("gridworld").rules["models"].words
    assert words == gridworld.MODELS
    assert configs.load(CONFIGS / "gridworld.py").models == ",".join(gridworld.MODELS)  # all
    from gp_jax.envs.twentybn import experiment as twentybn

    assert configs.schema("records").rules["mode"].words == tuple(
        experiment.RecordsExperiment.modes
    )
    assert configs.schema("twentybn").rules["mode"].words == tuple(
        twentybn.TwentyBnExperiment.modes
    )


def _command_config(monkeypatch, kind: str, *args: str):
    """``command_config`` of a command line of experiment ``kind`` given ``args``, through
    the flag definition the command uses, in this process."""
    path = CONFIGS / FILES[kind]
    monkeypatch.setattr(sys, "argv", ["prog", *args])
    values = flags.FlagValues()
    holder = configs.define_config_flag(path, flag_values=values)
    values(sys.argv)
    return configs.command_config(holder, ["prog"], False, kind)


def test_command_line_refuses_a_bad_value_in_one_line_with_or_without_a_config_file(
    monkeypatch, capsys
):
    quick = f"--config={CONFIGS / 'dnf_wce.py'}:quick"
    cases = {
        (quick, "--config.learning_rate=-1"): "config.learning_rate=-1.0: expected a finite "
        "number > 0",
        ("--config.learning_rate=nan",): "config.learning_rate=nan: expected a finite number > 0",
        (quick, "--config.num_epochs=0"): "config.num_epochs=0: expected an integer >= 1",
        ("--config.batch_size=0",): "config.batch_size=0: expected an integer >= 1",
        (quick, "--config.data.eval_frames=last"): "config.data.eval_frames='last': expected "
        "one of 'first', 'all', 'random'",
    }
    for args, line in cases.items():
        with pytest.raises(SystemExit) as stop:
            _command_config(monkeypatch, "records", *args)
        assert stop.value.code == 2
        assert capsys.readouterr().err == f"error: {line}\n", args
    config = _command_config(monkeypatch, "closed_loop", "--config.loop.fail=0.5")
    assert config.loop.fail == 0.5 and config.is_locked


def test_the_library_refuses_a_bad_config_before_writing_anything(tmp_path, capsys):
    from gp_jax.closed_loop.experiment import ClosedLoopExperiment
    from gp_jax.envs.gridworld.experiment import GridworldExperiment

    records = _config("records", data_dir=str(tmp_path / "records"), num_epochs=0)
    assert experiment.run(records, tmp_path / "run") == 2
    assert capsys.readouterr().err == "error: config.num_epochs=0: expected an integer >= 1\n"
    with pytest.raises(configs.ConfigError, match="config.models='oracle,nope'"):
        GridworldExperiment().run(_config("gridworld", models="oracle,nope"), tmp_path / "grid")
    with pytest.raises(configs.ConfigError, match=r"config.loop.fail=2.0"):
        ClosedLoopExperiment().run(_config("closed_loop", **{"loop.fail": 2.0}), tmp_path / "cl")
    assert not list(tmp_path.iterdir())


def test_a_diverged_training_run_is_one_error_line(capsys):
    class Diverging(experiment.Experiment):
        def run(self, config, workdir):
            raise train.NonFiniteLossError("training diverged at step 3 (epoch 1): loss=nan")

    assert experiment.main(Diverging(), _config("records"), "unused") == 1
    assert capsys.readouterr().err == "error: training diverged at step 3 (epoch 1): loss=nan\n"
