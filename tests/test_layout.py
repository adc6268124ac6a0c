"""Import directions of the core: the constraint vocabulary imports nothing of the package, the text sources build
on it and not on the envs (which import the text sources)."""

import ast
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
