"""Run the paper's tables and figures over seeds: ``polco reproduce TABLE`` (see docs/REPRODUCE.md).

- :mod:`.tables`: the experiments as data (methods, env, evaluation, breakdown)
- :mod:`.jobs`: a table × seeds expanded into Stage-1 pre-trainings and jobs
- :mod:`.execute`: one pre-training or job, in ``OUT``
- :mod:`.folders`: what ``OUT`` holds, the resume rule, the lock
- :mod:`.local_backend`, :mod:`.ray_backend` (with :mod:`.transport`): where the jobs run
- :mod:`.report`: results.json and results.md
- :mod:`.runner`: all of it in order; :mod:`.commands`: the command line
"""

from sb3_polco.reproduce.jobs import Options
from sb3_polco.reproduce.runner import JobsFailed, plan, run
from sb3_polco.reproduce.tables import TABLES, Method, Table, get_table

__all__ = ["TABLES", "JobsFailed", "Method", "Options", "Table", "get_table", "plan", "run"]
