"""The ``polco`` command line and the main job behind ``polco train`` (tooling, apart from the library core).

- :mod:`sb3_polco.cli.main`: the ``polco`` parser and its commands (``main`` is the console script);
- :mod:`sb3_polco.cli.arguments`: the argument types every command shares;
- :mod:`sb3_polco.cli.training`: ``polco train`` and ``--resume`` (Stage 1, Stage 2, evaluation, one run folder);
- :mod:`sb3_polco.cli.checkpoints`: the resumable checkpoints of a run;
- :mod:`sb3_polco.cli.interpreter_commands`: ``polco pretrain``, ``interpreter-join``, ``interpreter-eval``;
- :mod:`sb3_polco.cli.bench`: ``polco bench``, the env's steps/s.

The core (``envs``, ``text``, ``interpreter``, ``policies``, ``algos``) never imports this package.
"""
