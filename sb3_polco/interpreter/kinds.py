"""What differs between the constraint kinds inside the interpreter, in one table: the mask module's convolutions
and Stage 1's defaults. Every other part of the interpreter reads the kind only through
:class:`~sb3_polco.constraints.Kind` (``kind.is_sequential``: the memory of visited types).

The values were chosen on the validation part of the training texts (held-out train texts, never the test split):
relational needs 3x3 convolutions to reach cells within d of a hazard, and leaky ReLU (with ReLU one seed in three
had its first 3x3 layer dead on every input); the sequential memory collapsed to "all allowed" at a learning rate of
1e-2; entity permutations raised held-out cell accuracy from 0.972 to 0.985 (sequential) and from 0.947 to 0.965
(relational), while budgetary was already at 1.000 there, so nothing could be chosen for it (docs/CHANGES.md).
"""

from __future__ import annotations

from dataclasses import dataclass

from sb3_polco.constraints import Kind


@dataclass(frozen=True)
class KindSettings:
    """The interpreter's per-kind defaults.

    :param conv_channels: channels of the mask module's convolutions
    :param kernel_sizes: their kernel sizes
    :param conv_activation: the activation after them, "relu" or "leaky_relu"
    :param epochs: Stage 1's passes over the trajectories
    :param lr: Stage 1's mask learning rate
    :param entity_permutations: whether Stage 1 adds entity-permuted copies of the fitting texts
    :param seen_map: whether the mask module reads the window of the seen-cells memory
        (:mod:`~sb3_polco.interpreter.seen_map`) rather than the view alone
    """

    conv_channels: tuple[int, ...]
    kernel_sizes: tuple[int, ...]
    conv_activation: str
    epochs: int
    lr: float
    entity_permutations: bool
    seen_map: bool = False


_BUDGETARY = KindSettings((32, 32), (1, 1), "relu", epochs=10, lr=1e-2, entity_permutations=False)

#: kind -> its settings (Lavawall reads Budgetary lava texts and gets Budgetary's)
KIND_SETTINGS: dict[Kind, KindSettings] = {
    Kind.BUDGETARY: _BUDGETARY,
    Kind.LAVAWALL: _BUDGETARY,
    Kind.RELATIONAL: KindSettings((32, 32, 32, 32), (1, 3, 3, 3), "leaky_relu", epochs=12, lr=1e-2,
                                  entity_permutations=True, seen_map=True),
    Kind.SEQUENTIAL: KindSettings((32, 32), (1, 1), "relu", epochs=8, lr=3e-3, entity_permutations=True),
}


def kind_settings(kind: Kind | str) -> KindSettings:
    """The interpreter's defaults for ``kind`` (a name is checked)."""
    return KIND_SETTINGS[Kind(kind)]
