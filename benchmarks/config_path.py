"""Follow an entry point's config through the calls it is passed to, and count the calls that
go back up into a module the config has already left (issue 24's measure of the house).

```
python -m benchmarks.config_path experiments.train --config=configs/dnf_ce.py:quick \
    --config.data_dir=DATA --workdir /tmp/run
python -m benchmarks.config_path experiments.gridworld --quick --workdir /tmp/grid
```

Runs the module as ``python -m MODULE ARGS`` would, with a profile hook. A call *passes the
config* when one of its arguments is a ``ConfigDict`` (the config, one of its groups or a
copy) or an object holding one as an attribute (a ``Records`` whose ``config`` it is).
Only the project's own modules count (``gp_jax``, ``configs``, ``experiments``,
``data_prep``); a call from a library frame is the call of the nearest project frame below.

The config's path is the stack of project frames that hold it. A call **goes back up** when
its function's module is on that stack below the caller's module, with another module in
between: the config went down from that module and now re-enters it from below (a callback,
or a helper of a higher layer called from a lower one). Each call site (caller function ->
callee function) counts once, however often it runs. Printed: every such call site, and
the module sequence of the first visit to each module.
"""

from __future__ import annotations

import os
import runpy
import sys
import threading
from pathlib import Path
from types import FrameType
from typing import Any

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("gp_jax", "configs", "experiments", "data_prep")


def module_of(filename: str) -> str | None:
    """The project module of a code file (``gp_jax.train.loop``), or None outside it."""
    try:
        rel = Path(filename).resolve().relative_to(REPO)
    except ValueError:
        return None
    if rel.parts[0] not in PACKAGES or rel.suffix != ".py":
        return None
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_config(value: Any) -> bool:
    import ml_collections

    return isinstance(value, (ml_collections.ConfigDict, ml_collections.FrozenConfigDict))


def holds_config(frame: FrameType) -> bool:
    """Whether the function of ``frame`` was passed a config (see the module docstring)."""
    code = frame.f_code
    n = code.co_argcount + code.co_kwonlyargcount
    names = list(code.co_varnames[:n])
    flags = code.co_flags
    if flags & 0x04:  # *args
        names.append(code.co_varnames[n])
        n += 1
    if flags & 0x08:  # **kwargs
        names.append(code.co_varnames[n])
    values: list[Any] = []
    for name in names:
        v = frame.f_locals.get(name)
        if isinstance(v, tuple):
            values.extend(v)
        elif isinstance(v, dict) and not _is_config(v):
            values.extend(v.values())
        else:
            values.append(v)
    for v in values:
        if _is_config(v):
            return True
        attrs = getattr(v, "__dict__", None)
        if isinstance(attrs, dict) and any(_is_config(a) for a in attrs.values()):
            return True
    return False


class Tracer:
    """The profile hook: the config-holding stack and the up-calls seen."""

    def __init__(self) -> None:
        self.stack: list[tuple[FrameType, str, str]] = []  # (frame, module, function)
        self.up_calls: dict[tuple[str, str], list[str]] = {}
        self.first_visits: list[str] = []
        self.re_entries: dict[tuple[str, str], None] = {}
        self.sites: set[tuple[str, str]] = set()

    def __call__(self, frame: FrameType, event: str, arg: Any) -> None:
        if event == "return":
            if self.stack and self.stack[-1][0] is frame:
                self.stack.pop()
            return
        if event != "call":
            return
        module = module_of(frame.f_code.co_filename)
        if module is None or not holds_config(frame):
            return
        function = f"{module}.{frame.f_code.co_qualname}"
        if self.stack:
            caller_module, caller = self.stack[-1][1], self.stack[-1][2]
            site = (caller, function)
            # judged where the call first runs: a loop over epochs or models repeats it
            if site not in self.sites and module != caller_module and module in self.first_visits:
                self.re_entries[site] = None
            self.sites.add(site)
            path = [m for _, m, _ in self.stack]
            if module != caller_module and module in path[:-1]:
                # above the caller, with another module in between
                below = path[len(path) - 1 - path[::-1].index(module) :]
                if any(m != module for m in below):
                    self.up_calls.setdefault((caller, function), path)
        if module not in self.first_visits:
            self.first_visits.append(module)
        self.stack.append((frame, module, function))


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    module, args = argv[0], argv[1:]
    tracer = Tracer()
    sys.argv = [module, *args]
    sys.path.insert(0, str(REPO))
    os.chdir(REPO)
    threading.setprofile(lambda *a: None)  # worker threads are not followed
    sys.setprofile(tracer)
    status: Any = 0
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except SystemExit as e:
        status = e.code
    finally:
        sys.setprofile(None)
    print(f"\nconfig path of {module} (first visits): {' -> '.join(tracer.first_visits)}")
    print(f"calls back up into a module the config had left: {len(tracer.up_calls)}")
    for (caller, callee), path in tracer.up_calls.items():
        print(f"  {caller} -> {callee}\n      path: {' > '.join(path)}")
    print(f"calls into a module visited before, from another one: {len(tracer.re_entries)}")
    for caller, callee in tracer.re_entries:
        print(f"  {caller} -> {callee}")
    return 0 if status in (0, None) else int(status) if isinstance(status, int) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
