"""Loading, overriding, validating and locking experiment configs (``ml_collections``).

The values live in the config files under ``configs/`` (one base schema per experiment kind:
``configs/base.py``, ``records.py``, ``twentybn.py``, ``gridworld.py``, ``closed_loop.py``;
docs/design.md, "Configs"). A command line loads its file with ``--config=FILE[:ARG]``
(:func:`define_config_flag`), overrides values one by one (``--config.num_epochs=2``) and
gets the result validated and locked (:func:`command_config`). What each kind's values may
be is one table here, :func:`schema` (a :class:`Rule` per key, :class:`Constraint` between
keys): a key the table lacks, a value out of its range or a constraint broken is a
:class:`ConfigError` naming the key, the value and what is allowed, a one-line usage error
on the command line before any work is done; nothing downstream can add a key. The same file
can be loaded in Python with :func:`load` and checked with :func:`validate`.

Deprecated spellings (:data:`DEPRECATED_FLAGS`) still work for one release, with a warning.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import importlib.util
import math
import numbers
import os
import re
import sys
import types
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NoReturn

import ml_collections

if TYPE_CHECKING:
    from absl.flags import FlagValues

# old spelling -> the one flag every command line uses now
DEPRECATED_FLAGS = {
    "--data-dir": "--config.data_dir",  # 20BN command lines before the one data flag
    "--config.data.dir": "--config.data_dir",  # Gridworld, when ``data`` meant generation
    "--config.data.train": "--config.generate.train",
    "--config.data.test": "--config.generate.test",
    "--config.data.seed": "--config.generate.seed",
    "--config.eval_batch_size": "--config.data.eval_batch_size",
}
# a config override on absl's command line, as ml_collections reads one: its key is group 1
OVERRIDE = re.compile(r"^--?(?:no)?config\.([^=]*)")


class ConfigError(ValueError):
    """A config file, key or value the schema does not allow; the message names it."""


def variant(
    config: ml_collections.ConfigDict,
    arg: str,
    quick: Callable[[ml_collections.ConfigDict], ml_collections.ConfigDict],
    presets: Mapping[str, Callable[[ml_collections.ConfigDict], ml_collections.ConfigDict]]
    | None = None,
) -> ml_collections.ConfigDict:
    """A config file's ``get_config(arg)``: ``arg`` is "" (``config``) or comma-separated
    words, at most one preset name of ``presets`` and "quick": the preset is applied first,
    then ``quick`` (e.g. ``FILE:original,quick``, the smoke-run size of the preset)."""
    presets = dict(presets or {})
    words = [w.strip() for w in arg.split(",") if w.strip()]
    allowed = ["quick", *presets]
    unknown = [w for w in words if w not in allowed]
    chosen = [w for w in words if w in presets]
    if unknown or len(chosen) > 1 or len(set(words)) < len(words):
        raise ConfigError(
            f"config argument {arg!r}: expected none or comma-separated words of {allowed} "
            "with at most one preset (FILE:quick, FILE:PRESET, FILE:PRESET,quick)"
        )
    for name in chosen:
        config = presets[name](config)
    return quick(config) if "quick" in words else config


# ---------------------------------------------------------------------------------------
# Keys


def key_paths(config: Mapping[str, Any] | ml_collections.ConfigDict, prefix: str = "") -> list[str]:
    """Every dotted key of ``config``, groups and their fields (``data``, ``data.num_workers``)."""
    out = []
    for k, v in config.items():
        path = f"{prefix}{k}"
        out.append(path)
        if isinstance(v, ml_collections.ConfigDict | dict):
            out.extend(key_paths(v, f"{path}."))
    return out


def leaf_values(
    config: Mapping[str, Any] | ml_collections.ConfigDict, prefix: str = ""
) -> dict[str, Any]:
    """``{dotted key: value}`` of every field of ``config`` that is not a group."""
    out: dict[str, Any] = {}
    for k, v in config.items():
        if isinstance(v, ml_collections.ConfigDict | dict):
            out.update(leaf_values(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def unknown_key(key: str, valid: Sequence[str], where: str) -> ConfigError:
    """The error for ``key`` missing from a schema whose keys are ``valid``."""
    close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.6)
    if not close:  # a mistyped last part: compare within its group
        group, _, last = key.rpartition(".")
        names = [v.rpartition(".")[2] for v in valid if v.rpartition(".")[0] == group]
        close = [f"{group}.{m}" if group else m for m in difflib.get_close_matches(last, names, 1)]
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ConfigError(f"{where}: unknown key {key!r}{hint}")


def lock(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """``config`` locked: values may change, keys may not be added (a typo raises)."""
    config.lock()
    return config


# ---------------------------------------------------------------------------------------
# Values: what each key of each experiment kind may hold


@dataclasses.dataclass(frozen=True)
class Rule:
    """What one config value may be: ``accepts(value)``; ``expected`` says it in an error;
    ``words``: the allowed words of an enumeration (empty otherwise); ``optional``: a key
    only some presets have (a config may lack it)."""

    expected: str
    accepts: Callable[[Any], bool]
    words: tuple[str, ...] = ()
    optional: bool = False


@dataclasses.dataclass(frozen=True)
class Constraint:
    """A rule between values: ``holds(*values of keys)``, checked when every key is there."""

    keys: tuple[str, ...]
    holds: Callable[..., bool]
    expected: str


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


def _text(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(x)


def _bounds(low: float | None, high: float | None, above: float | None) -> str:
    parts = [f"> {_text(above)}"] if above is not None else []
    parts += [f">= {_text(low)}"] if low is not None else []
    parts += [f"<= {_text(high)}"] if high is not None else []
    return " and ".join(parts)


def _within(v: float, low: float | None, high: float | None, above: float | None) -> bool:
    return (
        (low is None or v >= low) and (high is None or v <= high) and (above is None or v > above)
    )


def integer(low: int | None = None, high: int | None = None) -> Rule:
    """An integer in ``[low, high]`` (None: unbounded)."""
    bounds = _bounds(low, high, None)
    return Rule(
        f"an integer {bounds}".rstrip(),
        lambda v: _is_int(v) and _within(v, low, high, None),
    )


def number(low: float | None = None, high: float | None = None, above: float | None = None) -> Rule:
    """A finite number in ``[low, high]``, ``> above`` (None: unbounded)."""
    bounds = _bounds(low, high, above)
    return Rule(
        f"a finite number {bounds}".rstrip(),
        lambda v: _is_number(v) and _within(v, low, high, above),
    )


def one_of(*words: str) -> Rule:
    """One of ``words``."""
    return Rule(f"one of {', '.join(map(repr, words))}", lambda v: v in words, tuple(words))


def some_of(*words: str) -> Rule:
    """Comma-separated, at least one, each one of ``words`` and none twice."""

    def accepts(v: Any) -> bool:
        names = [w.strip() for w in v.split(",") if w.strip()] if isinstance(v, str) else []
        return bool(names) and len(set(names)) == len(names) and set(names) <= set(words)

    return Rule(
        f"comma-separated names, at least one and none twice, of {', '.join(words)}",
        accepts,
        tuple(words),
    )


def counts(low: int = 1) -> Rule:
    """None or a tuple of integers >= ``low`` (blocks per stage)."""
    return Rule(
        f"none or a tuple of integers >= {low}",
        lambda v: v is None or (isinstance(v, tuple) and all(_is_int(x) and x >= low for x in v)),
    )


def numbers_of(length: int, above: float | None = None) -> Rule:
    """A tuple of ``length`` finite numbers (> ``above``)."""
    return Rule(
        f"a tuple of {length} finite numbers" + (f" > {_text(above)}" if above is not None else ""),
        lambda v: (
            isinstance(v, tuple | list)
            and len(v) == length
            and all(_is_number(x) and (above is None or x > above) for x in v)
        ),
    )


def optional(rule: Rule) -> Rule:
    """``rule`` of a key only some presets have."""
    return dataclasses.replace(rule, optional=True)


BOOLEAN = Rule("true or false", lambda v: isinstance(v, bool))
TEXT = Rule("a string", lambda v: isinstance(v, str))
SEED = integer(0, 2**32 - 1)
FRACTION = number(0.0, 1.0)


@dataclasses.dataclass(frozen=True)
class Schema:
    """The keys of one experiment kind's config, each with its :class:`Rule`, and the
    :class:`Constraint` s between them: a key the schema lacks is an error, and so is one
    it has that the config lacks (unless ``optional``)."""

    kind: str
    rules: Mapping[str, Rule]
    constraints: tuple[Constraint, ...] = ()

    def __post_init__(self) -> None:  # read-only: one schema serves every caller
        object.__setattr__(self, "rules", types.MappingProxyType(dict(self.rules)))

    def extend(
        self, kind: str, rules: Mapping[str, Rule], constraints: Sequence[Constraint] = ()
    ) -> Schema:
        """The schema of ``kind``: this one with ``rules`` added (or replacing its own) and
        ``constraints``."""
        return Schema(kind, {**self.rules, **rules}, (*self.constraints, *constraints))

    def validate(self, config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
        """``config`` after checking every key and value of it.

        Raises:
          ConfigError: the first unknown or missing key, value out of its rule or broken
            constraint, as ``config.KEY=VALUE: expected ...``.
        """
        groups = {k.rpartition(".")[0] for k in self.rules} - {""}
        groups |= {g.rsplit(".", i)[0] for g in groups for i in range(g.count(".") + 1)}
        values = leaf_values(config)
        where = f"config of the {self.kind} experiment"
        for key, value in values.items():
            rule = self.rules.get(key)
            if rule is None and key in groups:
                raise ConfigError(f"config.{key}={value!r}: expected a group of values")
            if rule is None:
                raise unknown_key(key, [*self.rules, *groups], where)
            if not rule.accepts(value):
                raise ConfigError(f"config.{key}={value!r}: expected {rule.expected}")
        for key, rule in self.rules.items():
            if key not in values and not rule.optional:
                raise ConfigError(
                    f"{where}: no key {key!r} ({rule.expected}); a config of another "
                    "experiment, or a group replaced whole?"
                )
        for c in self.constraints:
            if all(k in values for k in c.keys) and not c.holds(*(values[k] for k in c.keys)):
                got = ", ".join(f"config.{k}={values[k]!r}" for k in c.keys)
                raise ConfigError(f"{got}: expected {c.expected}")
        return config


# The records experiment's losses (by the title its report gives each) and what a run of it
# does (`configs/records.py`, `gp_jax.experiment.RecordsExperiment.modes`).
LOSS_TITLES = {"ce": "DNF CE", "wce": "DNF WCE"}
RUN_MODES = ("train", "report")


@functools.cache
def _schemas() -> dict[str, Schema]:
    """Every experiment kind's :class:`Schema`, by the name of its experiment
    (``gp_jax.experiment.Experiment.name``). The enumerations are the library's own."""
    from gp_jax import model
    from gp_jax.data import pipeline
    from gp_jax.model import dinov2, predicate_net, resnet
    from gp_jax.pddl import planner
    from gp_jax.train import steps

    # configs/base.py: what every training experiment shares, the model included
    base = Schema(
        "base",
        {
            "seed": SEED,
            "model_name": one_of(*predicate_net.PRESETS),
            "model.preset": one_of(*predicate_net.PRESETS),
            "model.backbone.arch": one_of(*resnet.ARCHS, *dinov2.ARCHS),
            "model.backbone.width": integer(1),
            "model.backbone.num_stages": integer(1, 4),
            "model.backbone.blocks": counts(1),
            "model.backbone.frozen": BOOLEAN,
            "model.backbone.batch_norm": one_of(*resnet.BATCH_NORM_MODES),
            # DINOv2 presets only: sizes that override the arch's
            **{f"model.backbone.vit.{k}": optional(integer(1)) for k in predicate_net.TINY_VIT},
            "model.roi_size": integer(1),
            "model.sampling_ratio": integer(-1),  # <= 0: adaptive
            "model.aligned": BOOLEAN,
            "model.box_channels": integer(1),
            "model.head_width": integer(4),  # a bottleneck of head_width // 4 channels
            "model.head_blocks": integer(1),
            "model.pixel_mean": optional(numbers_of(3)),  # DINOv2 presets only
            "model.pixel_std": optional(numbers_of(3, above=0.0)),
            "backbone_weights": TEXT,
            "dtype": one_of(*model.DTYPES),
            "expect_pretrained": BOOLEAN,
            "num_epochs": integer(1),
            "batch_size": integer(1),
            "learning_rate": number(above=0.0),
            "weight_decay": number(0.0),
            "lr_decay_factor": number(high=1.0, above=0.0),
            "lr_decay_epochs": integer(0),  # 0: no decay
            "grad_clip_norm": number(),  # <= 0: no clipping
            "loss_weighting": one_of("none", "class_balanced"),
            "cb_beta": Rule(
                "a finite number < 0 (from the counts) or in [0, 1)",
                lambda v: _is_number(v) and v < 1.0,
            ),
            "constraint_weight": number(0.0),  # 0: no constraint loss
            "absent_objects": one_of(*model.ABSENT_MODES),
            "loss_reduction": one_of(*steps.LOSS_REDUCTIONS),
            "eval_target": one_of("labels"),
            "log_every_steps": integer(1),
            "checkpoint_max_to_keep": integer(1),
            "progress": BOOLEAN,
            "input.height": integer(1),
            "input.width": integer(1),
            "input.target_height": integer(0),  # 0: the frame's own height
            "data.num_workers": integer(0),
            "data.eval_batch_size": integer(0),  # 0: batch_size
            "data.eval_frames": one_of(*pipeline.EVAL_FRAMES),
            "data.train_frames": one_of(*pipeline.TRAIN_FRAMES),
        },
        (
            Constraint(
                ("model_name", "model.preset"),
                lambda name, preset: name == preset,
                "the same preset: a preset is chosen in the config file (FILE:quick picks "
                "'tiny'), not by --config.model_name",
            ),
            Constraint(
                ("model.backbone.batch_norm", "model.backbone.frozen"),
                lambda bn, frozen: bn != "adapted" or frozen,
                "'adapted' BatchNorm only on a frozen backbone (a trainable one always trains "
                "its BatchNorm)",
            ),
            Constraint(
                ("model.backbone.arch", "model.backbone.batch_norm"),
                lambda arch, bn: not dinov2.is_dinov2(arch) or bn == "frozen",
                "batch_norm 'frozen' under a DINOv2 backbone (a ViT has no BatchNorm)",
            ),
            Constraint(
                ("model.backbone.num_stages", "model.backbone.blocks"),
                lambda stages, blocks: blocks is None or len(blocks) >= stages,
                "a block count for each of the num_stages stages",
            ),
            Constraint(
                ("model.backbone.vit.hidden_size", "model.backbone.vit.num_heads"),
                lambda hidden, heads: hidden % heads == 0,
                "hidden_size a multiple of num_heads",
            ),
        ),
    )
    # configs/records.py: python -m experiments.train
    records = base.extend(
        "records",
        {
            "data_dir": TEXT,
            "mode": one_of(*RUN_MODES),
            "preset": one_of("paper", "original", "dinov2"),
            "loss": one_of(*LOSS_TITLES),
            "box_evidence.visible": TEXT,
            "box_evidence.contact": TEXT,
            "box_evidence.margin": number(0.0),
            "sharding": one_of("auto", "none"),
            "distributed.coordinator_address": TEXT,
            "distributed.num_processes": integer(0),  # 0: from the environment
            "distributed.process_id": integer(-1),  # -1: from the environment
        },
        (
            Constraint(
                ("loss", "loss_weighting"),
                lambda loss, weighting: (
                    weighting == ("class_balanced" if loss == "wce" else "none")
                ),
                "loss 'wce' with loss_weighting 'class_balanced', 'ce' with 'none' (the config "
                "file picks both)",
            ),
            Constraint(
                ("distributed.num_processes", "distributed.process_id"),
                lambda num, pid: num <= 0 or pid < num,
                "process_id < num_processes",
            ),
        ),
    )
    # configs/twentybn.py: python -m experiments.20bn_wce / 20bn_ce
    twentybn = records.extend(
        "twentybn",
        {
            "mode": one_of(*RUN_MODES, "predict"),
            "predict.videos": TEXT,
            "predict.count": integer(1),
            "predict.split": one_of("train", "val", "test"),
            "predict.step": integer(-1),  # -1: the latest
        },
    )
    # configs/gridworld.py: python -m experiments.gridworld (one fit per model; the models
    # differ only in loss_weighting)
    gridworld = base.extend(
        "gridworld",
        {
            "models": some_of(
                "oracle", "dnf_ce", "half_dnf", "dnf_wce", "dnf_ce_unshared", "dnf_ce_constraint"
            ),
            "eval_target": one_of("state"),
            "data_dir": TEXT,
            "generate.train": integer(1),
            "generate.test": integer(1),
            "generate.val": integer(0),  # 0: no calibration
            # = gp_jax.envs.gridworld.decoded.CALIBRATIONS (the core imports no environment)
            "calibration": one_of("none", "temperature", "platt"),
            "calibration_fit": one_of("state", "labels"),  # = ...decoded.CALIBRATION_FITS
            "dnf_ce_constraint_weight": number(0.0),
            "generate.seed": SEED,
            "curve_examples": integer(1),
        },
        (
            Constraint(
                ("input.height", "input.width", "input.target_height"),
                lambda h, w, t: h == w and t in (0, h),
                "square renderings: input.height = input.width, target_height 0 or the same",
            ),
        ),
    )
    # configs/closed_loop.py: python -m experiments.closed_loop
    closed_loop = Schema(
        "closed_loop",
        {
            "checkpoint": TEXT,
            "perceiver": one_of("auto", "true"),
            "episodes": integer(1),
            "seed": SEED,
            "goals": TEXT,
            "start": one_of("random", "init"),
            "image_size": integer(0),  # 0: the checkpoint's
            "fill_static": BOOLEAN,
            "project": BOOLEAN,
            "progress": BOOLEAN,
            "loop.fail": FRACTION,
            "loop.disturb": FRACTION,
            "loop.max_steps": integer(1),
            "loop.threshold": FRACTION,
            "loop.strategy": one_of(*planner.STRATEGIES),
            "loop.max_nodes": integer(1),
            "loop.time_limit": number(above=0.0),
            "loop.max_retries": integer(0),  # 0: never give an action up
        },
    )
    return {s.kind: s for s in (records, twentybn, gridworld, closed_loop)}


