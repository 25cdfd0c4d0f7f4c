"""The package's shape: no import cycle among its modules (counting `TYPE_CHECKING` and function-level imports), no
module over ~300 lines, the documented API imports, and every registered algorithm is one folder of the same parts."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "mnse_jax"
MAX_LINES = 300


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imported_modules(module: str, node: ast.Import | ast.ImportFrom) -> set[str]:
    """The package's modules that `node` (in `module`) imports: `from a import b` is `a.b` if that is a module."""
    if isinstance(node, ast.Import):
        names = {alias.name for alias in node.names}
    else:
        package = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
        base = node.module or ""
        if node.level:
            package = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
            base = f"{package}.{base}" if base else package
        names = {f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base for alias in node.names}
    return {name for name in names if name in MODULES}


def import_graph(*, function_level: bool) -> dict[str, set[str]]:
    """Module -> the package's modules it imports at module level (and inside functions, if `function_level`).

    Imports under `if TYPE_CHECKING:` count too (a type checker follows them); a package's `__init__` that a
    submodule's import runs first is not an edge (it is the parent, not an import of the code).
    """
    graph: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        edges: set[str] = set()

        def visit(nodes: list[ast.stmt], top: bool, module: str = module, edges: set[str] = edges) -> None:
            for node in nodes:
                if isinstance(node, ast.Import | ast.ImportFrom) and (top or function_level):
                    edges |= imported_modules(module, node)
                inner_top = top and not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
                for field in ("body", "orelse", "finalbody", "handlers"):
                    visit(getattr(node, field, []), inner_top)

        visit(ast.parse(path.read_text()).body, True)
        graph[module] = edges - {module}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while (w := stack.pop()) != v:
                component.append(w)
            if component:
                found.append(sorted([v, *component]))

    for v in graph:
        if v not in index:
            connect(v)
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_sees_the_package_imports():
    graph = import_graph(function_level=False)
    assert "mnse_jax.training.base" in graph["mnse_jax.training.off_policy"]
    assert "mnse_jax.core.normalization" in graph["mnse_jax.training.base"]  # `from mnse_jax.core import normalization`
    assert "mnse_jax.runner.loop" not in graph["mnse_jax.train"]  # imported inside main() only
    assert "mnse_jax.runner.loop" in import_graph(function_level=True)["mnse_jax.train"]


@pytest.mark.parametrize("function_level", [False, True], ids=["module-level", "with-function-level"])
def test_no_import_cycle_in_the_package(function_level):
    """Module-level imports form no cycle; neither do they with the imports inside functions (none hides one)."""
    assert cycles(import_graph(function_level=function_level)) == []


