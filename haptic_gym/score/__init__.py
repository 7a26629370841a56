"""Score any controller under a fixed, versioned protocol: one command, one card.

The package's parts: :mod:`~haptic_gym.score.protocol` (the versions, their ids, seeds and
references, the episodes' fingerprint), :mod:`~haptic_gym.score.contestants` (what can be
scored), :mod:`~haptic_gym.score.running` (playing and summarising),
:mod:`~haptic_gym.score.card` (the card, comparing cards, the leaderboard),
:mod:`~haptic_gym.score.teleop` (the teleoperation ids' protocol ``v3``, its contestants and
cards) and :mod:`~haptic_gym.score.cli` (the command line).

    python -m haptic_gym.score POLICY [--env-kwargs JSON] [--name NAME] [--out DIR]
                               [--protocol v2] [--workers 2] [--no-progress]
    python -m haptic_gym.score --compare CARD.json CARD.json [...]
    python -m haptic_gym.score POLICY --protocol v3 [--env-kwargs JSON] [--name NAME] [--out DIR]

``--protocol v3`` scores a teleoperation controller on the two-port ids; its POLICY kinds are
:mod:`~haptic_gym.score.teleop`'s (an agent's folder, ``random``, ``tuned-constant``,
``constant:A``, ``stabiliser:NAME``).

POLICY is one of:

- a run folder of ``agents.train`` (its ``policy_numpy.npz`` if it has one, the NumPy export a
  servo loop runs; else its ``model.zip`` through stable-baselines3), with the env options of
  its ``agent.json``;
- an SB3 ``.zip`` (the algorithm read from the archive; the observation statistics and env
  options of an ``obs_normalization.npz`` and ``agent.json`` beside it, if any);
- a NumPy export ``.npz`` (:class:`haptic_gym.controllers.numpy_policy.NumpyPolicy`);
- ``package.module:factory``: ``factory()`` returns an object with SB3's ``predict()``, a plain
  callable ``observation -> action``, or a :class:`haptic_gym.controllers.classical.Controller` (a
  PC law
  in Python that sees the loop's signals in SI units; it runs through the env's
  ``action_type="newtons"``, a new one from ``factory()`` per evaluation env);
- ``baseline:LAW``: a registered PC law (:func:`haptic_gym.sim.laws.pc_names`) itself, the env's
  compiled ``pc=LAW`` plug with no damping added, its episodes those of ``gym.make(id,
  pc=LAW)`` stepped with ``action_space.low``;
- ``damping-form:LAW``: the law's damping form, an approximation with its own name (kind
  ``damping-form``): the damping action that reproduces the law's force, computed from the
  float32 privileged observation and capped at ``alpha_max``
  (:class:`haptic_gym.controllers.policies.BaselinePolicy`); not defined for the plug laws no
  damping
  expresses;
- ``identify-then-damp``: the adaptive classical controller (:mod:`haptic_gym.adaptive`),
  its table the shipped one, fit on the training split;
- ``random``, ``tuned-constant`` or ``constant:A`` (one action ``A`` held throughout).

Every contestant's episodes on an id are played together, each seed a row of the native
vector env (:func:`haptic_gym.evaluation.episodes.evaluate_policy`); each row's episode is the one a
single env plays for its seed, to the bit.

``--env-kwargs`` sets the controller's own env options (``pc``, ``privileged``, ``history``,
``alpha_max``, ``action_repeat``, ``action_type``); the options that define the task
(scenario, split, hands, reward weights, device, observer) are the protocol's and are refused.

The protocol (:data:`PROTOCOLS`: ``v2`` the current one, ``v1`` kept scoreable) fixes the env
ids (a literal, :data:`PROTOCOL_ENV_IDS`: a new registration changes no protocol), the held-out
``test`` split and its seeds (v1: 20 per id; v2: 100, v1's among them), the statistics and the
references; a card
(``card.json``, ``card.md``) records the protocol, the package version and a fingerprint of
every episode, and two cards compare (:func:`compare`) only when all three agree.

**The normalised score**, in the manner of D4RL's (Fu et al. 2020), per scenario
``100 (R - R_random) / (R_tuned - R_random)`` with ``R`` the mean return over the scenario's
held-out episodes: 0 is the uniformly random policy, 100 the constant damper tuned on the
validation split (one damping held for the whole episode, chosen on validation episodes only).
Why these two: both are defined on every scenario and far apart on every one, while "no PC" is
not (on the active scenarios holding no damping *is* the tuned constant, which would make the
scale 0/0); and the tuned constant is the first bar a learned dissipator has to clear (a score
above 100 beats it). The overall score is the mean of the scenarios' scores. The references'
raw mean returns are in the card, so anyone can recompute every number.

**The headroom closed** (v2), per scenario ``(R - R_tuned) / (R_ceiling - R_tuned)``: 0 is the
tuned constant, 1 the hindsight planner's ceiling (:mod:`haptic_gym.headroom`: per episode the
best damping schedule a CMA-ES search found with the simulator after the fact, warm-started at
the episode's hindsight constant; a lower bound of the true ceiling, read from the shipped file
of the protocol, whose episodes fingerprint it must match). The card also carries the
hindsight constant (each episode's best constant of the grid, chosen after seeing it) and every
reference's IQM. Both hindsight references are read after the fact and choose nothing. A
scenario where the ceiling is not above the tuned constant has no headroom to close and no
fraction. Options that show a controller what it could not know (``informed``) are refused.
"""


from haptic_gym.score.card import (
    CARD_DIGITS,
    CARD_SCHEMA,
    compare,
    leaderboard,
    load_card,
    markdown_card,
    portable,
    validate_card,
    write_card,
)
from haptic_gym.score.cli import main
from haptic_gym.score.contestants import Contestant, resolve
from haptic_gym.score.protocol import (
    CARD_FORMAT,
    CONTROLLER_ENV_KWARGS,
    PROTOCOL,
    PROTOCOL_ENV_IDS,
    PROTOCOLS,
    ScoreProtocol,
    episodes_fingerprint,
    get_protocol,
)
from haptic_gym.score.running import board, headroom_references, score, score_many

__all__ = [
    "CARD_DIGITS",
    "CARD_FORMAT",
    "CARD_SCHEMA",
    "CONTROLLER_ENV_KWARGS",
    "PROTOCOL",
    "PROTOCOLS",
    "PROTOCOL_ENV_IDS",
    "Contestant",
    "ScoreProtocol",
    "board",
    "compare",
    "episodes_fingerprint",
    "get_protocol",
    "headroom_references",
    "leaderboard",
    "load_card",
    "main",
    "markdown_card",
    "portable",
    "resolve",
    "score",
    "score_many",
    "validate_card",
    "write_card",
]
