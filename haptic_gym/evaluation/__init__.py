"""Playing controllers on the envs and reading the results: episodes played on seeds, as rows
of a native vector env, into records of their physical metrics
(:mod:`~haptic_gym.evaluation.episodes`), and the statistics of those records (interquartile
means, probabilities of improvement, bootstrap intervals: :mod:`~haptic_gym.evaluation.
statistics`)."""
