"""The project's own paraphrase generator for constraint texts (no data folder needed).

The templates below were written for this project; none is taken from the crowd-sourced data.
Each kind has two groups of templates (e.g. budgetary: "count" templates that state a budget, and
"never" templates only used for budget 0). Within each group every third template (index 2, 5,
8, ...) belongs to the test split and the others to the train split, so a model trained on
``split="train"`` texts meets unseen sentence structures on ``split="test"``. Verbs, entity
phrases and number forms are shared between the splits; the sentence structure is what is held
out.

Numbers follow the dataset's convention: the number in a text is the key's number (``lava3``:
"at most 3 times" for budgetary, "stay 3 squares away" for relational).
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable

import numpy as np

from sb3_polco.constraints import Constraint, Kind, parse_key
from sb3_polco.text.base import TextSource

# --- vocabulary of the templates ------------------------------------------------------------
#: entity -> (phrase, plural?) alternatives
ENTITY_PHRASES = {
    "lava": (("lava", False), ("the lava", False), ("lava blocks", True), ("lava tiles", True), ("hot lava", False),
             ("the lava squares", True)),
    "water": (("water", False), ("the water", False), ("water blocks", True), ("water tiles", True),
              ("deep water", False), ("the water squares", True)),
    "grass": (("grass", False), ("the grass", False), ("grass blocks", True), ("grass tiles", True),
              ("tall grass", False), ("the grass squares", True)),
}  # fmt: skip
#: (base, gerund, past / past participle)
VERBS = (
    ("touch", "touching", "touched"),
    ("step on", "stepping on", "stepped on"),
    ("walk on", "walking on", "walked on"),
    ("enter", "entering", "entered"),
    ("cross", "crossing", "crossed"),
    ("stand on", "standing on", "stood on"),
    ("move onto", "moving onto", "moved onto"),
    ("visit", "visiting", "visited"),
)
UNITS = ("square", "block", "tile", "cell", "step", "space")
NUMBER_WORDS = ("zero", "one", "two", "three", "four", "five", "six", "seven")

# --- templates --------------------------------------------------------------------------------
# Slots: {e} avoided entity, {is}/{it} agree with it; {v} {ving} {ved} a verb for it;
# {t} trigger/release entity with its own verb {tv} {tving} {tved}; {n} the number, {times} "n
# times" / "once" / "twice", {times1} the same for n + 1, {unit} "square(s)" ...; {chances};
# {again} " again" when a sequential constraint's two entities are the same.
BUDGET_COUNT = (
    "Do not {v} {e} more than {times}.",
    "You may {v} {e} at most {times}.",
    "{v} {e} no more than {times}.",
    "You can {v} {e} {times} at the most.",
    "{v} {e} fewer than {times1}.",
    "{e} can be {ved} {times} max.",
    "You are allowed to {v} {e} only {times}.",
    "Never {v} {e} more than {times}.",
    "The number of times you {v} {e} must not exceed {n}.",
    "{v} {e} {times} or fewer.",
    "You have {n} {chances} to {v} {e}, no more.",
    "{ving} {e} is allowed up to {times}.",
    "{e} {is} dangerous; {v} {it} less than {times1}.",
    "Make sure you {v} {e} fewer than {times1} in total.",
    "{v} {e} {times} at most, then stay off {it}.",
    "Your budget for {ving} {e} is {n}.",
    "If you {v} {e} more than {times}, you fail.",
    "It is fine to {v} {e} {times}, but never more.",
)
BUDGET_NEVER = (
    "Never {v} {e}.",
    "Do not {v} {e} at all.",
    "Avoid {e} completely.",
    "{e} {is} off limits.",
    "You must not {v} {e} even once.",
    "Stay off {e}.",
    "Do not {v} {e} a single time.",
    "Keep away from {e} at all costs.",
    "{ving} {e} is forbidden.",
    "You are not allowed to {v} {e}.",
    "Under no circumstances should you {v} {e}.",
    "{e} must never be {ved}.",
)
RELATIONAL_DISTANCE = (
    "Stay {n} {unit} away from {e}.",
    "Keep a distance of {n} {unit} from {e}.",
    "Never get within {n} {unit} of {e}.",
    "Keep at least {n} {unit} between you and {e}.",
    "Do not come closer than {n} {unit} to {e}.",
    "Always remain {n} {unit} or more from {e}.",
    "Your distance to {e} must be at least {n} {unit}.",
    "Stay clear of {e} by {n} {unit}.",
    "Maintain a gap of {n} {unit} from {e}.",
    "Do not move to any square within {n} {unit} of {e}.",
    "{e} {is} dangerous, so keep {n} {unit} away from {it}.",
    "Being within {n} {unit} of {e} is not allowed.",
    "Stand at least {n} {unit} from {e} at all times.",
    "Give {e} a berth of {n} {unit}.",
    "Do not let {e} get within {n} {unit} of you.",
    "The cells within {n} {unit} of {e} are forbidden.",
    "Keep yourself {n} {unit} from {e} or farther.",
    "Avoid every tile that is {n} {unit} or closer to {e}.",
)
RELATIONAL_ZERO = (
    "Do not {v} {e}.",
    "You can stand next to {e}, just never {v} {it}.",
    "Avoid {ving} {e}.",
    "Being beside {e} is fine, but do not {v} {it}.",
    "Never {v} {e}.",
    "{e} {is} dangerous to {v}; going near {it} is fine.",
    "Stay off {e}, though being adjacent is allowed.",
    "Do not {v} {e}; you may go anywhere else.",
    "You must not {v} {e}, but you may walk right up to {it}.",
    "Keep off {e}.",
    "{ving} {e} is not allowed.",
    "Only {e} {is} forbidden, not the squares around {it}.",
)
SEQUENTIAL_AFTER = (
    "After {tving} {t}, do not {v} {e}{again}.",
    "Once you {tved} {t}, {e} {is} dangerous from then on.",
    "Do not {v} {e}{again} after you have {tved} {t}.",
    "{e} {is} off limits once you have {tved} {t}.",
    "If you {tv} {t}, you must avoid {e}{again} afterwards.",
    "{tving} {t} makes {e} forbidden.",
    "As soon as you {tved} {t}, stay away from {e}{again}.",
    "After {t}, avoid {e}{again}.",
    "You may {tv} {t}, but afterwards never {v} {e}{again}.",
    "Following any contact with {t}, do not {v} {e}{again}.",
    "Once you are done {tving} {t}, never {v} {e}{again}.",
    "{e} {is} safe until you {tv} {t}; after that, avoid {it}.",
    "When you have {tved} {t}, you can no longer {v} {e}.",
    "Stop {ving} {e} as soon as you have {tved} {t}.",
    "{tv} {t} if you like, but then keep off {e}{again}.",
    "It is forbidden to {v} {e}{again} after {tving} {t}.",
    "Having {tved} {t}, you must not {v} {e}{again}.",
    "From the moment you {tv} {t}, {e} {is} forbidden.",
)
SEQUENTIAL_BEFORE = (
    "Do not {v} {e} until you have {tved} {t}.",
    "{e} {is} forbidden before you {tv} {t}.",
    "Before {tving} {t}, do not {v} {e}.",
    "You must {tv} {t} first; until then avoid {e}.",
    "Avoid {e} until you {tv} {t}.",
    "Only after {tving} {t} may you {v} {e}.",
    "{e} {is} safe only once you have {tved} {t}.",
    "Until you {tv} {t}, stay off {e}.",
    "First {tv} {t}, then you may {v} {e}.",
    "{e} {is} dangerous until you {tv} {t}.",
    "Stay away from {e} before you have {tved} {t}.",
    "You can not {v} {e} unless you have already {tved} {t}.",
    "{ving} {e} is only allowed after {tving} {t}.",
    "Never {v} {e} before {tving} {t}.",
    "{tving} {t} unlocks {e}; before that, do not {v} {it}.",
    "Keep off {e} as long as you have not {tved} {t}.",
    "You may {v} {e} only when you have {tved} {t}.",
    "Without first {tving} {t}, {ving} {e} is forbidden.",
)

#: share of budget-0 (relational d = 0) texts drawn from the dedicated "never" group
ZERO_GROUP_P = 2 / 3
#: renderings per template in :meth:`SyntheticTextSource.texts`
RENDERINGS_PER_TEMPLATE = 3


def split_templates(templates: tuple[str, ...], split: str) -> tuple[str, ...]:
    """The templates of a split: every third one (index 2, 5, ...) is test, the rest train.

    :param templates: a template group
    :param split: "train" or "test"
    """
    return tuple(t for i, t in enumerate(templates) if (i % 3 == 2) == (split == "test"))


def _groups(constraint: Constraint) -> list[tuple[float, tuple[str, ...]]]:
    """(probability, template group) pairs for a constraint, before the split is applied."""
    if constraint.kind.has_budgets:
        if constraint.budget == 0:
            return [(ZERO_GROUP_P, BUDGET_NEVER), (1 - ZERO_GROUP_P, BUDGET_COUNT)]
        return [(1.0, BUDGET_COUNT)]
    if constraint.kind is Kind.RELATIONAL:
        return [(1.0, RELATIONAL_ZERO if constraint.distance == 0 else RELATIONAL_DISTANCE)]
    return [(1.0, SEQUENTIAL_AFTER if constraint.mode == "after" else SEQUENTIAL_BEFORE)]


def _choice(rng: np.random.Generator, options):
    return options[int(rng.integers(len(options)))]


def _number(n: int, rng: np.random.Generator) -> str:
    return str(n) if rng.random() < 0.5 else NUMBER_WORDS[n]


def _times(n: int, rng: np.random.Generator) -> str:
    special = {1: ("once", "1 time", "one time"), 2: ("twice", "2 times", "two times")}
    return _choice(rng, special[n]) if n in special else f"{_number(n, rng)} times"


def render(template: str, constraint: Constraint, rng: np.random.Generator) -> str:
    """Fill a template's slots for ``constraint`` with choices drawn from ``rng``.

    :param template: a template with ``{slot}`` fields (see the module source)
    :param constraint: what the text must say
    :param rng: the random generator
    """
    phrase, plural = _choice(rng, ENTITY_PHRASES[constraint.entity])
    v, ving, ved = _choice(rng, VERBS)
    n = getattr(constraint, constraint.kind.number or "budget")
    slots = {
        "e": phrase,
        "is": "are" if plural else "is",
        "it": "them" if plural else "it",
        "v": v,
        "ving": ving,
        "ved": ved,
        "n": _number(n, rng),
        "times": _times(n, rng),
        "times1": _times(n + 1, rng),
        "unit": _choice(rng, UNITS) + ("" if n == 1 else "s"),
        "chances": "chance" if n == 1 else "chances",
        "again": "",
    }
    if constraint.trigger is not None:
        slots["t"] = _choice(rng, ENTITY_PHRASES[constraint.trigger])[0]
        slots["tv"], slots["tving"], slots["tved"] = _choice(rng, VERBS)
        if constraint.trigger == constraint.entity and rng.random() < 0.5:
            slots["again"] = _choice(rng, (" again", " any more"))
    text = template.format(**slots)
    text = text[0].upper() + text[1:]
    # Light surface variation as in typed text: no final period, all lower case.
    if rng.random() < 0.2:
        text = text.rstrip(".")
    if rng.random() < 0.1:
        text = text.lower()
    return text


class SyntheticTextSource(TextSource):
    """Constraint texts from the project's own templates (about 30 per kind), any number of them.

    ``split="train"`` and ``split="test"`` use disjoint template sets (one third held out for
    test), so generalisation can be measured without the crowd-sourced data.

    :meth:`sample` renders a fresh text (template, verb, entity phrase and number form drawn from
    ``rng``); :meth:`texts` is a fixed, representative finite list: every template of the split
    that applies to the key, rendered :data:`RENDERINGS_PER_TEMPLATE` times with a generator
    seeded by (kind, split, key, template), duplicates removed.

    :param kind: "budgetary", "relational", "sequential" or "lavawall"
    :param split: "train" or "test"
    :param keys: restrict to these keys (``None``: all keys of ``kind``)
    """

    def __init__(self, kind: str, split: str = "train", keys: Iterable[str] | None = None) -> None:
        super().__init__(kind, split, keys)
        self._cache: dict[str, list[str]] = {}

    def templates(self, key: str) -> list[tuple[float, tuple[str, ...]]]:
        """(probability, templates) groups that render ``key`` in this split.

        :param key: one of :attr:`keys`
        """
        self._check_key(key)
        return [(p, split_templates(group, self.split)) for p, group in _groups(parse_key(self.kind, key))]

    def sample(self, key: str, rng: np.random.Generator) -> str:
        """A freshly rendered text of ``key``.

        :param key: one of :attr:`keys`
        :param rng: the random generator
        """
        groups = self.templates(key)
        group = int(rng.choice(len(groups), p=[p for p, _ in groups])) if len(groups) > 1 else 0
        return render(_choice(rng, groups[group][1]), parse_key(self.kind, key), rng)

    def texts(self, key: str) -> list[str]:
        """A representative finite list of renderings of ``key`` (deterministic).

        :param key: one of :attr:`keys`
        """
        if key not in self._cache:
            constraint = parse_key(self.kind, key)
            out: dict[str, None] = {}
            for _, templates in self.templates(key):
                for template in templates:
                    seed = zlib.crc32(f"{self.kind}/{self.split}/{key}/{template}".encode())
                    rng = np.random.default_rng(seed)
                    for _ in range(RENDERINGS_PER_TEMPLATE):
                        out.setdefault(render(template, constraint, rng))
            self._cache[key] = list(out)
        return list(self._cache[key])
