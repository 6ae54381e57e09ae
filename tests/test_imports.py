"""Imports flow one way: the env registers without torch, no module circle (not even one hidden in a function),
the core never imports the tuning package, and DRQN finds its default policy as any plugin."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gh_harvest", "tuning", "policies")


def modules() -> dict[str, Path]:
    """Every module of the project's packages by dotted name (a package by its ``__init__``)."""
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def imports_of(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The project modules ``name`` imports anywhere in it: at the top, in functions, under ``TYPE_CHECKING``."""
    edges = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            edges |= {alias.name for alias in node.names if alias.name in known}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(
                    [*package.split(".")[: len(package.split(".")) - node.level + 1], *filter(None, [base])]
                )
            for alias in node.names:
                target = f"{base}.{alias.name}"
                edges.add(target if target in known else base)
    return {edge for edge in edges if edge in known and edge != name}


def import_graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imports_of(name, path, known) for name, path in known.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in graph[node]:
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_import_graph_is_read_from_function_level_and_type_checking_imports_too():
    graph = import_graph()
    assert "gh_harvest.drqn" in graph["gh_harvest.algorithms"]  # a package, from ``from gh_harvest.drqn import DRQN``
    assert "gh_harvest.world" in graph["gh_harvest.render"]  # under TYPE_CHECKING
    assert "gh_harvest.training" in graph["gh_harvest.cli"]  # inside the train command
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_module_imports_itself_back_through_others():
    assert circles(import_graph()) == []


def test_the_core_package_never_imports_the_tuning_package():
    graph = import_graph()
    leaks = {name: sorted(edges) for name, edges in graph.items() if name.startswith("gh_harvest") and
             any(edge.startswith("tuning") for edge in edges)}  # fmt: skip
    assert leaks == {}


def test_drqn_finds_its_default_policy_as_any_plugin():
    from gh_harvest.drqn import DRQN
    from gh_harvest.drqn.policy_registry import policy_entry_points
    from gh_harvest.vec_env import HarvestVecEnv

    graph = import_graph()
    assert [
        edge for name in graph if name.startswith("gh_harvest") for edge in graph[name] if edge.startswith("policies")
    ] == []
    assert DRQN.policy_aliases == {}
    declared = {entry_point.name: entry_point.value for entry_point in policy_entry_points()}
    assert declared["LstmQPolicy"] == "policies.lstm_q:LstmQPolicy"
    model = DRQN("LstmQPolicy", HarvestVecEnv(2, seed=0), learning_starts=0)
    assert f"{type(model.policy).__module__}.{type(model.policy).__name__}" == "policies.lstm_q.LstmQPolicy"


@pytest.mark.parametrize("module", ["gh_harvest", "gh_harvest.world", "gh_harvest.cli", "gh_harvest.deploy"])
def test_importing_the_env_the_command_line_or_the_controller_loads_neither_torch_nor_sb3(module):
    heavy = ("torch", "stable_baselines3", "sb3_contrib", "optuna")
    code = f"import sys, {module}; print(sorted(m for m in {heavy!r} if m in sys.modules))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert loaded == "[]"


def test_import_gh_harvest_registers_the_envs():
    code = "import gymnasium as gym, gh_harvest; print(gym.spec('GreenhouseHarvest-Rows-v0').entry_point)"
    found = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert found == "gh_harvest.env:HarvestEnv"


def run_bench_import(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_import.py"), *args], capture_output=True, text=True
    )


def test_the_import_benchmark_names_its_command_and_commit_and_finds_no_torch_in_the_env(tmp_path):
    done = run_bench_import("--repeats", "1")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("# command: python") and "commit: " in lines[0] and lines[1].startswith("# machine: ")
    rows = {line[:26].strip(): line[26:].split() for line in lines[3:]}
    assert rows.keys() == {"python (no import)", "import gymnasium", "import gh_harvest", "import gh_harvest.world",
                           "gh-harvest --help"}  # fmt: skip
    assert all(cells[-1] == "no" for cells in rows.values())  # torch loaded: no


@pytest.mark.parametrize(
    ("args", "phrase"),
    [(["--repeats", "0"], "must be 1 or more"), (["--baseline", "no-such-commit"], "is no commit of this repository")],
)
def test_the_import_benchmark_refuses_bad_options_in_one_line(args, phrase):
    done = run_bench_import(*args)
    assert done.returncode == 2 and phrase in done.stderr and len(done.stderr.strip().splitlines()) <= 2
