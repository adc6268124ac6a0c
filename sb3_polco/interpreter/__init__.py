"""POLCO's constraint interpreter (Yang et al., 2021, §4.1, §4.2 Stage 1, appendix A.2).

- :class:`ConstraintInterpreter`: M̂_C (mask module, with memory for sequential constraints) and ĥ_C
  (threshold module) from the env's observation; :meth:`ConstraintInterpreter.step` runs it per env
  step with an :class:`InterpreterState` (own-cell memory, Ĉ_tot, LSTM state).
- :func:`save_interpreter` / :func:`load_interpreter`: one ``torch.load(weights_only=True)`` file.
- :func:`pretrain`: Stage 1 on random-policy rollouts; :func:`evaluate_interpreter`: Fig. 4a metrics.
- :class:`RuleBasedInterpreter`: the naive-Bayes baseline.
"""

from sb3_polco.interpreter.cost_estimate import RunningCostEstimate, budget_mask, step_cost, update_cost_total
from sb3_polco.interpreter.evaluation import evaluate_interpreter
from sb3_polco.interpreter.io import InterpreterFileError, load_interpreter, save_interpreter
from sb3_polco.interpreter.metrics import roc_auc
from sb3_polco.interpreter.model import ConstraintInterpreter, InterpreterConfig, InterpreterState, default_config
from sb3_polco.interpreter.own_cell import OwnCellTracker, update_own_cell, with_own_cell
from sb3_polco.interpreter.pretrain import PretrainSettings, pretrain
from sb3_polco.interpreter.rule_based import RuleBasedInterpreter
from sb3_polco.interpreter.text_source import DictTextSource

__all__ = [
    "ConstraintInterpreter",
    "DictTextSource",
    "InterpreterConfig",
    "InterpreterFileError",
    "InterpreterState",
    "OwnCellTracker",
    "PretrainSettings",
    "RuleBasedInterpreter",
    "RunningCostEstimate",
    "budget_mask",
    "default_config",
    "evaluate_interpreter",
    "load_interpreter",
    "pretrain",
    "roc_auc",
    "save_interpreter",
    "step_cost",
    "update_cost_total",
    "update_own_cell",
    "with_own_cell",
]
