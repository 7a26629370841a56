"""The simulation: the sampled-data loop of a haptic device touching a virtual environment,
exact between samples, compiled (numba), and knowing nothing of tasks, rewards or Gymnasium.

Its modules form layers, each importing only those below it (the import contract in
``pyproject.toml``, ``[tool.importlinter]``, checked by ``lint-imports`` in CI):

- :mod:`~haptic_gym.sim.loop`: batches of envs through the tick from Python (one step, the
  start of a batch, whole episodes);
- :mod:`~haptic_gym.sim.tick`: the servo tick per env and the loop's configuration
  (:class:`~haptic_gym.sim.tick.ServoConfig`);
- :mod:`~haptic_gym.sim.friction`: exact stick-slip Coulomb friction of the actuator;
- :mod:`~haptic_gym.sim.records`: the structured records the compiled code exchanges;
- :mod:`~haptic_gym.sim.laws`: the PC-law registry and the built-in laws;
- :mod:`~haptic_gym.sim.passivity`: the observers', references' and controllers' equations;
- :mod:`~haptic_gym.sim.virtual_env`: the virtual environments;
- :mod:`~haptic_gym.sim.plant`: the device and hand as a sampled linear plant, the encoder;
- :mod:`~haptic_gym.sim.params`: the device's and hand's parameters and presets;
- :mod:`~haptic_gym.sim.switch`: the compiled dispatch on a registry's code.
- :mod:`~haptic_gym.sim.channel`: a teleoperator's communication channel (delay, jitter,
  loss), its wave variables and the two-port TDPA's energy bookkeeping.

Above it, :mod:`haptic_gym.tasks.contact.scenarios` builds episodes,
:mod:`haptic_gym.tasks.contact.rollout` runs them with a
baseline law, :mod:`haptic_gym.tasks.contact.task` prices them and :mod:`haptic_gym.envs` serves
them to agents.
"""
