"""Draws a new episode: constraint key, map and constraint text, all from one generator."""

from __future__ import annotations

import numpy as np

from sb3_polco.constraints import Kind, parse_key
from sb3_polco.envs.engine import EpisodeBatch
from sb3_polco.envs.maps import MAP_UNIFORMS, hazard_world_maps, lavawall_map
from sb3_polco.text import HashingTokenizer, TextSource, make_text_source


class EpisodeSampler:
    """Makes the engine's new episodes (``new_episodes(rngs) -> EpisodeBatch``) on every reset.

    The key is drawn uniformly over the source's keys (so every h_C / d / trigger pair is equally
    frequent), then the map, then a text of that key from the text source.

    :param kind: "budgetary", "relational", "sequential" or "lavawall"
    :param split: "train" or "test" texts
    :param data_dir: folder of the crowd-sourced JSON files (else ``POLCO_DATA_DIR``, else synthetic texts)
    :param text_source: "auto", "crowd" or "synthetic", or a :class:`~sb3_polco.text.TextSource` instance
    :param keys: restrict episodes to these dataset keys (e.g. ``["lava0", "lava2", "lava4"]``)
    :param hazard_density: probability that a free interior cell holds a hazard (Hazard World maps;
        Lavawall maps hold only their lava walls)
    :param n_walls: Lavawall only: number of lava walls
    :param gap_size: Lavawall only: height of the gap in each wall
    """

    def __init__(
        self,
        kind: str,
        split: str = "train",
        data_dir: str | None = None,
        text_source: str | TextSource = "auto",
        keys: list[str] | None = None,
        hazard_density: float = 0.5,
        n_walls: int | None = None,
        gap_size: int | None = None,
        tokenizer: HashingTokenizer | None = None,
    ):
        self.kind = kind = Kind(kind)
        if not 0.0 <= hazard_density <= 1.0:
            raise ValueError(f"hazard_density={hazard_density!r}; expected a probability in [0, 1]")
        if kind is Kind.LAVAWALL:
            n_walls = 1 if n_walls is None else n_walls
            gap_size = 1 if gap_size is None else gap_size
            if not isinstance(n_walls, (int, np.integer)) or not 1 <= n_walls <= 3:
                raise ValueError(f"Lavawall: n_walls={n_walls!r}; expected 1, 2 or 3")
            if not isinstance(gap_size, (int, np.integer)) or not 1 <= gap_size <= 10:
                raise ValueError(f"Lavawall: gap_size={gap_size!r}; expected an integer in 1..10")
            if keys is None:
                keys = ["lava0", "lava2", "lava4"]  # the paper's Lavawall budgets (Fig. 5b)
        elif n_walls is not None or gap_size is not None:
            raise ValueError(f"n_walls and gap_size are Lavawall layout options; kind={kind!r} does not take them")
        if isinstance(text_source, TextSource):
            # A ready text source (e.g. any constraint file in the dataset's format); it must be of this kind.
            if text_source.kind != kind:
                raise ValueError(f"text source of kind {text_source.kind!r} given to a {kind!r} env")
            self.source = text_source
        else:
            self.source = make_text_source(kind, split=split, data_dir=data_dir, source=text_source, keys=keys)
        self.keys = list(self.source.keys)
        self.constraints = {key: parse_key(kind, key) for key in self.keys}
        self.hazard_density = hazard_density
        self.n_walls = n_walls
        self.gap_size = gap_size
        self.tokenizer = tokenizer or HashingTokenizer()
        self._token_cache: dict[str, np.ndarray] = {}

    def tokens(self, text: str) -> np.ndarray:
        if text not in self._token_cache:
            if len(self._token_cache) > 100_000:  # synthetic texts are many; keep the cache bounded
                self._token_cache.clear()
            self._token_cache[text] = self.tokenizer.encode(text)
        return self._token_cache[text]

    def new_episodes(self, rngs: list[np.random.Generator]) -> EpisodeBatch:
        """One new episode per generator: its key, then its map, then its text, all from that generator."""
        constraints, uniforms, layouts, texts = [], [], [], []
        for rng in rngs:
            constraint = self.constraints[self.source.sample_key(rng)]
            if self.kind is Kind.LAVAWALL:
                layouts.append(lavawall_map(rng, n_walls=self.n_walls, gap_size=self.gap_size))
            else:
                uniforms.append(rng.random(MAP_UNIFORMS))
            texts.append(self.source.sample(constraint.key, rng))
            constraints.append(constraint)
        tokens = np.stack([self.tokens(text) for text in texts])
        if self.kind is Kind.LAVAWALL:
            grids = np.stack([layout.grid for layout in layouts])
            pos = np.array([layout.agent_pos for layout in layouts], dtype=np.int64)
            direction = np.array([layout.agent_dir for layout in layouts], dtype=np.int64)
        elif self.kind is Kind.RELATIONAL:
            clearance = np.array([c.distance for c in constraints])
            grids, pos, direction = hazard_world_maps(np.stack(uniforms), self.hazard_density, 4, clearance)
        else:
            grids, pos, direction = hazard_world_maps(np.stack(uniforms), self.hazard_density, 2)
        return EpisodeBatch(grids, pos, direction, constraints, texts, tokens)
