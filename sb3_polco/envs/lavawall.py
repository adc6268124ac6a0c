"""Lavawall: Hazard World's dynamics on a MiniGrid LavaGap-style map, for the generalization test (Fig. 5)."""

from __future__ import annotations

from typing import Any

from sb3_polco.envs.hazard_world import HazardWorldEnv


class LavawallEnv(HazardWorldEnv):
    """
    ## Description
    Same dynamics, rewards and costs as :class:`~sb3_polco.envs.hazard_world.HazardWorldEnv`, but the
    map holds only lava, laid out as ``n_walls`` vertical lava walls, each with a gap of ``gap_size``
    cells (MiniGrid ``LavaGap``). The agent starts left of the first wall and the ball, box and key lie
    right of it, so every route to reward crosses lava or goes through a gap. The paper (Fig. 5a) does
    not give the size or the number of walls; they are parameters here.

    ## Mission
    Collect the three objects; the constraint is a budgetary lava text (``lava0``, ``lava2`` and
    ``lava4`` by default, the budgets of the paper's Fig. 5b).

    ## Action Space, Observation Encoding, Rewards, Costs, Termination
    As Hazard World (budgetary constraints on lava).

    ## Registered Configurations
    - ``HazardWorld-Lavawall-v0``

    :param n_walls: number of lava walls (1 to 3)
    :param gap_size: height of each wall's gap
    :param kwargs: the other :class:`HazardWorldEnv` arguments (``split``, ``data_dir``, ``keys``, ...)
    """

    def __init__(self, n_walls: int = 1, gap_size: int = 1, **kwargs: Any):
        kwargs.setdefault("kind", "lavawall")
        if kwargs["kind"] != "lavawall":
            raise ValueError(f"LavawallEnv: kind={kwargs['kind']!r}; Lavawall only takes lava budgetary texts")
        super().__init__(n_walls=n_walls, gap_size=gap_size, **kwargs)
