"""Where the wall time of the main job goes: ``python -m experiments.gridworld``, profiled.

    python -m benchmarks.main_job [--quick] [--config.KEY=VALUE ...] [--workdir DIR] \\
        [--json PROFILE.json]

Runs the same experiment as ``python -m experiments.gridworld`` (``configs/gridworld.py``,
the same ``--config`` overrides and ``--quick``) in this process, into a fresh temporary
workdir by default (so the data is generated, as on a fresh clone; removed afterwards), with
timers wrapped around the library's stages, and prints where the wall time went:

* start-up (Python and the imports), data generation, loading the splits, the report;
* per model: its labels, the state's initialisation, the compiles (``jax.monitoring``'s
  trace, lowering and XLA compile events, charged to the stage that triggered them), the
  train steps, the waits for the input pipeline, the per-epoch curve evaluations, the
  checkpoints, the final test pass and the decoding of the test states.

Each stage's time is its own, less the stages inside it (a compile inside a train step counts
as compile, not as step). Every step is timed to its end (``jax.block_until_ready``), which
gives up the overlap of one step's dispatch with the previous step's work (compare the CPU
time with a plain run's). The pipeline's JPEG decoding runs in grain's reader threads beside
the steps; their CPU time is printed apart (it overlaps the wall time, and competes with XLA's
threads for the cores).

Nothing of the library changes; the wrappers live here and are removed afterwards. Timings
on a shared machine are noisy: say so when quoting them.
"""

from __future__ import annotations

import time

_T_PROCESS = time.perf_counter()  # before the heavy imports: start-up counts

import collections  # noqa: E402
import contextlib  # noqa: E402
import functools  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
from collections.abc import Callable, Iterable, Iterator  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402
from unittest import mock  # noqa: E402

import jax  # noqa: E402
from absl import app, flags  # noqa: E402

from gp_jax import checkpoint as ckpt_lib  # noqa: E402
from gp_jax import configs, train  # noqa: E402
from gp_jax.data import pipeline  # noqa: E402
from gp_jax.envs.gridworld import dataset, decoded, experiment  # noqa: E402
from gp_jax.train import steps as steps_lib  # noqa: E402

_CONFIG = configs.define_config_flag(Path(__file__).parents[1] / "configs" / "gridworld.py")
_WORKDIR = flags.DEFINE_string(
    "workdir", None, "default: a fresh temporary folder, removed afterwards"
)
_JSON = flags.DEFINE_string("json", None, "also write the profile here (JSON)")

GLOBAL = ""  # the model name of the stages outside every model
COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)
# stage -> its row in the tables, in this order
ROWS = (
    ("startup", "start-up (python, imports)"),
    ("data generation", "data generation"),
    ("data check", "data: metadata, checks"),
    ("load splits", "data: load the splits"),
    ("labels", "labels (LabelledView, shared statics)"),
    ("init", "state init (run)"),
    ("compile: init", "compile: state init"),
    ("compile: train step", "compile: train step"),
    ("train steps", "train steps (steady + first's run)"),
    ("train input wait", "train: waiting for batches"),
    ("fit other", "fit: loop, logs, TensorBoard, setup"),
    ("checkpoint saves", "checkpoint saves"),
    ("compile: curve eval", "compile: eval step (curve)"),
    ("curve eval steps", "curve eval: steps"),
    ("curve eval input wait", "curve eval: waiting for batches"),
    ("curve eval", "curve eval: scoring"),
    ("compile: test pass", "compile: eval step (test pass)"),
    ("test pass steps", "test pass: steps"),
    ("test pass input wait", "test pass: waiting for batches"),
    ("test pass", "test pass: scoring, rows"),
    ("calibration", "calibration (fitted on the val pass)"),
    ("decoding", "decoding (threshold, enumeration, consistent)"),
    ("model other", "model: other (result.json, ...)"),
    ("report", "report (plot, report.md)"),
    ("run other", "run: other (results.json, lock, ...)"),
)

