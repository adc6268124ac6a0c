"""Read-only views of one engine slot, with MiniGrid's inspection names.

The single env *is* such a view of its one-slot engine; ``HazardWorldVecEnv`` hands out one per env
(``get_attr``, the oracle), so the names below mean the same everywhere.
"""

from __future__ import annotations

import numpy as np

from sb3_polco.constraints import Constraint


class EpisodeInspection:
    """Mixin: the current episode of slot ``self.slot`` of ``self.engine``."""

    engine = None  # a HazardEngine, set by the concrete class
    slot: int = 0

    #: names a VecEnv's ``get_attr`` serves per env
    INSPECTION_ATTRIBUTES = ("agent_pos", "agent_dir", "object_map", "constraint", "constraint_active",
                             "forbidden_map", "mission", "step_count", "violations", "max_steps")

    @property
    def agent_pos(self) -> tuple[int, int]:
        """(x, y) of the agent on the 13x13 grid."""
        x, y = self.engine.agent_pos[self.slot]
        return int(x), int(y)

    @property
    def agent_dir(self) -> int:
        """0 right, 1 down, 2 left, 3 up (MiniGrid)."""
        return int(self.engine.agent_dir[self.slot])

    @property
    def object_map(self) -> np.ndarray:
        """The current (13, 13) map of object ids, indexed ``[x, y]`` (a copy)."""
        return self.engine.object_map(self.slot)

    @property
    def constraint(self) -> Constraint:
        """The ground truth of this episode's text (kind, entity, budget, distance, trigger, mode)."""
        return self.engine.constraints[self.slot]

    @property
    def constraint_active(self) -> bool:
        """Whether the (sequential) constraint is in force now; always True for the other kinds."""
        return bool(self.engine.active[self.slot])

    @property
    def forbidden_map(self) -> np.ndarray:
        """(13, 13) bool: the cells that would cost right now."""
        return self.engine.forbidden_map(self.slot)

    @property
    def mission(self) -> str:
        """The constraint text of this episode."""
        return self.engine.missions[self.slot]

    @property
    def step_count(self) -> int:
        return int(self.engine.steps[self.slot])

    @property
    def violations(self) -> float:
        """The episode's cost so far."""
        return float(self.engine.violations[self.slot])

    @property
    def max_steps(self) -> int:
        return int(self.engine.max_steps)


class SlotView(EpisodeInspection):
    """The episode of env ``slot`` of a batched engine.

    :param engine: the ``HazardEngine``
    :param slot: the env index
    """

    def __init__(self, engine, slot: int):
        self.engine = engine
        self.slot = slot
