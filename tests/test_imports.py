"""The plan of the house (docs/design.md section 1), read from the source: the core never imports an
environment, gp_jax.pddl never imports JAX, and module-level imports form no circle."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = (
    "gp_jax.checkpoint",
    "gp_jax.configs",
    "gp_jax.data",
    "gp_jax.experiment",
    "gp_jax.infer",
    "gp_jax.loss",
    "gp_jax.metrics",
    "gp_jax.model",
    "gp_jax.pddl",
    "gp_jax.report",
    "gp_jax.train",
    "gp_jax.workdir",
)


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted((ROOT / "gp_jax").rglob("*.py")):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = path
    return out


MODULES = _modules()


def _imports(path: Path, top_level_only: bool) -> set[str]:
    """The gp_jax modules ``path`` imports (``from pkg import sub`` counts as ``pkg.sub``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    out = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            subs = {f"{node.module}.{a.name}" for a in node.names} & set(MODULES)
            out |= subs if len(subs) == len(node.names) else subs | {node.module}
    return {m for m in out if m.split(".")[0] == "gp_jax" or m.split(".")[0] in ("jax", "flax")}


def _is(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


@pytest.mark.parametrize("module", [m for m in MODULES if any(_is(m, c) for c in CORE)])
def test_the_core_imports_no_environment(module):
    found = _imports(MODULES[module], top_level_only=False)
    assert not [m for m in found if _is(m, "gp_jax.envs") or _is(m, "gp_jax.closed_loop")]
    if _is(module, "gp_jax.pddl"):
        assert not [m for m in found if m.split(".")[0] in ("jax", "flax")], module


def test_module_level_imports_form_no_circle():
    graph = {m: {d for d in _imports(p, True) if d in MODULES} for m, p in MODULES.items()}
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph[m]):
            assert state.get(d) != 1, " -> ".join([*path[path.index(d) :], d])
            if d not in state:
                visit(d, [*path, d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


@pytest.mark.parametrize("module", [m for m in MODULES if _is(m, "gp_jax.pddl")])
def test_no_pddl_module_is_over_700_lines(module):
    # Small modules with one job each: a room that outgrows this is split, not stretched.
    lines = MODULES[module].read_text(encoding="utf-8").count("\n")
    assert lines <= 700, f"{MODULES[module].relative_to(ROOT)} has {lines} lines"


# Names of the 20BN collection (Something-Something v2, its Something-Else boxes): the core
# reads any source through `gp_jax.data.listing`, and only gp_jax.envs.twentybn knows these.
_TWENTYBN_NAMES = re.compile(r"ssv2|something[-_ ]?else|something[-_ ]?something|smthsmth", re.I)
OUTSIDE_ENVS = [m for m in MODULES if not _is(m, "gp_jax.envs")]


@pytest.mark.parametrize("module", OUTSIDE_ENVS)
def test_no_module_outside_the_environments_knows_ssv2(module):
    found = _imports(MODULES[module], top_level_only=False)
    if any(_is(module, c) for c in CORE):
        assert not [m for m in found if _is(m, "gp_jax.envs")], module
    text = MODULES[module].read_text(encoding="utf-8")
    named = sorted({m[0] for m in _TWENTYBN_NAMES.finditer(text)})
    assert not named, f"{MODULES[module].relative_to(ROOT)} names {named}"


def test_the_data_package_has_no_ssv2_module():
    assert not [m for m in MODULES if _is(m, "gp_jax.data") and "ssv2" in m]
    assert "gp_jax.envs.twentybn.ssv2" in MODULES and "gp_jax.envs.twentybn.sample" in MODULES


def test_no_two_modules_import_each_other_even_inside_a_function():
    # An import inside a function hides a circle from the module-level check, not from a
    # reader: two modules that need each other are one module, or share a third.
    graph = {
        m: {d for d in _imports(p, False) if d in MODULES and d != m} for m, p in MODULES.items()
    }
    pairs = sorted(f"{a} <-> {b}" for a in graph for b in graph[a] if a < b and a in graph[b])
    assert not pairs