# the rows' groups in the short table
GROUPS = (
    ("start-up", ("startup",)),
    ("data: generation, checks, load", ("data generation", "data check", "load splits")),
    ("compiles (all)", None),  # every "compile: *" stage
    ("train steps", ("train steps",)),
    (
        "waiting for batches (all)",
        ("train input wait", "curve eval input wait", "test pass input wait"),
    ),
    ("per-epoch curve evaluations", ("curve eval steps", "curve eval")),
    ("final test pass", ("test pass steps", "test pass")),
    ("calibration and decoding", ("calibration", "decoding")),
    ("checkpoints, loop, logs, init, labels", ("checkpoint saves", "fit other", "init", "labels")),
    ("report and the rest", ("report", "model other", "run other")),
)


def grouped(p: dict[str, Any]) -> list[tuple[str, float, float]]:
    """``(group, seconds, fraction of the wall)`` of a profile's stages, in :data:`GROUPS`'
    order (a stage no group names goes to the last)."""
    totals: dict[str, float] = collections.defaultdict(float)
    named = {s: g for g, stages in GROUPS if stages for s in stages}
    for row in p["stages"]:
        s = row["stage"]
        g = "compiles (all)" if s.startswith("compile: ") else named.get(s, GROUPS[-1][0])
        totals[g] += row["seconds"]
    wall = p["wall_seconds"]
    return [(g, totals[g], totals[g] / wall) for g, _ in GROUPS]


class Profile:
    """Self times of nested stages, ``(model, stage) -> seconds``, on the main thread.

    A stage's time excludes the stages opened inside it; compile events (from
    ``jax.monitoring``) are charged to ``compile: <stage>`` of the innermost open stage and
    taken out of it alike."""

    def __init__(self) -> None:
        self.seconds: dict[tuple[str, str], float] = collections.defaultdict(float)
        self.model = GLOBAL
        self._stack: list[list[Any]] = []  # [stage, seconds of the stages inside]
        self.compiles: dict[tuple[str, str], list[float]] = collections.defaultdict(list)
        self.step_times: dict[tuple[str, str], list[tuple[float, float]]] = collections.defaultdict(
            list
        )  # (model, kind) -> [(wall, compile seconds inside)]
        self.pipeline_cpu: dict[str, float] = collections.defaultdict(float)
        self.pipeline_calls: dict[str, int] = collections.defaultdict(int)
        self._lock = threading.Lock()
        self._compile_total = 0.0
        self.active = True

    @property
    def stage(self) -> str:
        return self._stack[-1][0] if self._stack else "run other"

    @contextlib.contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        self._stack.append([stage, 0.0])
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            _, inside = self._stack.pop()
            self.seconds[(self.model, stage)] += dt - inside
            if self._stack:
                self._stack[-1][1] += dt

    def on_duration(self, event: str, seconds: float, **kwargs: Any) -> None:
        if not self.active or event not in COMPILE_EVENTS:
            return
        if threading.current_thread() is not threading.main_thread():
            stage = "compile: other threads"  # not inside the main thread's stages
        else:
            parent = self.stage.removesuffix(" steps")
            stage = f"compile: {'train step' if parent == 'train' else parent}"
            if self._stack:
                self._stack[-1][1] += seconds
        self.seconds[(self.model, stage)] += seconds
        fun = str(kwargs.get("fun_name", "?"))
        fun = fun[4:-1] if fun.startswith("jit(") and fun.endswith(")") else fun
        self.compiles[(self.model, fun)].append(seconds)
        self._compile_total += seconds

    def timed_step(self, fn: Callable, kind: str) -> Callable:
        """``fn`` (a jitted step) timed to its end, as stage ``<kind> steps``; ``kind`` "eval"
        takes the enclosing evaluation's name (curve eval, test pass)."""

        @functools.wraps(fn)
        def step(*args: Any, **kwargs: Any) -> Any:
            name = "train" if kind == "train" else self.stage
            c0 = self._compile_total
            t0 = time.perf_counter()
            with self(f"{name} steps"):
                out = jax.block_until_ready(fn(*args, **kwargs))
            self.step_times[(self.model, name)].append(
                (time.perf_counter() - t0, self._compile_total - c0)
            )
            return out

        return step

    def timed_batches(self, batches: Iterable[dict]) -> Iterator[dict]:
        """The consumer's waits for each batch, as stage ``<enclosing> input wait``."""
        it = iter(batches)
        while True:
            name = "train" if self.stage == "fit other" else self.stage
            with self(f"{name} input wait"):
                try:
                    batch = next(it)
                except StopIteration:
                    return
            yield batch

    def host_work(self, fn: Callable, what: str) -> Callable:
        """``fn`` (the pipeline's per-example load or per-batch collate, run in grain's
        reader threads) with its thread CPU time summed per model."""

        @functools.wraps(fn)
        def work(*args: Any, **kwargs: Any) -> Any:
            c0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                with self._lock:
                    self.pipeline_cpu[f"{self.model or 'run'}/{what}"] += time.thread_time() - c0
                    self.pipeline_calls[f"{self.model or 'run'}/{what}"] += 1

        return work


