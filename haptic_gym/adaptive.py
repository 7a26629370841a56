"""An adaptive classical dissipator: identify the contact, then damp.

No learning in the RL sense and no knowledge of the episode: what the loop senses during the
first contact says what kind of hand and wall it is, and a table built on the *training*
split's episodes says which damping did best on contacts that sensed alike.

:class:`IdentifyThenDamp` holds the identification damping ``a_id`` (the constant best on the
training episodes) until the first contact, and for ``window`` servo ticks into it records the
encoder velocity, the VE's force and the PO's observed energy. At the window's end it computes
the contact's signature (:data:`SIGNATURE`): the impact speed, the peak force, the ringing's
rate (sign changes of the velocity's increments per tick, the internal mode shaken by the
impact) and decay (the increments' RMS in the window's second half over its first), and the
energy the PO saw generated. It then holds, to the episode's end, the grid damping with the
best mean return over the ``neighbours`` training episodes whose signatures are nearest
(standardised Euclidean distance): a k-nearest-neighbour regression of the return against the
damping, fit by :func:`fit_identify_then_damp` on returns the very same controller earned with
each grid damping after its identification. The controller is causal: its action at sample
``k`` depends on the observations up to ``k`` only (a test perturbs the future).

It reads the env's observation with ``history=1`` at the servo rate (``action_repeat=1``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from haptic_gym.tasks.contact.task import FEATURES

__all__ = ["SHIPPED_TABLE", "SIGNATURE", "IdentifyThenDamp", "KnownHandThenDamp",
           "SignatureTable", "fit_identify_then_damp", "known_hand", "shipped"]

_INDEX = {name: i for i, (name, _, _) in enumerate(FEATURES)}

#: The contact signature's features, in order.
SIGNATURE = ("impact_speed", "peak_force", "ringing_rate", "ringing_decay", "observed_energy")

#: The table fit on the training split of ``HapticGym/Randomized-v0`` (``python -m
#: haptic_gym.adaptive``).
SHIPPED_TABLE = Path(__file__).parent / "references" / "identify-then-damp.json"


@dataclass(frozen=True)
class SignatureTable:
    """The training episodes' signatures and returns, and how the controller uses them.

    Attributes:
        identification_action: ``a_id``, held until the window ends.
        window: servo ticks of the identification window, from the first contact.
        neighbours: training episodes averaged per query.
        grid: the dampings (actions) the table holds a return for.
        signatures: ``(episodes, len(SIGNATURE))``.
        returns: ``(episodes, len(grid))``: the return of ``a_id``-then-``grid[c]``.
        no_contact_action: held by an episode that never touches (``a_id``).
        seeds, env_id, split: where the table came from (the ``train`` split).
    """

    identification_action: float
    window: int
    neighbours: int
    grid: tuple[float, ...]
    signatures: np.ndarray
    returns: np.ndarray
    seeds: tuple[int, ...] = ()
    env_id: str = ""
    split: str = "train"

    def __post_init__(self) -> None:
        sig = np.asarray(self.signatures, dtype=np.float64)
        ret = np.asarray(self.returns, dtype=np.float64)
        if sig.ndim != 2 or sig.shape[1] != len(SIGNATURE) or ret.shape != (len(sig),
                                                                              len(self.grid)):
            raise ValueError(f"a signature table needs signatures (episodes, {len(SIGNATURE)}) "
                             f"and returns (episodes, {len(self.grid)}); got {sig.shape} and "
                             f"{ret.shape}")
        if not 1 <= self.neighbours <= len(sig):
            raise ValueError(f"neighbours must be in [1, {len(sig)}], got {self.neighbours}")
        if self.window < 2:
            raise ValueError(f"the identification window needs at least 2 ticks, got "
                             f"{self.window}")
        object.__setattr__(self, "signatures", sig)
        object.__setattr__(self, "returns", ret)

    @property
    def scale(self) -> tuple[np.ndarray, np.ndarray]:
        """The signatures' mean and standard deviation (a constant feature's as 1)."""
        mean, std = self.signatures.mean(axis=0), self.signatures.std(axis=0)
        return mean, np.where(std > 0.0, std, 1.0)

    def choose(self, signature: np.ndarray) -> float:
        """The grid action with the best mean return over the nearest training episodes."""
        mean, std = self.scale
        return self.best_near((self.signatures - mean) / std, (signature - mean) / std, 1.0)

    def best_near(self, keys: np.ndarray, query: np.ndarray, scale: np.ndarray | float
                  ) -> float:
        """The grid action with the best mean return over the :attr:`neighbours` training
        episodes whose ``keys`` (one row per episode, in the table's order) are nearest
        ``query`` in Euclidean distance after dividing by ``scale``."""
        distance = (((keys - query) / scale) ** 2).sum(axis=1)
        nearest = np.argsort(distance, kind="stable")[:self.neighbours]
        return float(self.grid[int(np.argmax(self.returns[nearest].mean(axis=0)))])

    def as_dict(self) -> dict[str, Any]:
        return {"identification_action": self.identification_action, "window": self.window,
                "neighbours": self.neighbours, "grid": list(self.grid),
                "signature": list(SIGNATURE), "signatures": self.signatures.tolist(),
                "returns": self.returns.tolist(), "seeds": list(self.seeds),
                "env_id": self.env_id, "split": self.split}

    @classmethod
    def from_dict(cls, record: dict[str, Any]) -> SignatureTable:
        if record.get("signature") != list(SIGNATURE):
            raise ValueError(f"the table's signature {record.get('signature')} is not "
                             f"{list(SIGNATURE)}")
        return cls(float(record["identification_action"]), int(record["window"]),
                   int(record["neighbours"]), tuple(float(a) for a in record["grid"]),
                   np.array(record["signatures"]), np.array(record["returns"]),
                   tuple(int(s) for s in record["seeds"]), str(record["env_id"]),
                   str(record["split"]))


def contact_signature(velocity: np.ndarray, force: np.ndarray, energy: np.ndarray
                      ) -> np.ndarray:
    """The :data:`SIGNATURE` of one identification window: the observation's scaled velocity,
    force and signed-log observed energy at each of its ticks."""
    increments = np.diff(velocity)
    half = len(increments) // 2
    signs = np.sign(increments)
    changes = np.count_nonzero(signs[1:] * signs[:-1] < 0)
    early = np.sqrt(np.mean(increments[:half] ** 2))
    late = np.sqrt(np.mean(increments[half:] ** 2))
    return np.array([abs(velocity[0]), float(np.max(np.abs(force))), changes / len(increments),
                     float(np.log((late + 1e-9) / (early + 1e-9))), float(energy[-1])])


class IdentifyThenDamp:
    """The identify-then-damp controller (module docstring), rows of a batch independent.

    Args:
        table: the fitted :class:`SignatureTable`.
        forced: instead of the table's choice, row ``i`` holds ``forced[i]`` after its
            identification (how :func:`fit_identify_then_damp` measures each grid damping).

    Attributes:
        chosen: per row, the action chosen at its window's end (``nan`` before).
        signatures: per row, the signature its choice was made on (``nan`` before).
    """

    batch_invariant = True

    def __init__(self, table: SignatureTable, forced: Sequence[float] | None = None) -> None:
        self.table = table
        self.forced = None if forced is None else np.asarray(forced, dtype=np.float64)
        self._rows = 0

    def _start(self, rows: int) -> None:
        w = self.table.window
        self._rows = rows
        self.elapsed = np.full(rows, -1, dtype=np.int64)  # ticks since the first contact
        self.velocity = np.zeros((rows, w))
        self.force = np.zeros((rows, w))
        self.energy = np.zeros((rows, w))
        self.chosen = np.full(rows, np.nan)
        self.signatures = np.full((rows, len(SIGNATURE)), np.nan)

    def _choose(self, observation: np.ndarray, signature: np.ndarray) -> float:
        """The damping held after the window: the table's, from the sensed signature."""
        return self.table.choose(signature)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """SB3's protocol; a batch ``(rows, obs_dim)`` or one observation."""
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs = obs[None, :] if single else obs
        rows = obs.shape[0]
        if rows != self._rows:
            self._start(rows)
        if self.forced is not None and self.forced.shape != (rows,):
            raise ValueError(f"forced holds {self.forced.size} actions, got {rows} rows")
        if episode_start is not None:
            fresh = np.asarray(episode_start, dtype=bool).reshape(-1)
            if fresh.any():
                self.elapsed[fresh] = -1
                self.chosen[fresh] = np.nan
                self.signatures[fresh] = np.nan
        w = self.table.window
        touching = obs[:, _INDEX["in_contact"]] > 0.5
        self.elapsed[(self.elapsed < 0) & touching] = 0
        recording = (self.elapsed >= 0) & (self.elapsed < w)
        for row in np.nonzero(recording)[0]:
            k = self.elapsed[row]
            self.velocity[row, k] = obs[row, _INDEX["velocity"]]
            self.force[row, k] = obs[row, _INDEX["ve_force"]]
            self.energy[row, k] = obs[row, _INDEX["observed_energy"]]
            if k == w - 1:  # the window's last sample: identify and choose
                signature = contact_signature(self.velocity[row], self.force[row],
                                              self.energy[row])
                self.signatures[row] = signature
                self.chosen[row] = (self.forced[row] if self.forced is not None
                                    else self._choose(obs[row], signature))
        self.elapsed[self.elapsed >= 0] += 1
        action = np.where(np.isnan(self.chosen), self.table.identification_action, self.chosen)
        action = action.astype(np.float32)
        return (action if single else action[:, None]), None


class KnownHandThenDamp(IdentifyThenDamp):
    """Identify-then-damp told the episode's parameters: not a controller, a reference.

    Everything is :class:`IdentifyThenDamp`'s (the identification damping and window, the
    training episodes and their returns, the neighbours averaged) but the query: the nearest
    training episodes are found by the episode's true parameters
    (:data:`haptic_gym.tasks.contact.task.INFORMED_FEATURES`, read from the observation of an env
    made with
    ``informed=True``) instead of the sensed signature. The difference between the two is what
    the sensing costs the classical baseline (its inference); what remains to the hindsight
    constant is the table's own coarseness.

    Args:
        table: the fitted :class:`SignatureTable`.
        features: ``(episodes, len(INFORMED_FEATURES))``, the table's training episodes' true
            parameters, in the table's order (:func:`known_hand`).
    """

    def __init__(self, table: SignatureTable, features: np.ndarray) -> None:
        from haptic_gym.tasks.contact.task import INFORMED_FEATURES

        super().__init__(table)
        features = np.asarray(features, dtype=np.float64)
        if features.shape != (len(table.signatures), len(INFORMED_FEATURES)):
            raise ValueError(f"features must be ({len(table.signatures)}, "
                             f"{len(INFORMED_FEATURES)}), got {features.shape}")
        self.features = features
        std = features.std(axis=0)
        self._scale = np.where(std > 0.0, std, 1.0)
        self._width = len(INFORMED_FEATURES)

    def _choose(self, observation: np.ndarray, signature: np.ndarray) -> float:
        # The informed block is the observation's tail (``history=1``, ``informed=True``).
        return self.table.best_near(self.features, observation[-self._width:], self._scale)


def known_hand(table: SignatureTable | None = None) -> KnownHandThenDamp:
    """:class:`KnownHandThenDamp` on ``table`` (the shipped one), its training episodes'
    parameters drawn again from their seeds (run it in an env made with ``informed=True``)."""
    from haptic_gym.envs.haptic_env import HapticEnv
    from haptic_gym.evaluation.episodes import env_kwargs_for
    from haptic_gym.tasks.contact.task import informed_features

    table = table if table is not None else shipped().table
    env = HapticEnv(**env_kwargs_for(table.env_id, table.split))
    rows = []
    for seed in table.seeds:
        env.reset(seed=seed)
        rows.append(informed_features(env.scenario))
    return KnownHandThenDamp(table, np.array(rows))


def fit_identify_then_damp(env_kwargs: dict[str, Any], seeds: Sequence[int],
                           grid: Sequence[float] | None = None, window: int = 60,
                           neighbours: int = 15, env_id: str = "") -> SignatureTable:
    """Fit the controller's table on the training split's episodes ``seeds``.

    The identification damping is the grid constant with the best mean return on them
    (:func:`haptic_gym.evaluation.episodes.constant_returns`); then every episode is played once per
    grid damping by the controller forced to that damping after its window, all of them rows
    of one vector env (:func:`haptic_gym.evaluation.episodes.run_episodes`); the signatures recorded
    and the returns earned make the table.

    Raises:
        ValueError: when ``env_kwargs`` do not select the ``train`` split (validation and test
            episodes never fit anything), or ask for another decision rate than the servo's.
    """
    from haptic_gym.controllers.policies import CONSTANT_GRID
    from haptic_gym.evaluation.episodes import constant_returns, run_episodes

    if env_kwargs.get("split") != "train":
        raise ValueError(f"the identify-then-damp table is fit on the train split only, got "
                         f"split={env_kwargs.get('split')!r}")
    if int(env_kwargs.get("action_repeat", 1)) != 1 or int(env_kwargs.get("history", 1)) != 1:
        raise ValueError("the identify-then-damp controller reads every servo tick: "
                         "action_repeat=1, history=1")
    grid = tuple(float(a) for a in (CONSTANT_GRID if grid is None else grid))
    seeds = [int(s) for s in seeds]
    # A constant needs no observation: its returns are played a decision period at a time
    # (the same episodes as at the servo rate).
    fast = {**env_kwargs, "action_repeat": 10}
    identification = float(grid[int(np.argmax(
        constant_returns(fast, grid, seeds).mean(axis=1)))])
    placeholder = SignatureTable(identification, window, 1, grid,
                                 np.zeros((1, len(SIGNATURE))), np.zeros((1, len(grid))))
    forced = np.repeat(np.asarray(grid), len(seeds))  # row c * len(seeds) + j
    policies: list[IdentifyThenDamp] = []

    def make(venv: Any) -> IdentifyThenDamp:
        policies.append(IdentifyThenDamp(placeholder, forced))
        return policies[-1]

    results = run_episodes(env_kwargs, make, seeds * len(grid))
    returns = np.array([r["return"] for r in results]).reshape(len(grid), len(seeds)).T
    signatures = policies[0].signatures[:len(seeds)]
    # An episode that never touched has no signature; it holds a_id whatever the table says.
    touched = ~np.isnan(signatures).any(axis=1)
    return SignatureTable(identification, window, min(neighbours, int(touched.sum())), grid,
                          signatures[touched], returns[touched],
                          tuple(s for s, t in zip(seeds, touched, strict=True) if t), env_id)


def shipped() -> IdentifyThenDamp:
    """The controller with the shipped table (a ``package.module:factory`` for the score:
    ``python -m haptic_gym.score haptic_gym.adaptive:shipped``)."""
    return IdentifyThenDamp(SignatureTable.from_dict(json.loads(SHIPPED_TABLE.read_text())))


def main(argv: Sequence[str] | None = None) -> int:
    import argparse
    import sys
    import time

    from haptic_gym.evaluation.episodes import env_kwargs_for
    from haptic_gym.score.card import portable

    parser = argparse.ArgumentParser(prog="python -m haptic_gym.adaptive",
                                     description="Fit the identify-then-damp table on the "
                                                 "training split.")
    parser.add_argument("--env", default="HapticGym/Randomized-v0")
    parser.add_argument("--episodes", type=int, default=160)
    parser.add_argument("--seed", type=int, default=50_000,
                        help="first training seed (the training runs' own seeds are far below)")
    parser.add_argument("--window", type=int, default=60)
    parser.add_argument("--neighbours", type=int, default=15)
    parser.add_argument("--out", type=Path, default=SHIPPED_TABLE)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    try:
        table = fit_identify_then_damp(env_kwargs_for(args.env, "train"),
                                       range(args.seed, args.seed + args.episodes),
                                       window=args.window, neighbours=args.neighbours,
                                       env_id=args.env)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    record = {**table.as_dict(), "seconds": round(time.perf_counter() - started, 1),
              "command": "python -m haptic_gym.adaptive"}
    args.out.write_text(json.dumps(portable(record), indent=1, sort_keys=True) + "\n")
    print(f"wrote {args.out} ({len(table.seeds)} training episodes) in "
          f"{record['seconds']} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
