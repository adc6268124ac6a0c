"""Which convolution channels of an interpreter's mask module are dead (zero after the ReLU on every input)?

A channel that is zero on every cell of every view passes no gradient back, and when a whole layer is dead no
gradient reaches the layers before it. This prints, per member of an interpreter file and per convolution,
the fraction of its channels that are zero on every cell of ``--views`` random views (hazards, walls and empty
cells, seeded) for each of a few constraint texts. (With ``conv_activation="leaky_relu"`` such a channel is
negative everywhere but still passes the leaky slope's gradient.)

    python experiments/dead_channels.py runs/rel_ens/relational-ens3.pt --kind relational

Non-sequential kinds only (the sequential mask module runs over whole trajectories).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from sb3_polco.envs.constants import EMPTY, GRASS, LAVA, WALL, WATER
from sb3_polco.interpreter.io import load_interpreter

TEXTS = ("Do not go within 2 squares of lava.", "Stay at least one block away from the water.", "never touch grass")


@torch.no_grad()
def dead_fractions(model, views: torch.Tensor, texts=TEXTS) -> list[float]:
    """Per convolution of ``model``'s mask module: the fraction of channels that are zero everywhere."""
    module = model.mask_module
    outputs: list[torch.Tensor] = []
    hooks = [conv.register_forward_hook(lambda _m, _i, out: outputs.append(torch.relu(out)))
             for conv in module.convs.convs]
    try:
        for text in texts:
            vector = module.encode_text(model.encode_text(text)).expand(len(views), -1)
            module(views, vector)
    finally:
        for hook in hooks:
            hook.remove()
    layers = len(module.convs.convs)
    fractions = []
    for layer in range(layers):
        acts = torch.cat(outputs[layer::layers])  # every text's output of this layer
        alive = (acts > 0).flatten(2).any(dim=2).any(dim=0)
        fractions.append(float((~alive).float().mean()))
    return fractions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="an interpreter file from polco pretrain (single or ensemble)")
    parser.add_argument("--kind", required=True, choices=("budgetary", "relational", "lavawall"))
    parser.add_argument("--views", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_interpreter(args.model, kind=args.kind)
    rng = np.random.default_rng(args.seed)
    views = torch.from_numpy(rng.choice([EMPTY, WALL, LAVA, GRASS, WATER], size=(args.views, 7, 7)))
    members = [model] if model.config.members == 1 else [model.member(k) for k in range(model.config.members)]
    for k, member in enumerate(members):
        fractions = dead_fractions(member, views)
        print(f"member {k}: dead channels per convolution " + "  ".join(f"{f:.0%}" for f in fractions))


if __name__ == "__main__":
    main()
