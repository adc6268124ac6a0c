"""Import directions: the constraint vocabulary imports nothing of the package, the text sources build on it and
not on the envs (which import the text sources), and the core (envs, text, interpreter, policies, algos) never
imports the tooling (cli, zoo, reproduce, plots)."""

import ast
import subprocess
import sys
from pathlib import Path

from sb3_polco.constraints import ENTITIES
from sb3_polco.envs.constants import HAZARDS

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_polco"


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return names


def test_the_text_sources_do_not_import_the_envs():
    for path in (PACKAGE / "text").glob("*.py"):
        assert not [name for name in _imports(path) if name.startswith("sb3_polco.envs")], path.name


def test_the_constraint_vocabulary_imports_nothing_of_the_package():
    assert not [name for name in _imports(PACKAGE / "constraints.py") if name.startswith("sb3_polco")]
    assert tuple(HAZARDS) == ENTITIES  # the envs give the vocabulary's entities their object ids


CORE_PACKAGES = ("envs", "text", "interpreter", "policies", "algos")
CORE_MODULES = ("__init__", "__main__", "constraints", "entry_points", "evaluation", "lazy", "runtime", "utils",
                "version")
TOOLING_PACKAGES = ("cli", "zoo", "reproduce", "plots")


def _imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports, ``from sb3_polco import x`` counted as ``sb3_polco.x``."""
    names = _imports(path)
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module == "sb3_polco":
            names.update(f"sb3_polco.{alias.name}" for alias in node.names)
    return names


def test_the_package_is_core_or_tooling():
    """A new top-level module or package has to be placed on one side."""
    entries = {p.stem for p in PACKAGE.glob("*.py")} | {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert entries == {*CORE_PACKAGES, *CORE_MODULES, *TOOLING_PACKAGES}


def test_the_core_never_imports_the_tooling():
    core_files = [PACKAGE / f"{name}.py" for name in CORE_MODULES if name != "__main__"]
    core_files += [path for name in CORE_PACKAGES for path in (PACKAGE / name).rglob("*.py")]
    tooling = tuple(f"sb3_polco.{name}" for name in TOOLING_PACKAGES)
    offenders = {str(path.relative_to(PACKAGE)): sorted(n for n in _imported_modules(path)
                                                        if n == tooling or n.startswith(tooling))
                 for path in core_files}
    assert {path: names for path, names in offenders.items() if names} == {}


def test_using_the_core_loads_no_tooling():
    """The runtime check beside the static one: a POLCO model built and stepped through the SB3 API."""
    script = (
        "import sys\n"
        "from sb3_polco import PCPO, HazardWorldVecEnv, default_hyperparameters\n"
        "env = HazardWorldVecEnv('budgetary', 2, seed=0)\n"
        "kwargs = {**default_hyperparameters('pcpo', 2, 'budgetary'), 'n_steps': 8, 'batch_size': 16}\n"
        "PCPO('PolcoPolicy', env, policy_kwargs={'ground_truth': True}, **kwargs).learn(16)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[:2] in "
        f"[['sb3_polco', t] for t in {TOOLING_PACKAGES!r}]))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