def test_no_module_over_300_lines():
    lengths = {str(p.relative_to(PACKAGE)): len(p.read_text().splitlines()) for p in MODULES.values()}
    long = {name: n for name, n in lengths.items() if n > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_documented_public_api_imports():
    from mnse_jax import RunResult, TrainConfig, Trainer, TrainState, make_env, make_trainer, run
    from mnse_jax.runner.loop import run as runner_run
    from mnse_jax.training import make_trainer as training_make_trainer

    assert callable(make_trainer) and callable(run) and callable(make_env)
    assert runner_run is run and training_make_trainer is make_trainer
    assert TrainConfig().algo and Trainer and TrainState and RunResult
    import mnse_jax

    for name in ("forward", "inverse", "log_det_jacobian"):
        assert callable(getattr(mnse_jax.action_map, name)), name
    assert mnse_jax.action_map is mnse_jax.agents.mnse.action_map
    for name in ("make", "saturation", "deadzone"):
        assert callable(getattr(mnse_jax.envs, name)), name
    assert mnse_jax.toy.__name__ == "mnse_jax.analysis.toy" and mnse_jax.make_env is mnse_jax.envs.make
    for name in mnse_jax.__all__:
        assert getattr(mnse_jax, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        mnse_jax.nope  # noqa: B018


def test_every_module_imports():
    for module in MODULES:
        importlib.import_module(module)


def test_every_registered_algorithm_is_one_folder_with_its_parts():
    """`agents/<name>/` holds `agent.py` with `make_agent`, and a `config.py` for each section the algorithm owns;
    the registry needs nothing else (docs: "adding an algorithm")."""
    import dataclasses

    from mnse_jax.agents.registry import ALGORITHMS, SECTIONS
    from mnse_jax.config import TrainConfig

    folders = {p.parent.name for p in (PACKAGE / "agents").glob("*/agent.py")}
    assert folders == set(ALGORITHMS), "an agents/ folder without a registry line, or the reverse"
    for name, algorithm in ALGORITHMS.items():
        assert callable(algorithm.make_agent), name
        assert algorithm.module.__name__ == f"mnse_jax.agents.{name}.agent"
        if name in SECTIONS:  # the section the algorithm owns lives in its folder
            assert SECTIONS[name].__module__ == f"mnse_jax.agents.{name}.config", name
    fields = [f.name for f in dataclasses.fields(TrainConfig)]
    assert fields[-len(SECTIONS) :] == list(SECTIONS)  # one TrainConfig field per section, none declared by hand
    assert ALGORITHMS["mnse"].step_metrics is not None and ALGORITHMS["sac"].step_metrics is None


def test_the_graph_counts_type_checking_imports():
    """A cycle through an `if TYPE_CHECKING:` import is a cycle: the graph has the edge of such an import."""
    assert (
        "if TYPE_CHECKING:\n    from mnse_jax.training.base import Trainer"
        in MODULES["mnse_jax.runner.memory"].read_text()
    )
    assert "mnse_jax.training.base" in import_graph(function_level=False)["mnse_jax.runner.memory"]


def test_importing_the_package_starts_no_jax_backend():
    """Every module imports without computing with jax: `jax.distributed.initialize` (distributed=auto) must run
    before any backend starts, and `run` calls it after the imports."""
    import subprocess
    import sys

    code = (
        "import importlib, sys\n"
        f"for m in {sorted(MODULES)!r}: importlib.import_module(m)\n"
        "import jax._src.xla_bridge as xb\n"
        "sys.exit(0 if not xb._backends else 1)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=PACKAGE.parent)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_a_configuration_is_built_without_physics_or_agent_code():
    """Reading and validating a configuration (every env, actuator and algorithm) imports neither Brax nor MuJoCo
    nor any MNSE module but its section: `--help`, a config error and `play`'s argument checks stay fast."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from mnse_jax.config import TrainConfig\n"
        "TrainConfig(); TrainConfig.from_preset('smoke', env='ant', algo='mnse', actuator='deadzone', eap=0.4)\n"
        "TrainConfig.from_preset('smoke', env='pointmass', algo='ppo', eaps=(0.4, 1.0))\n"
        "heavy = [m for m in sys.modules if m.split('.')[0] in ('brax', 'mujoco')\n"
        "         or (m.startswith('mnse_jax.agents.mnse.') and m != 'mnse_jax.agents.mnse.config')]\n"
        "print(heavy)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=PACKAGE.parent)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "[]", proc.stdout


def test_every_actuator_kind_has_all_its_parts():
    """Each entry of the actuator table has every part, each callable (a kind missing one is a TypeError where it is
    defined: tests/test_actuators.py), and the configuration offers exactly the table's kinds."""
    import dataclasses

    from mnse_jax.config.validate import choices
    from mnse_jax.envs.actuators import KINDS, ActuatorKind

    parts = [f.name for f in dataclasses.fields(ActuatorKind)]
    assert len(parts) >= 5 and set(KINDS) >= {"none", "saturation", "deadzone"}
    for name, kind in KINDS.items():
        assert all(callable(getattr(kind, part)) for part in parts), name
    assert choices()["actuator"] == ("default", *KINDS)


# The folders from the bottom up: a module may import its own folder and the folders below it. "top" is the
# package's own modules (`mnse_jax/__init__.py`, the `train` and `play` commands).
LAYERS = ("core", "host", "envs", "config", "agents", "training", "policy", "runner", "analysis", "top")
# (importer, imported): the upward imports there are, each with its reason; an importer without a dot is a folder.
UPWARD = {
    ("config", "mnse_jax.agents.registry"): "TrainConfig has one field per registered section: the "
    "algorithm registry (sections only, no agent code) is the configuration's list of algorithms",
    ("mnse_jax.runner.host_io", "mnse_jax.analysis.plotting"): "a finished run draws its learning curve (a late "
    "import: matplotlib is optional)",
    ("mnse_jax.runner.loop", "mnse_jax.analysis.map_plot"): "a finished MNSE run draws its action map (a late "
    "import: matplotlib is optional)",
}


def folder(module: str) -> str:
    """The layer of `module`: its folder under mnse_jax/, or "top" for the package's own modules."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and (PACKAGE / parts[1]).is_dir() else "top"


def upward_imports(graph: dict[str, set[str]]) -> set[tuple[str, str]]:
    """Every import (importer, imported) of `graph` into a folder above the importer's (`LAYERS`)."""
    return {(a, b) for a, bs in graph.items() for b in bs if LAYERS.index(folder(b)) > LAYERS.index(folder(a))}


def excused(edge: tuple[str, str]) -> tuple[str, str] | None:
    """The entry of UPWARD that allows `edge` (its importer a module, or a folder for all of its modules), or None."""
    importer, imported = edge
    return next((k for k in UPWARD if k[0] in (importer, folder(importer)) and k[1] == imported), None)


def test_every_folder_has_a_layer():
    folders = {folder(m) for m in MODULES}
    assert folders == set(LAYERS), folders ^ set(LAYERS)


def test_the_layer_check_sees_an_upward_import():
    graph = {"mnse_jax.core.types": {"mnse_jax.training.base"}, "mnse_jax.training.base": {"mnse_jax.core.types"}}
    assert upward_imports(graph) == {("mnse_jax.core.types", "mnse_jax.training.base")}
    assert excused(("mnse_jax.config.cli", "mnse_jax.agents.registry")) is not None
    assert excused(("mnse_jax.config.cli", "mnse_jax.agents.mnse.config")) is None


def test_no_module_imports_a_folder_above_its_own():
    """Counting function-level and `TYPE_CHECKING` imports: every import goes to the importer's folder or one below,
    except the few in UPWARD (each of which is still there: a fixed one leaves the list)."""
    edges = upward_imports(import_graph(function_level=True))
    assert sorted(e for e in edges if excused(e) is None) == []
    assert {excused(e) for e in edges} == set(UPWARD)


def test_training_imports_nothing_from_runner():
    """The compiled programs (`training/`) know nothing of the host side of a run (`runner/`)."""
    graph = import_graph(function_level=True)
    found = sorted((a, b) for a, bs in graph.items() for b in bs if folder(a) == "training" and folder(b) == "runner")
    assert found == []


def test_config_names_no_agent_module_but_the_registry():
    """The configuration reaches the algorithms only through their registry: no config/ module imports an agent's
    module (its agent, losses or section) by name."""
    graph = import_graph(function_level=True)
    found = sorted(
        (a, b)
        for a, bs in graph.items()
        for b in bs
        if folder(a) == "config" and folder(b) == "agents" and b != "mnse_jax.agents.registry"
    )
    assert found == []
