"""rl-zoo on sb3_polco (tooling, apart from the library core): ``python -m sb3_polco.zoo train|enjoy|plot ...``.

- :mod:`sb3_polco.zoo.launcher`: registers the algorithms with rl-zoo and runs its entry points;
- :mod:`sb3_polco.zoo.config`: reads and checks the rl-zoo style yaml files (``sb3_polco/zoo_configs/``);
- :mod:`sb3_polco.zoo.tuning`: ``-optimize`` scored by Δ_RC.

The launcher's public names load on first use, so that ``import sb3_polco.zoo.config`` stays light.
"""

from sb3_polco.lazy import lazy_exports

#: public name -> the module that defines it
_EXPORTS = dict.fromkeys(("CONFIG_DIR", "EpisodeCostReport", "cost_aware", "enjoy_with_costs", "main",
                          "prepare_train_args", "register_algos"), "sb3_polco.zoo.launcher")

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

__all__ = sorted(_EXPORTS)
