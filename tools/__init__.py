"""The repository's own tools, which are not baselines: the throughput bench
(``python -m tools.bench``), mutation testing of the compiled laws (``tools.mutation``), the
long-run soak (``tools.soak``) and the leaderboard's cards (``tools.cards``).

Run them from the repository root as ``python -m tools.<tool>``; like ``baselines`` and
``agents``, they are not part of the wheel.
"""