def _staged(prof: Profile, stage: str, fn: Callable) -> Callable:
    @functools.wraps(fn)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        with prof(stage):
            return fn(*args, **kwargs)

    return wrapped


@contextlib.contextmanager
def instrumented(prof: Profile) -> Iterator[None]:
    """The library's stages wrapped with ``prof``'s timers while the block runs."""
    orig_train_model = experiment.train_model
    orig_state_scores = experiment.state_scores
    orig_source = experiment._source
    orig_steps = steps_lib.TrainSetup.steps
    labelled_view = experiment.LabelledView

    def labelled_view_of(*args: Any, **kwargs: Any) -> experiment.LabelledView:
        return labelled_view(*args, **kwargs)

    def train_model(config: Any, mode: str, *args: Any, **kwargs: Any) -> Any:
        prof.model = mode
        try:
            with prof("model other"):
                return orig_train_model(config, mode, *args, **kwargs)
        finally:
            prof.model = GLOBAL

    def state_scores(*args: Any, **kwargs: Any) -> train.Evaluator:
        outputs = kwargs.get("outputs", args[3] if len(args) > 3 else False)
        return _staged(
            prof, "test pass" if outputs else "curve eval", orig_state_scores(*args, **kwargs)
        )

    def source(cfg: Any, examples: Any) -> train.BatchSource:
        inner = orig_source(cfg, examples)
        return lambda epoch: prof.timed_batches(inner(epoch))

    def make_steps(self: steps_lib.TrainSetup) -> train.Steps:
        s = orig_steps(self)
        return train.Steps(
            prof.timed_step(s.train_step, "train"), prof.timed_step(s.eval_step, "eval")
        )

    patches = [
        mock.patch.object(experiment, "train_model", train_model),
        mock.patch.object(experiment, "state_scores", state_scores),
        mock.patch.object(experiment, "_source", source),
        mock.patch.object(
            pipeline._Load, "__call__", prof.host_work(pipeline._Load.__call__, "load")
        ),
        mock.patch.object(
            pipeline._Collate, "__call__", prof.host_work(pipeline._Collate.__call__, "collate")
        ),
        mock.patch.object(steps_lib.TrainSetup, "steps", make_steps),
        mock.patch.object(experiment, "LabelledView", _staged(prof, "labels", labelled_view_of)),
    ]
    # (owner, attribute, stage): the library function timed as that stage
    staged = [
        (steps_lib.TrainSetup, "init_state", "init"),
        (dataset, "build", "data generation"),
        (experiment, "ensure_data", "data check"),
        (experiment, "load_split", "load splits"),
        (train, "fit", "fit other"),
        (ckpt_lib.Checkpointer, "save", "checkpoint saves"),
        (decoded, "calibrate", "calibration"),
        (decoded, "evaluate", "decoding"),
        (decoded, "report_section", "report"),
        (experiment, "plot_curves", "report"),
        (experiment, "format_report", "report"),
    ]
    patches += [
        mock.patch.object(owner, name, _staged(prof, stage, getattr(owner, name)))
        for owner, name, stage in staged
    ]
    jax.monitoring.register_event_duration_secs_listener(prof.on_duration)
    with contextlib.ExitStack() as stack:
        for p in patches:
            stack.enter_context(p)
        try:
            yield
        finally:
            prof.active = False  # jax keeps its listeners; this one goes quiet