def schema(kind: str) -> Schema:
    """The :class:`Schema` of experiment kind ``kind`` ("records", "twentybn", "gridworld",
    "closed_loop": the ``name`` of its ``gp_jax.experiment.Experiment``)."""
    schemas = _schemas()
    if kind not in schemas:
        raise KeyError(f"no config schema for experiment kind {kind!r}; kinds: {list(schemas)}")
    return schemas[kind]


def validate(config: ml_collections.ConfigDict, kind: str) -> ml_collections.ConfigDict:
    """``config`` after checking it against the schema of ``kind`` (:func:`schema`).

    Raises:
      ConfigError: an unknown or missing key, a value out of its range, or values that do not go
        together, named as ``config.KEY=VALUE: expected ...``.
    """
    return schema(kind).validate(config)


# ---------------------------------------------------------------------------------------
# Files and command lines


def load(path: str | os.PathLike[str], arg: str = "") -> ml_collections.ConfigDict:
    """``get_config(arg)`` of the config file at ``path`` (unlocked, for overriding).

    Raises:
      ConfigError: no such file, a file without ``get_config``, or an ``arg`` it refuses.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ConfigError(f"{path}: no such config file")
    spec = importlib.util.spec_from_file_location(f"_config_{abs(hash(path))}", path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"{path}: not a Python config file")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not callable(getattr(module, "get_config", None)):
        raise ConfigError(f"{path}: not a config file (it defines no get_config)")
    return module.get_config(arg) if arg else module.get_config()


def check_overrides(config: ml_collections.ConfigDict, argv: Sequence[str], where: str) -> None:
    """Raises :class:`ConfigError` for the first ``--config.KEY[=VALUE]`` of ``argv`` (or
    ``--noconfig.KEY``) whose KEY ``config`` lacks."""
    valid = key_paths(config)
    for a in argv:
        match = OVERRIDE.match(a)
        if match and match[1] not in valid:
            raise unknown_key(match[1], valid, f"--config.{match[1]} ({where})")


def usage_error(error: ConfigError) -> NoReturn:
    """Stops a command line with ``error`` as one line on stderr, exit status 2."""
    print(f"error: {error}", file=sys.stderr)
    sys.exit(2)


def replace_deprecated(
    argv: Sequence[str],
    aliases: Mapping[str, str] | None = None,
    switches: Mapping[str, str] | None = None,
) -> list[str]:
    """``argv`` with :data:`DEPRECATED_FLAGS` and a command's own old ``aliases`` (flag ->
    ``--config.KEY``) spelled the current way (a FutureWarning for each); ``--data-dir DIR``
    becomes ``--config.data_dir=DIR`` (absl's config overrides take their value in the same
    argument, and come after ``--config=FILE``: the rewritten ones go last). ``switches``
    are old value-less flags (flag -> ``--config.KEY=VALUE``)."""
    table = {**DEPRECATED_FLAGS, **dict(aliases or {})}
    switches = dict(switches or {})
    kept: list[str] = []
    rewritten: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args):
        name, eq, value = args[i].partition("=")
        i += 1
        if name in switches and not eq:
            new = switches[name]
        elif name in table:
            new = table[name]
            if not eq and i < len(args):
                value, i = args[i], i + 1
            new = f"{new}={value}"
        else:
            kept.append(args[i - 1])
            continue
        warnings.warn(
            f"{name} is deprecated and will be removed in the next release; use "
            f"{new.partition('=')[0]}",
            FutureWarning,
            stacklevel=2,
        )
        rewritten.append(new)
    return kept + rewritten


def define_config_flag(
    path: str | os.PathLike[str],
    aliases: Mapping[str, str] | None = None,
    switches: Mapping[str, str] | None = None,
    flag_values: FlagValues | None = None,
) -> Any:
    """``--config=FILE[:ARG]`` (``ml_collections.config_flags``) with default ``path`` (a
    ``configs/*.py`` file), every value overridable as ``--config.KEY=VALUE``; and
    ``--quick``, shorthand for ``--config=path:quick``. Returns the flag holder (``.value``).

    Call it at import time of a ``__main__`` module, before absl parses the command line.
    Deprecated flag spellings (and the command's own old ``aliases`` / ``switches``,
    :func:`replace_deprecated`) are rewritten with a warning. The chosen file is loaded
    here once, so that a missing file, an argument it refuses and an unknown
    ``--config.KEY`` (with or without ``--config=FILE``) stop the command with a one-line
    usage error naming the nearest valid key (:func:`usage_error`). ``flag_values``: where
    the flags go (default absl's global ``FLAGS``; a fresh ``FlagValues`` lets a test call
    this more than once in one process).
    """
    from absl import flags
    from ml_collections import config_flags

    flag_values = flags.FLAGS if flag_values is None else flag_values

    argv = replace_deprecated(sys.argv[1:], aliases, switches)
    # "--config FILE" as "--config=FILE": the file is read below from that one argument
    for i in range(len(argv) - 1, -1, -1):
        if argv[i] == "--config" and i + 1 < len(argv):
            argv[i : i + 2] = [f"--config={argv[i + 1]}"]
    # absl takes --config.KEY=VALUE only after --config=FILE: the file goes first
    files = [a for a in argv if a.startswith("--config=")]
    sys.argv[1:] = files + [a for a in argv if not a.startswith("--config=")]
    # --quick picks the config file's argument, which absl parses before any flag's value is
    # known: read it from the command line itself.
    quick = "--quick" in sys.argv[1:]
    if quick and files:
        # absl would take the explicit file and drop --quick without a word
        usage_error(
            ConfigError(
                f"--quick with {files[0]}: give the file's argument instead, e.g. "
                f"--config={os.fspath(path)}:quick or FILE:PRESET,quick"
            )
        )
    default = os.fspath(path) + (":quick" if quick else "")
    chosen = files[-1].partition("=")[2] if files else default
    file, _, arg = chosen.partition(":")
    try:
        check_overrides(load(file, arg), sys.argv[1:], file)
    except ConfigError as e:
        usage_error(e)
    flags.DEFINE_bool(
        "quick", False, f"shorthand for --config={os.fspath(path)}:quick", flag_values=flag_values
    )
    return config_flags.DEFINE_config_file(
        "config",
        default,
        "a configs/*.py file, FILE:ARG passes ARG to its get_config; --config.KEY=VALUE "
        "overrides one value",
        flag_values=flag_values,
    )


def command_config(
    config_flag: Any,
    argv: Sequence[str],
    no_progress: bool,
    kind: str,
    required: Sequence[str] = (),
) -> ml_collections.ConfigDict:
    """An experiment command line's config (absl ``main(argv)``), validated against the
    schema of experiment ``kind`` (:func:`validate`; a bad value stops the command with a
    one-line usage error before any work) and locked: no positional arguments, a missing
    ``required`` value (e.g. "data_dir") as a usage error, ``--no-progress`` applied. Sets
    absl's logging to WARNING (its default INFO would print every checkpoint)."""
    from absl import app, logging

    if len(argv) > 1:
        raise app.UsageError(f"unexpected arguments {list(argv[1:])}")
    logging.set_verbosity(logging.WARNING)
    config = config_flag.value
    try:
        validate(config, kind)
    except ConfigError as e:
        usage_error(e)
    for key in required:
        if not str(config[key]):
            raise app.UsageError(f"--config.{key}=DIR is required")
    if no_progress:
        config.progress = False
    return lock(config)
