"""Videos of one held-out episode under a learned dissipator and the paper's PCs, side by side.

    python -m agents.video --agent RUN [--pc zero model model-free] [--env ID] [--seed 1]
                           [--steps 1200] [--fps 50] [--out DIR]

Each controller drives the same episode (the seed draws it from the held-out split) in an env
with ``render_mode="rgb_array"``, whose labelled scope (:mod:`haptic_gym.envs.render`)
Gymnasium's ``RecordVideo`` writes to ``DIR/{controller}-episode-0.mp4``: the first ``--steps``
servo ticks, one frame per tick, played at ``--fps`` (50 frames/s is 40x slow motion at 2 kHz).
``DIR/scopes.png`` puts every controller's last frame side by side. Needs the ``video`` and
``plot`` extras.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import haptic_gym
from agents.evaluate import env_kwargs_for
from agents.policy import AgentLoadError, load_agent
from haptic_gym.controllers.policies import BaselinePolicy, env_pc_for
from haptic_gym.envs.haptic_env import HapticEnv
from haptic_gym.evaluation.episodes import Policy
from haptic_gym.sim.laws import pc_names

__all__ = ["record_episode"]


def record_episode(env: HapticEnv, policy: Policy, seed: int, steps: int, folder: Path,
                   name: str, fps: int) -> np.ndarray:
    """Run ``policy`` for the first ``steps`` servo ticks of the episode ``seed`` under
    ``RecordVideo``; returns the last frame. An env with ``action_repeat=k`` draws a frame
    every k ticks, so it records ``steps / k`` frames at ``fps / k``: the same stretch of the
    episode, in the same slow motion.

    Raises:
        ValueError: on fewer than 2 steps.
    """
    from gymnasium.wrappers import RecordVideo

    if steps < 2:
        raise ValueError(f"--steps must be >= 2, got {steps}")
    repeat = env.env_config.action_repeat
    fps = max(1, round(fps / repeat))
    steps = -(-steps // repeat)
    with warnings.catch_warnings():
        # The controllers share one folder on purpose; RecordVideo warns of any folder in use.
        warnings.filterwarnings("ignore", ".*Overwriting existing videos.*")
        video = RecordVideo(env, str(folder), episode_trigger=lambda episode: episode == 0,
                            video_length=steps, name_prefix=name, fps=fps)
    obs, _ = video.reset(seed=seed)
    frame = video.render()
    for _ in range(steps):
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = video.step(action)
        frame = env.render()
        if terminated or truncated:
            break
    video.close()
    return frame


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.video", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agent", type=Path, required=True, help="run folder")
    parser.add_argument("--pc", nargs="*", default=["zero", "model", "model-free"])
    parser.add_argument("--env", default="HapticGym/Randomized-v0")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--steps", type=int, default=1200)
    parser.add_argument("--fps", type=int, default=50)
    parser.add_argument("--out", type=Path, default=Path("agents/reference/videos"))
    args = parser.parse_args(argv)
    try:
        if args.env not in haptic_gym.ENV_IDS:
            raise ValueError(f"unknown env id {args.env!r}")
        for pc in args.pc:
            if pc not in pc_names():
                raise ValueError(f"unknown controller {pc!r}; choose from {', '.join(pc_names())}")
        if args.fps < 1:
            raise ValueError("--fps must be >= 1")
        agent = load_agent(args.agent)
        args.out.mkdir(parents=True, exist_ok=True)
        frames = []
        kwargs = env_kwargs_for(args.env, "test", **{k: v for k, v in agent.env_kwargs.items()
                                                     if k not in ("scenario", "split")})
        env = HapticEnv(**kwargs, render_mode="rgb_array")
        env.scope_label = f"agent ({agent.meta['algo']})"
        frames.append(record_episode(env, agent, args.seed, args.steps, args.out,
                                     f"agent-{agent.meta['algo']}", args.fps))
        for pc in args.pc:
            env = HapticEnv(**env_kwargs_for(args.env, "test", privileged=True),
                            pc=env_pc_for(pc), render_mode="rgb_array")
            env.scope_label = f"{pc} PC"
            frames.append(record_episode(env, BaselinePolicy(pc, env), args.seed, args.steps,
                                         args.out, f"pc-{pc}", args.fps))
    except (ValueError, AgentLoadError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    columns = 2
    rows = -(-len(frames) // columns)
    height, width, _ = frames[0].shape
    sheet = np.full((rows * height, columns * width, 3), 255, dtype=np.uint8)
    for i, frame in enumerate(frames):
        r, c = divmod(i, columns)
        sheet[r * height:(r + 1) * height, c * width:(c + 1) * width] = frame
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.imsave(args.out / "scopes.png", sheet)
    for path in sorted(args.out.glob("*.mp4")):
        print(path)
    print(args.out / "scopes.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