def _steps_summary(times: list[tuple[float, float]]) -> dict[str, Any]:
    """n, the compiling calls' wall time, the median of the others and median x n."""
    steady = [wall for wall, comp in times if comp == 0.0]
    compiling = [wall for wall, comp in times if comp > 0.0]
    median = statistics.median(steady) if steady else float("nan")
    return {
        "n": len(times),
        "compiling_calls": len(compiling),
        "compiling_wall": sum(compiling),
        "steady_median": median,
        "steady_p90": statistics.quantiles(steady, n=10)[-1] if len(steady) > 1 else median,
        "median_x_n": median * len(times),
        "sum": sum(wall for wall, _ in times),
    }


def _table(prof: Profile, models: list[str], wall: float) -> list[str]:
    cols = [GLOBAL, *models]
    stages = [s for s, _ in ROWS] + sorted(
        {s for _, s in prof.seconds} - {s for s, _ in ROWS}
    )  # any stage not named above (e.g. compiles in other threads)
    titles = dict(ROWS)
    width = max(len(titles.get(s, s)) for s in stages)
    head = f"{'stage':<{width}} {'total s':>8} {'% wall':>6} " + " ".join(
        f"{m or 'run':>10}" for m in cols
    )
    lines = [head, "-" * len(head)]
    for s in stages:
        per = [prof.seconds.get((m, s), 0.0) for m in cols]
        total = sum(per)
        if total == 0.0:
            continue
        cells = " ".join(f"{v:>10.1f}" if v else f"{'':>10}" for v in per)
        lines.append(f"{titles.get(s, s):<{width}} {total:>8.1f} {total / wall:>6.1%} {cells}")
    per = [sum(v for (m, _), v in prof.seconds.items() if m == c) for c in cols]
    lines.append("-" * len(head))
    cells = " ".join(f"{v:>10.1f}" for v in per)
    lines.append(f"{'sum':<{width}} {sum(per):>8.1f} {sum(per) / wall:>6.1%} {cells}")
    return lines


def profile_run(config: Any, workdir: str) -> dict[str, Any]:
    """Runs the Gridworld experiment under the timers; returns the profile (JSON-ready)."""
    prof = Profile()
    cpu0 = os.times()
    t0 = time.perf_counter()
    prof.seconds[(GLOBAL, "startup")] = t0 - _T_PROCESS
    with instrumented(prof), prof("run other"):
        summary = experiment.GridworldExperiment().run(config, workdir)
    run_wall = time.perf_counter() - t0
    cpu1 = os.times()
    wall = time.perf_counter() - _T_PROCESS
    models = list(summary["models"])
    cpu = (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system)
    return {
        "wall_seconds": wall,
        "run_seconds": run_wall,
        "run_cpu_seconds": cpu,
        "cpu_count": os.cpu_count(),
        "models": models,
        "stages": [
            {"model": m, "stage": s, "seconds": v} for (m, s), v in sorted(prof.seconds.items())
        ],
        "steps": {
            f"{m}/{kind}": _steps_summary(t) for (m, kind), t in sorted(prof.step_times.items())
        },
        "compiles": {
            f"{m}/{fun}": {"n": len(v), "seconds": sum(v)}
            for (m, fun), v in sorted(prof.compiles.items())
        },
        "pipeline_cpu_seconds": dict(prof.pipeline_cpu),
        "pipeline_calls": dict(prof.pipeline_calls),
        "results": {
            m: {
                "test_f1": r["test"]["overall_f1"],
                "decoded_exact_state": r["decoded"]["decoded"]["exact_state"],
                "train_seconds": r["train_seconds"],
                "eval_seconds": r["eval_seconds"],
            }
            for m, r in summary["models"].items()
        },
        "_table": _table(prof, models, wall),
    }


