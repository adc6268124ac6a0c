"""Pictures of runs and episodes: learning curves (paper Fig. 11), interpreter masks along a trajectory (Fig. 4b)
and episode videos with the mask over the agent's view.

matplotlib (the ``plots`` extra, ``pip install sb3_polco[plots]``) is imported only when a picture is drawn; the
command line is :mod:`sb3_polco.plots.commands` (``polco plot curves|masks``, ``polco render``).
"""

from sb3_polco.plots._deps import INSTALL_HINT, PlotDependencyError
from sb3_polco.plots.curves import DEFAULT_METRICS, plot_curves, read_scalars
from sb3_polco.plots.episode_video import overlay_mask, render_episodes
from sb3_polco.plots.episodes import EpisodeRecord, StepRecord, make_actor, make_env, record_episode
from sb3_polco.plots.masks import plot_masks, render_view

__all__ = [
    "DEFAULT_METRICS",
    "INSTALL_HINT",
    "EpisodeRecord",
    "PlotDependencyError",
    "StepRecord",
    "make_actor",
    "make_env",
    "overlay_mask",
    "plot_curves",
    "plot_masks",
    "read_scalars",
    "record_episode",
    "render_episodes",
    "render_view",
]
