"""Issue 5's learning check: POLCO (PolcoPolicy + PCPO) against PN w/ TRPO at the same env-step budget.

A thin wrapper over the experiment runner: ``python experiments/learning_check.py ARGS`` is
``polco reproduce learning_check ARGS`` (see docs/REPRODUCE.md). Both methods use the Stage-1 interpreter
pre-trained once (seed 0) in ``OUT/interpreters/budgetary.pt``; each run is ``training.train`` in its own
folder ``OUT/learning_check/<method>-s<seed>``, a finished run is read back, never redone, and the runs go
``--workers`` at a time in separate processes with one torch thread each (or as Ray tasks)::

    python experiments/learning_check.py --timesteps 2000000 --seeds 0 1 2 --workers 2 \\
        --data-dir ../shared/hazardworld --out runs/reproduce

It prints and writes ``OUT/learning_check/results.md``: J_R, Δ_C, Δ_RC on the test split per method (mean ±
std over seeds), overall and per h_C, with env steps and wall time per run.
"""

from __future__ import annotations

import sys

from sb3_polco.reproduce.commands import main

if __name__ == "__main__":
    sys.exit(main(["learning_check", *sys.argv[1:]]))
