"""The controllers that drive an env through SB3's ``predict`` protocol, classical and learned:
the trivial policies and the in-loop laws as policies (:mod:`~haptic_gym.controllers.policies`),
controllers in SI units (:mod:`~haptic_gym.controllers.classical`), saved SB3 agents
(:mod:`~haptic_gym.controllers.saved_agent`) and their NumPy export
(:mod:`~haptic_gym.controllers.numpy_policy`)."""