def print_profile(p: dict[str, Any], argv: list[str]) -> None:
    wall = p["wall_seconds"]
    print(f"main job profile: python -m experiments.gridworld {' '.join(argv)}".rstrip())
    print(
        f"wall {wall:.1f} s ({wall / 60:.1f} min), of which the experiment {p['run_seconds']:.1f} s; "
        f"CPU {p['run_cpu_seconds']:.1f} s over it ({p['run_cpu_seconds'] / p['run_seconds']:.2f} "
        f"of {p['cpu_count']} cores busy on average)"
    )
    print()
    for g, sec, frac in grouped(p):
        print(f"  {g:<40} {sec:>8.1f} s {frac:>6.1%}")
    print()
    print(*p["_table"], sep="\n")
    print()
    print("steps (each timed to its end; steady = calls that compiled nothing)")
    print(
        f"{'model/steps':<26} {'n':>5} {'compiling':>9} {'its wall s':>10} {'median ms':>9} "
        f"{'p90 ms':>7} {'median x n s':>12} {'sum s':>7}"
    )
    for key, s in p["steps"].items():
        print(
            f"{key:<26} {s['n']:>5} {s['compiling_calls']:>9} {s['compiling_wall']:>10.1f} "
            f"{s['steady_median'] * 1e3:>9.1f} {s['steady_p90'] * 1e3:>7.1f} "
            f"{s['median_x_n']:>12.1f} {s['sum']:>7.1f}"
        )
    print()
    print("compiles (trace + lowering + XLA events, per function; under 0.1 s lumped)")
    small: dict[str, list[float]] = collections.defaultdict(lambda: [0, 0.0])
    for key, c in p["compiles"].items():
        if c["seconds"] < 0.1:
            model = key.partition("/")[0]
            small[model][0] += c["n"]
            small[model][1] += c["seconds"]
            continue
        print(f"  {key:<40} {c['n']:>4} events {c['seconds']:>7.1f} s")
    for model, (n, sec) in small.items():
        print(f"  {model + '/(the rest)':<40} {n:>4} events {sec:>7.1f} s")
    print()
    print("host pipeline (grain's reader threads, beside the steps): CPU s / calls")
    for key, v in p["pipeline_cpu_seconds"].items():
        print(f"  {key:<26} {v:>7.1f} s  {p['pipeline_calls'].get(key, 0):>7} calls")
    print()
    print(f"{'model':<18} {'test F1':>8} {'decoded exact state':>19}")
    for m, r in p["results"].items():
        print(f"{m:<18} {r['test_f1']:>8.4f} {r['decoded_exact_state']:>19.4f}")


def main(argv: list[str]) -> int:
    config = configs.command_config(_CONFIG, argv, True, experiment.GridworldExperiment.name)
    workdir = _WORKDIR.value
    tmp = None
    if workdir is None:
        tmp = tempfile.mkdtemp(prefix="gp_jax-main-job-")
        workdir = os.path.join(tmp, "run")
    try:
        p = profile_run(config, workdir)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    print_profile(p, sys.argv[1:])
    if _JSON.value:
        with open(_JSON.value, "w", encoding="utf-8") as f:
            json.dump({k: v for k, v in p.items() if not k.startswith("_")}, f, indent=1)
    return 0


if __name__ == "__main__":
    app.run(lambda argv: sys.exit(main(argv)))
