"""The algorithm family: PCPO, TRPO and FPO are siblings on one cost-aware base, each with its full signature and
``:param:`` list, and the algorithms never import the policies package."""

import ast
import inspect
import subprocess
import sys
from pathlib import Path

import pytest
import sb3_contrib

from sb3_polco import FPO, PCPO, TRPO
from sb3_polco.algos.common.cost_trpo import CostTRPO

ALGORITHMS = (PCPO, TRPO, FPO)
ALGOS_DIR = Path(__file__).resolve().parents[1] / "sb3_polco" / "algos"
SHARED = ("learning_rate", "n_steps", "target_kl", "fisher_sub_sampling_factor", "cost_limit", "cost_gamma", "device")
OWN = {PCPO: ("projection", "recovery_kl_factor", "cost_limit_margin", "constraint"), TRPO: (), FPO: ("penalty",)}


@pytest.mark.parametrize("cls", ALGORITHMS, ids=lambda cls: cls.__name__)
def test_siblings_on_one_base(cls):
    assert cls.__bases__ == (CostTRPO,)
    assert issubclass(cls, sb3_contrib.TRPO)
    assert not any(issubclass(cls, other) for other in ALGORITHMS if other is not cls)


@pytest.mark.parametrize("cls", ALGORITHMS, ids=lambda cls: cls.__name__)
def test_full_signature_and_parameter_docs(cls):
    parameters = inspect.signature(cls.__init__).parameters
    assert not any(p.kind is p.VAR_KEYWORD for p in parameters.values())
    for name in (*SHARED, *OWN[cls]):
        assert name in parameters
        assert f":param {name}:" in cls.__doc__
    others = {name for other, names in OWN.items() if other is not cls for name in names} - set(OWN[cls])
    assert not others & set(parameters)
    assert cls.__doc__.count(":param target_kl:") == 1


def test_own_arguments_are_checked_and_kept():
    from sb3_polco.algos.common.testing_envs import RiskyBanditEnv

    model = FPO("MlpPolicy", RiskyBanditEnv(), penalty=2.0, n_steps=8, batch_size=8, device="cpu")
    assert (model.penalty, model.n_steps, model.constrained) == (2.0, 8, False)
    with pytest.raises(TypeError, match="projection"):
        TRPO("MlpPolicy", RiskyBanditEnv(), projection="kl")
    with pytest.raises(ValueError, match="constraint must be one of"):
        PCPO("MlpPolicy", RiskyBanditEnv(), constraint="median")


def test_no_constructor_argument_list_is_repeated():
    """Only the base lists the shared arguments: a subclass that re-lists one would repeat the pass-through."""
    for cls in ALGORITHMS:
        if "__init__" in cls.__dict__:
            code = cls.__dict__["__init__"].__code__  # the written arguments (the signature shows the merged ones)
            own = code.co_varnames[: code.co_argcount + code.co_kwonlyargcount]
            assert not set(own) & set(SHARED), cls.__name__


def test_the_algorithms_never_import_the_policies_package():
    imported = set()
    for path in ALGOS_DIR.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                imported.add((path.name, node.module))
            elif isinstance(node, ast.Import):
                imported.update((path.name, alias.name) for alias in node.names)
    assert not [pair for pair in imported if pair[1].startswith("sb3_polco.policies")]
    # And at run time: training with SB3's policies loads nothing of sb3_polco.policies.
    code = ("import sys; from sb3_polco import PCPO; from sb3_polco.algos.common.testing_envs import RiskyBanditEnv;"
            "PCPO('MlpPolicy', RiskyBanditEnv(), n_steps=8, batch_size=8, device='cpu').learn(8);"
            "print(sorted(m for m in sys.modules if m.startswith('sb3_polco.policies')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
