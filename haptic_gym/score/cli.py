"""``python -m haptic_gym.score``: the command line (the package docstring gives its usage)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from haptic_gym.score.card import leaderboard, load_card, markdown_card, write_card
from haptic_gym.score.contestants import resolve
from haptic_gym.score.protocol import PROTOCOL, get_protocol
from haptic_gym.score.running import compute_references, references_path, score
from haptic_gym.score.teleop import (
    TELEOP_CARD_FORMAT,
    TELEOP_PROTOCOLS,
    markdown_teleop_card,
    score_teleop,
    teleop_contestant,
    teleop_leaderboard,
    write_teleop_card,
)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m haptic_gym.score", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("policy", nargs="?", help="what to score (the kinds above)")
    parser.add_argument("--env-kwargs", default="{}",
                        help="the controller's env options as JSON, e.g. '{\"history\": 4}'")
    parser.add_argument("--name", help="the controller's name on the card")
    parser.add_argument("--protocol", default=PROTOCOL,
                        help=f"default {PROTOCOL}; v3 is the teleoperation ids' protocol")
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
            if args.protocol in TELEOP_PROTOCOLS:
                raise ValueError(f"--write-references is for the one-port protocols; "
                                 f"{args.protocol} plays its references with each card")
            protocol = get_protocol(args.protocol)
            record = compute_references(protocol, show_progress=not args.no_progress)
            path = references_path(protocol.name)
            path.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
            print(f"wrote {path} in {record['seconds']} s", file=sys.stderr)
            return 0
        if args.compare:
            raw = [json.loads((p / "card.json" if p.is_dir() else p).read_text())
                   for p in args.compare]
            if all(c.get("format") == TELEOP_CARD_FORMAT for c in raw):
                print(teleop_leaderboard(raw))
            else:
                print(leaderboard([load_card(p) for p in args.compare]))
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
        if args.protocol in TELEOP_PROTOCOLS:
            protocol = TELEOP_PROTOCOLS[args.protocol]
            card = score_teleop(teleop_contestant(args.policy, env_kwargs, args.name, protocol),
                                protocol)
            if args.out is not None:
                write_teleop_card(card, args.out)
            print(markdown_teleop_card(card))
            print(f"scored in {time.perf_counter() - started:.0f} s", file=sys.stderr)
            return 0
        protocol = get_protocol(args.protocol)
        card = score(resolve(args.policy, env_kwargs, args.name), protocol,
                     workers=args.workers, show_progress=not args.no_progress)
        if args.out is not None:
            write_card(card, args.out)
        print(markdown_card(card))
        print(f"scored in {time.perf_counter() - started:.0f} s", file=sys.stderr)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0

