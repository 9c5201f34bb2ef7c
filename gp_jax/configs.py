"""Loading, overriding, checking and locking experiment configs (``ml_collections``).

The values live in the config files under ``configs/`` (one base schema per experiment kind:
``configs/base.py``, ``records.py``, ``twentybn.py``, ``gridworld.py``, ``closed_loop.py``;
docs/design.md, "Configs"). A command line loads its file with ``--config=FILE[:ARG]``
(:func:`define_config_flag`), overrides values one by one (``--config.num_epochs=2``) and
gets the result checked and locked (:func:`command_config`): a key the schema lacks is a
usage error naming the nearest valid key (:class:`ConfigError`), and nothing downstream can
add one. The same file can be loaded in Python with :func:`load`.

Deprecated spellings (:data:`DEPRECATED_FLAGS`) still work for one release, with a warning.
"""

from __future__ import annotations

import difflib
import importlib.util
import os
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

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


class ConfigError(ValueError):
    """A config key or value the schema does not allow; the message names it."""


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
        raise ValueError(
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


def unknown_key(key: str, valid: Sequence[str], where: str) -> ConfigError:
    """The error for ``key`` missing from a schema whose keys are ``valid``."""
    close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.6)
    if not close:  # a mistyped last part: compare within its group
        group, _, last = key.rpartition(".")
        names = [v.rpartition(".")[2] for v in valid if v.rpartition(".")[0] == group]
        close = [f"{group}.{m}" if group else m for m in difflib.get_close_matches(last, names, 1)]
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ConfigError(f"{where}: unknown key {key!r}{hint}")


def check_keys(
    config: ml_collections.ConfigDict, schema: ml_collections.ConfigDict, where: str = "config"
) -> None:
    """Raises :class:`ConfigError` for the first key of ``config`` that ``schema`` lacks."""
    valid = key_paths(schema)
    for key in key_paths(config):
        if key not in valid:
            raise unknown_key(key, valid, where)


def lock(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """``config`` locked: values may change, keys may not be added (a typo raises)."""
    config.lock()
    return config


def check(config: ml_collections.ConfigDict) -> ml_collections.ConfigDict:
    """``config`` after checking what ``--config.KEY=VALUE`` cannot fix on its own."""
    preset = config.model.get("preset", config.model_name) if "model" in config else None
    if "model" in config and config.model_name != preset:
        raise ConfigError(
            f"config.model_name={config.model_name!r} but config.model is the {preset!r} "
            "preset: a preset is chosen in the config file, not by --config.model_name"
        )
    return config


# ---------------------------------------------------------------------------------------
# Files and command lines


def load(path: str | os.PathLike[str], arg: str = "") -> ml_collections.ConfigDict:
    """``get_config(arg)`` of the config file at ``path`` (unlocked, for overriding)."""
    path = os.fspath(path)
    spec = importlib.util.spec_from_file_location(f"_config_{abs(hash(path))}", path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"{path}: not a Python config file")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.get_config(arg) if arg else module.get_config()


def check_overrides(config: ml_collections.ConfigDict, argv: Sequence[str], where: str) -> None:
    """Raises :class:`ConfigError` for the first ``--config.KEY[=VALUE]`` of ``argv`` whose
    KEY ``config`` lacks."""
    valid = key_paths(config)
    for a in argv:
        if a.startswith("--config."):
            key = a[len("--config.") :].split("=", 1)[0]
            if key not in valid:
                raise unknown_key(key, valid, f"--config.{key} ({where})")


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
    :func:`replace_deprecated`) are rewritten with a warning; an unknown ``--config.KEY``
    stops the command with a usage error naming the nearest valid key. ``flag_values``:
    where the flags go (default absl's global ``FLAGS``; a fresh ``FlagValues`` lets a test
    call this more than once in one process).
    """
    from absl import flags
    from ml_collections import config_flags

    flag_values = flags.FLAGS if flag_values is None else flag_values

    argv = replace_deprecated(sys.argv[1:], aliases, switches)
    # absl takes --config.KEY=VALUE only after --config=FILE: the file goes first
    files = [a for a in argv if a.startswith("--config=")]
    sys.argv[1:] = files + [a for a in argv if not a.startswith("--config=")]
    # --quick picks the config file's argument, which absl parses before any flag's value is
    # known: read it from the command line itself.
    quick = "--quick" in sys.argv[1:]
    explicit = [a for a in sys.argv[1:] if a == "--config" or a.startswith("--config=")]
    if quick and explicit:
        # absl would take the explicit file and drop --quick without a word
        sys.exit(
            f"error: --quick with {explicit[0]}: give the file's argument instead, e.g. "
            f"--config={os.fspath(path)}:quick or FILE:PRESET,quick"
        )
    file_arg = explicit[-1].partition("=")[2] if explicit and "=" in explicit[-1] else None
    chosen = file_arg or (os.fspath(path) + (":quick" if quick else ""))
    flags.DEFINE_bool(
        "quick", False, f"shorthand for --config={os.fspath(path)}:quick", flag_values=flag_values
    )
    try:
        return config_flags.DEFINE_config_file(
            "config",
            os.fspath(path) + (":quick" if quick else ""),
            "a configs/*.py file, FILE:ARG passes ARG to its get_config; --config.KEY=VALUE "
            "overrides one value",
            flag_values=flag_values,
        )
    except (AttributeError, KeyError) as e:  # an override of a key the file lacks
        file, _, arg = chosen.partition(":")
        try:
            check_overrides(load(file, arg), sys.argv[1:], file)
        except ConfigError as usage:
            sys.exit(f"error: {usage}")
        raise e


def command_config(
    config_flag: Any,
    argv: Sequence[str],
    no_progress: bool,
    required: Sequence[str] = (),
) -> ml_collections.ConfigDict:
    """An experiment command line's config (absl ``main(argv)``), locked: no positional
    arguments, :func:`check`'s errors and a missing ``required`` value (e.g. "data_dir") as
    usage errors, ``--no-progress`` applied. Sets absl's logging to WARNING (its default
    INFO would print every checkpoint)."""
    from absl import app, logging

    if len(argv) > 1:
        raise app.UsageError(f"unexpected arguments {list(argv[1:])}")
    logging.set_verbosity(logging.WARNING)
    config = config_flag.value
    try:
        check(config)
    except ValueError as e:
        raise app.UsageError(str(e)) from None
    for key in required:
        if not str(config[key]):
            raise app.UsageError(f"--config.{key}=DIR is required")
    if no_progress:
        config.progress = False
    return lock(config)
