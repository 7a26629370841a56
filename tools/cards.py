"""Score cards for everything shipped, and the leaderboard, under the current protocol.

    python -m tools.cards [--protocol v4] [--out DIR] [--leaderboard FILE]
                              [--readme README.md] [--workers 2] [--no-progress] [--rank-only]

Under the current protocol (v4) the cards go to ``baselines/results/cards-v4`` and the board
to ``LEADERBOARD.md``; under v2, kept scoreable and frozen, to ``baselines/results/cards`` and
``LEADERBOARD-v2.md``. Under v4 the board lists methods, a learned method's row its training
seeds (:func:`haptic_gym.score.board`), and the performance profiles are drawn
(``baselines/results/figures/profiles_v4.png``, :func:`profiles_figure`).

Every registered PC law itself (``baseline:LAW``: the env's compiled plug, no damping added),
the damping form of each law a damping action can express (``damping-form:LAW``, kind
``damping-form``: the damping that reproduces the law's force, computed from the float32
privileged observation and capped at ``alpha_max``, to show what an agent's action can say of
it), the two references (``random``, ``tuned-constant``), the shipped reference agent
(``agents/reference``) and every shipped run (``agents/runs/*``) is scored by
:func:`haptic_gym.score.score_many` on one set of jobs; each card goes to ``OUT/NAME/card.json``
and ``card.md`` (a card folder of a name no longer shipped is removed), and the ranked list to
``LEADERBOARD.md``, the learning page's ``leaderboard`` block and, its first lines, the
README's ``leaderboard-top`` block. ``--rank-only`` ranks the cards already in ``OUT`` again
without scoring anything (after a submitted card was added). Submitted cards
(``OUT/submitted/NAME/card.json``, made by ``python -m haptic_gym.score ... --out``) join the
ranking when they are comparable with this run's (same protocol, package version and episodes);
the others are listed below it, to be scored again.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from baselines.reporting import replace_block
from haptic_gym.controllers.policies import PLUG_LAWS
from haptic_gym.score import (
    PROTOCOL,
    board,
    compare,
    load_card,
    resolve,
    score_many,
    write_card,
)
from haptic_gym.sim.laws import pc_names

ROOT = Path(__file__).resolve().parents[1]
#: The v4 performance profiles (:func:`profiles_figure`).
PROFILES_FIGURE = ROOT / "baselines" / "results" / "figures" / "profiles_v4.png"
#: How many of the leaderboard's lines the README shows.
TOP_LINES = 8


def cards_folder(protocol: str) -> Path:
    """Where the shipped cards of ``protocol`` live: ``cards`` for v2 (frozen), else
    ``cards-NAME``."""
    results = ROOT / "baselines" / "results"
    return results / "cards" if protocol == "v2" else results / f"cards-{protocol}"


def board_file(protocol: str) -> Path:
    """The board of ``protocol``: ``LEADERBOARD.md`` for the current one, else
    ``LEADERBOARD-NAME.md``."""
    return ROOT / ("LEADERBOARD.md" if protocol == PROTOCOL else f"LEADERBOARD-{protocol}.md")


#: The runs trained on the ``-v1`` task (``agents/runs-v1/ALGO-seedN``, rows ``ALGO-v1-seedN``):
#: on the boards from protocol v4 on, never on v2's, which is frozen.
V1_RUNS = ROOT / "agents" / "runs-v1"


def shipped_contestants(protocol: str = PROTOCOL) -> list:
    """What the repository ships, as contestants of ``protocol``'s board: the laws, the
    references, the agents (their paths relative to the repository's root, the working
    directory, so that a card names the same source on every clone); from v4 on, the runs
    trained on the ``-v1`` task too (:data:`V1_RUNS`)."""
    contestants = [resolve(f"baseline:{law}") for law in pc_names()]
    # "none" has no damping form of its own: adding no damping is the law itself.
    contestants += [resolve(f"damping-form:{law}") for law in pc_names()
                    if law not in PLUG_LAWS and law != "none"]
    contestants += [resolve("random"), resolve("tuned-constant"), resolve("identify-then-damp")]
    contestants.append(resolve("agents/reference", name="reference"))
    contestants += [resolve(f"agents/runs/{run.name}", name=run.name)
                    for run in sorted((ROOT / "agents" / "runs").iterdir()) if run.is_dir()]
    if protocol != "v2" and V1_RUNS.is_dir():
        contestants += [resolve(f"agents/runs-v1/{run.name}",
                                name=run.name.replace("-seed", "-v1-seed"))
                        for run in sorted(V1_RUNS.iterdir()) if run.is_dir()]
    return contestants


#: The methods the v4 performance profiles draw (the laws of the paper, the classical and the
#: learned ones, the references); every method is on the board.
PROFILE_METHODS = ("none", "zero", "model-free", "model", "identify-then-damp", "ppo", "sac",
                   "tuned-constant", "random")


def profiles_figure(cards: Sequence[dict], path: Path) -> Path:
    """Performance profiles of protocol v4 (Agarwal et al. 2021): per method, the fraction of
    its held-out episodes (pooled over its runs and the aggregated scenarios) whose normalised
    return, ``100 (R - IQM(R_random)) / (IQM(R_tuned) - IQM(R_random))`` per scenario, exceeds
    ``tau``; rliable's profile of the (runs, episodes) matrix, its band a bootstrap over runs
    (none for a one-run method)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from rliable import library as rly
    from rliable import plot_utils

    from haptic_gym.evaluation.statistics import seeded_bootstrap, trimmed_mean
    from haptic_gym.score import get_protocol
    from haptic_gym.score.card import method_of
    from haptic_gym.score.running import load_references

    protocol = get_protocol("v4")
    references = load_references(protocol)
    low = {e: trimmed_mean(np.array([r["return"] for r in references["random"][e]]))
           for e in protocol.aggregate_ids}
    high = {e: trimmed_mean(np.array([r["return"] for r in references["tuned-constant"][e]]))
            for e in protocol.aggregate_ids}
    runs: dict[str, list[np.ndarray]] = {}
    for card in sorted(cards, key=lambda c: c["controller"]["name"]):
        method = method_of(card)
        if method not in PROFILE_METHODS or card["controller"]["name"] == "reference":
            continue
        row = [100 * (e["return"] - low[e["env_id"]]) / (high[e["env_id"]] - low[e["env_id"]])
               for e in card["episodes"] if e["env_id"] in protocol.aggregate_ids]
        runs.setdefault(method, []).append(np.array(row))
    scores = {m: np.stack(rows) for m, rows in runs.items()}
    palette = plt.get_cmap("tab10")
    colours = {m: palette(i % 10) for i, m in enumerate(scores)}
    # The whole range, and the last points below the tuned constant, where the rows crowd.
    ranges = ((np.linspace(-100.0, 110.0, 106), "all episodes"),
              (np.linspace(90.0, 100.5, 106), "near the tuned constant"))
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.2))
    for ax, (taus, title) in zip(axes, ranges, strict=True):
        with seeded_bootstrap():
            profiles, cis = rly.create_performance_profile(scores, taus, reps=500)
        plot_utils.plot_performance_profiles(profiles, taus, performance_profile_cis=cis,
                                             ax=ax, colors=colours,
                                             xlabel="normalised return τ",
                                             ylabel="fraction of episodes > τ",
                                             labelsize="small", ticklabelsize="small")
        ax.set_title(f"Protocol v4, the aggregated ids' held-out episodes: {title}",
                     fontsize="small")
    axes[0].legend(fontsize="x-small", loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.cards", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--protocol", default=PROTOCOL, choices=("v2", "v4"))
    parser.add_argument("--out", type=Path, help="the cards' folder (default: by protocol)")
    parser.add_argument("--leaderboard", type=Path, help="the board (default: by protocol)")
    parser.add_argument("--readme", type=Path,
                        help="rewrite the leaderboard blocks of this README and the docs beside it")
    parser.add_argument("--rank-only", action="store_true",
                        help="rank the shipped cards already in --out, scoring nothing")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    protocol = args.protocol
    out = (args.out or cards_folder(protocol)).resolve()
    board_path = (args.leaderboard or board_file(protocol)).resolve()
    readme = None if args.readme is None else args.readme.resolve()
    if readme is not None and protocol != PROTOCOL:
        parser.error(f"--readme shows the current protocol's board ({PROTOCOL}), not {protocol}")
    os.chdir(ROOT)
    started = time.perf_counter()
    contestants = shipped_contestants(protocol)
    if args.rank_only:
        missing = [c.name for c in contestants if not (out / c.name / "card.json").is_file()]
        if missing:
            parser.error(f"--rank-only: no card in {out} for {', '.join(missing)}")
        cards = [load_card(out / c.name / "card.json") for c in contestants]
    else:
        out.mkdir(parents=True, exist_ok=True)
        cards = score_many(contestants, protocol, workers=args.workers,
                           show_progress=not args.no_progress)
        names = set()
        for contestant, card in zip(contestants, cards, strict=True):
            names.add(contestant.name)
            write_card(card, out / contestant.name)
        for stale in out.iterdir():
            if stale.is_dir() and stale.name not in names and (stale / "card.json").is_file():
                shutil.rmtree(stale)
    ranked, stale_cards = list(cards), []
    for path in sorted((out / "submitted").glob("*/card.json")):
        card = load_card(path)
        try:
            compare([cards[0], card])
        except ValueError as exc:
            stale_cards.append(f"- `{path.parent.name}` is not ranked: {exc}.")
        else:
            ranked.append(card)
    table = board(ranked)
    if stale_cards:
        table += "\n\n" + "\n".join(stale_cards)
    command = ("python -m tools.cards --readme README.md" if protocol == PROTOCOL
               else f"python -m tools.cards --protocol {protocol}")
    folder = out.relative_to(ROOT) if out.is_relative_to(ROOT) else out
    board_path.write_text(
        f"# Leaderboard, protocol {protocol}\n\nRegenerated by `{command}`; each card is "
        f"`{folder}/NAME/card.md`. Score your own controller with `python -m haptic_gym.score` "
        f"(the docs' guide \"Bring your own controller\").\n\n{table}\n")
    if readme is not None:
        replace_block(readme, "leaderboard", table)
        replace_block(readme, "leaderboard-top", board(ranked, top=TOP_LINES) + (
            f"\n\nThe whole list: `LEADERBOARD.md` and the docs' learning page; each card is "
            f"`{folder}/NAME/card.md`."))
    if protocol == "v4":
        profiles_figure([c for c in ranked if c["protocol"]["name"] == "v4"], PROFILES_FIGURE)
    print(table)
    done = "ranked" if args.rank_only else "scored and ranked"
    print(f"{len(cards)} cards {done} in {time.perf_counter() - started:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
