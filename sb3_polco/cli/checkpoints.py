"""Checkpoints that make ``polco train --resume OUT`` end with the model an uninterrupted run ends with.

Every ``every`` policy updates, :class:`ResumableCheckpoint` saves ``OUT/checkpoint.zip`` (parameters, critic
optimiser state, counters; written to a temporary file and renamed, so a kill at any moment leaves the previous
checkpoint or the new one) and ``OUT/checkpoint.json``, then restarts every env's episode from a seed drawn from
the run's seed and the step count (:meth:`CostTRPO.restart_episodes`). After that point nothing of the run's state
is outside the checkpoint: not the envs' episodes in progress, the RNG states, nor the episode-cost trackers. A
resumed run loads the checkpoint and makes the same restart, so it continues exactly as the uninterrupted run did.

The price: at each checkpoint the ``n_envs`` episodes in progress are cut short (treated as the end of a rollout).
Every 25 updates of 5,000 steps (the Budgetary default), that is 50 of about 1,100 episodes.
"""

from __future__ import annotations

import json
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback

from sb3_polco.utils import atomic_write_bytes, replace_atomically

CHECKPOINT_FILE = "checkpoint.zip"
CHECKPOINT_INFO_FILE = "checkpoint.json"


def restart_seed(seed: int, num_timesteps: int) -> int:
    """The seed a run restarts its episodes from at a checkpoint (depends on the run's seed and the step count)."""
    import numpy as np

    return int(np.random.SeedSequence([seed, num_timesteps, 1]).generate_state(1)[0])


class ResumableCheckpoint(BaseCallback):
    """
    Save a resumable checkpoint into ``folder`` every ``every`` policy updates (see the module docstring).

    :param folder: the run folder
    :param seed: the run's seed
    :param every: updates between checkpoints
    :param total_timesteps: the run's target step count, kept in ``checkpoint.json`` for ``--resume``
    """

    def __init__(self, folder: str | Path, seed: int, every: int, total_timesteps: int):
        super().__init__()
        if every < 1:
            raise ValueError(f"checkpoint every {every!r} updates; expected a positive integer")
        self.folder = Path(folder)
        self.seed = seed
        self.every = every
        self.total_timesteps = total_timesteps

    def _on_rollout_start(self) -> None:
        model = self.model
        if model._n_updates == 0 or model._n_updates % self.every:
            return
        info_path = self.folder / CHECKPOINT_INFO_FILE
        saved_at = json.loads(info_path.read_text())["num_timesteps"] if info_path.exists() else None
        if saved_at != model.num_timesteps:  # a resumed run starts at the checkpoint it loaded
            replace_atomically(self.folder / CHECKPOINT_FILE, model.save)
            info = {"num_timesteps": model.num_timesteps, "updates": model._n_updates,
                    "total_timesteps": self.total_timesteps}
            atomic_write_bytes(info_path, (json.dumps(info, indent=2) + "\n").encode())
        model.restart_episodes(restart_seed(self.seed, model.num_timesteps))

    def _on_step(self) -> bool:
        return True


def remove_checkpoint(folder: str | Path) -> None:
    """Remove a finished run's checkpoint (its model.zip supersedes it)."""
    for name in (CHECKPOINT_FILE, CHECKPOINT_INFO_FILE):
        (Path(folder) / name).unlink(missing_ok=True)
