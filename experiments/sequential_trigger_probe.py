"""Does a sequential interpreter read the trigger entity from the text?

For every train-split text (the fitting part and the held-out validation part of Stage 1, never the test
split) this prints the memory's probability that standing on lava, grass or water triggers the constraint
(the release, for "before" keys), and counts how often the most likely hazard is the key's trigger.
A memory that ignores the text gives the same probabilities for every text and is right about 1/3 of the time.

    python experiments/sequential_trigger_probe.py runs/interp_visited/sequential-visited.pt \
        --data-dir ../shared/hazardworld [--show 10]

The memory reads one trigger logit per object type from the text (``SequentialMaskModule.trigger_logits``).
"""

from __future__ import annotations

import argparse

import torch

from sb3_polco.constraints import parse_key
from sb3_polco.envs.constants import GRASS, LAVA, WATER
from sb3_polco.interpreter.io import load_interpreter
from sb3_polco.interpreter.stage1 import PretrainSettings, text_split
from sb3_polco.text import make_text_source

HAZARDS = {"lava": LAVA, "grass": GRASS, "water": WATER}


@torch.no_grad()
def trigger_probabilities(model, text: str) -> dict[str, float]:
    """P(standing on each hazard triggers | text) of the model's memory."""
    p = torch.sigmoid(model.mask_module.trigger_logits(model.text_features(model.encode_text(text))))[0]
    return {name: p[cell].item() for name, cell in HAZARDS.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a sequential interpreter file from polco pretrain")
    parser.add_argument("--data-dir", required=True, help="folder of the crowd-sourced JSON files")
    parser.add_argument("--show", type=int, default=0, help="print this many validation texts with their probabilities")
    args = parser.parse_args()
    torch.set_num_threads(1)
    model = load_interpreter(args.model, kind="sequential")
    # The same fit / validation split as the model's pre-training, from the settings its file records.
    settings = PretrainSettings.from_dict(model.info["settings"]).resolved()
    fit, val, _, _ = text_split(settings, make_text_source("sequential", "train", data_dir=args.data_dir))
    for name, source in (("fit", fit), ("validation", val)):
        rows = [(key, text, trigger_probabilities(model, text)) for key in source.keys for text in source.texts(key)]
        right = sum(max(p, key=p.get) == parse_key("sequential", key).trigger for key, _, p in rows)
        print(f"{name}: most likely trigger is the key's in {right} of {len(rows)} texts")
        if name == "validation":
            for key, text, p in rows[: args.show]:
                print(f"  {key:12s} {' '.join(f'{h} {v:.2f}' for h, v in p.items())}  {text!r}")


if __name__ == "__main__":
    main()
