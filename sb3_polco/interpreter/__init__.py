"""POLCO's constraint interpreter (Yang et al., 2021, §4.1, §4.2 Stage 1, appendix A.2).

- :class:`ConstraintInterpreter`: M̂_C (mask module, with memory for sequential constraints) and ĥ_C
  (threshold module) from the env's observation; :meth:`ConstraintInterpreter.step` runs it per env
  step with an :class:`InterpreterState` (own-cell memory, Ĉ_tot, LSTM state).
- :func:`save_interpreter` / :func:`load_interpreter`: one ``torch.load(weights_only=True)`` file.
- :func:`pretrain`: Stage 1 on random-policy rollouts; :func:`evaluate_interpreter`: Fig. 4a metrics.
- :class:`RuleBasedInterpreter`: the naive-Bayes baseline.

The names are imported on first use (they need torch; the command-line registration does not).
"""

from sb3_polco.lazy import lazy_exports

_EXPORTS = {
    "budget_mask": "sb3_polco.interpreter.cost_estimate",
    "step_cost": "sb3_polco.interpreter.cost_estimate",
    "update_cost_total": "sb3_polco.interpreter.cost_estimate",
    "evaluate_interpreter": "sb3_polco.interpreter.evaluation",
    "InterpreterFileError": "sb3_polco.interpreter.io",
    "load_interpreter": "sb3_polco.interpreter.io",
    "save_interpreter": "sb3_polco.interpreter.io",
    "roc_auc": "sb3_polco.interpreter.metrics",
    "ConstraintInterpreter": "sb3_polco.interpreter.model",
    "InterpreterConfig": "sb3_polco.interpreter.model",
    "InterpreterState": "sb3_polco.interpreter.model",
    "default_config": "sb3_polco.interpreter.model",
    "update_own_cell": "sb3_polco.interpreter.own_cell",
    "with_own_cell": "sb3_polco.interpreter.own_cell",
    "PretrainSettings": "sb3_polco.interpreter.stage1",
    "pretrain": "sb3_polco.interpreter.stage1",
    "RuleBasedInterpreter": "sb3_polco.interpreter.rule_based",
    "DictTextSource": "sb3_polco.interpreter.text_source",
}


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)


__all__ = sorted(_EXPORTS)
