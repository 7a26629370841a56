"""``python -m haptic_gym.score``: the command line (the package docstring gives its usage)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from haptic_gym.score.protocol import PROTOCOL
from haptic_gym.score.scoring import scoring_of_cards, scoring_of_protocol


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m haptic_gym.score", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy", nargs="?", help="what to score (the kinds above)")
    parser.add_argument("--env-kwargs", default="{}",
                        help="the controller's env options as JSON, e.g. '{\"history\": 4}'")
    parser.add_argument("--name", help="the controller's name on the card")
    parser.add_argument("--protocol", default=PROTOCOL,
                        help=f"default {PROTOCOL}; each task's protocols are its own (v1, v2: "
                             f"contact; v3: teleoperation)")
    parser.add_argument("--out", type=Path, help="write card.json and card.md here")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--compare", nargs="+", type=Path, metavar="CARD",
                        help="rank these cards (refused unless comparable)")
    parser.add_argument("--write-references", action="store_true",
                        help="play the protocol's references (random, the tuned constant) and "
                             "write its shipped file, which every card then reads")
    args = parser.parse_args(argv)
    try:
        if args.write_references:
            scoring, protocol = scoring_of_protocol(args.protocol)
            if scoring.write_references is None:
                raise ValueError(f"protocol {args.protocol} ships no references file: each of "
                                 f"its cards plays its references")
            started = time.perf_counter()
            path = scoring.write_references(protocol, not args.no_progress)
            print(f"wrote {path} in {time.perf_counter() - started:.0f} s", file=sys.stderr)
            return 0
        if args.compare:
            raw = [json.loads((p / "card.json" if p.is_dir() else p).read_text())
                   for p in args.compare]
            print(scoring_of_cards(raw).leaderboard(args.compare))
            return 0
        if args.policy is None:
            parser.error("give a POLICY to score, or --compare CARD ...")
        if args.workers < 1:
            raise ValueError(f"--workers must be at least 1, got {args.workers}")
        try:
            env_kwargs = json.loads(args.env_kwargs)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--env-kwargs is not JSON: {exc}") from exc
        if not isinstance(env_kwargs, dict):
            raise ValueError("--env-kwargs must be a JSON object")
        started = time.perf_counter()
        scoring, protocol = scoring_of_protocol(args.protocol)
        card = scoring.score(args.policy, env_kwargs, args.name, protocol, args.workers,
                             not args.no_progress)
        if args.out is not None:
            scoring.write_card(card, args.out)
        print(scoring.markdown(card))
        print(f"scored in {time.perf_counter() - started:.0f} s", file=sys.stderr)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0

