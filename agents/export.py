"""Export a trained policy to a plain-NumPy callable for a real 2 kHz servo loop.

    python -m agents.export RUN_DIR [--out PATH.npz] [--bench]

The exported file holds the observation normalisation and the actor's layers; loading it needs
NumPy only (:class:`NumpyPolicy`), and it gives SB3's deterministic action to 1e-5. ``--bench``
measures the per-call latency side by side with the SB3 policy's ``predict`` in one run (the
goal: at most 25 us, 5% of a 0.5 ms servo period).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from haptic_gym.controllers.numpy_policy import NumpyPolicy

__all__ = ["NumpyPolicy", "export_agent"]

def _linear_stack(module, final_activation: str = "identity") -> list:
    """``[(W, b, act)]`` of a torch Sequential of Linear and Tanh/ReLU modules."""
    import torch.nn as nn

    layers: list = []
    for m in module:
        if isinstance(m, nn.Linear):
            layers.append([m.weight.detach().cpu().numpy(), m.bias.detach().cpu().numpy(),
                           "identity"])
        elif isinstance(m, nn.Tanh):
            layers[-1][2] = "tanh"
        elif isinstance(m, nn.ReLU):
            layers[-1][2] = "relu"
        else:
            raise ValueError(f"cannot export layer {m!r}")
    if layers and final_activation != "identity":
        layers[-1][2] = final_activation
    return [tuple(layer) for layer in layers]


def export_agent(agent) -> NumpyPolicy:
    """The deterministic actor of a :class:`agents.policy.SavedAgent` as a :class:`NumpyPolicy`."""
    algo, policy = agent.meta["algo"], agent.model.policy
    if algo == "ppo":
        layers = _linear_stack(policy.mlp_extractor.policy_net)
        layers += _linear_stack([policy.action_net])
        squash = "clip"
    elif algo in ("sac", "tqc"):  # TQC's actor is SAC's
        layers = _linear_stack(policy.actor.latent_pi)
        layers += _linear_stack([policy.actor.mu])
        squash = "tanh"
    elif algo == "td3":
        mu = list(policy.actor.mu)
        layers = _linear_stack(mu[:-1], final_activation="tanh")
        squash = "clip"
    else:
        # A recurrent policy carries its LSTM state: it runs through SB3 (SavedAgent).
        raise ValueError(f"cannot export algorithm {algo!r} to the NumPy MLP")
    return NumpyPolicy(layers, squash, agent.obs_mean, agent.obs_var, agent.clip_obs,
                       agent.epsilon)


def latency(call, obs: np.ndarray, repeats: int = 5000) -> float:
    """Median per-call time [s] of ``call(obs)`` over ``repeats`` calls in batches of 100."""
    call(obs)
    times = []
    for _ in range(repeats // 100):
        start = time.perf_counter()
        for _ in range(100):
            call(obs)
        times.append((time.perf_counter() - start) / 100)
    return float(np.median(times))


def main(argv: Sequence[str] | None = None) -> int:
    from agents.policy import AgentLoadError, load_agent

    parser = argparse.ArgumentParser(prog="python -m agents.export", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="run folder of a trained agent")
    parser.add_argument("--out", type=Path, help="output .npz (default RUN/policy_numpy.npz)")
    parser.add_argument("--bench", action="store_true", help="measure per-call latency")
    parser.add_argument("--readme", type=Path, help="with --bench, also replace the README's "
                                                    "latency block")
    args = parser.parse_args(argv)
    try:
        agent = load_agent(args.run)
    except AgentLoadError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    policy = export_agent(agent)
    out = args.out or (args.run / "policy_numpy.npz")
    policy.save(out)
    print(out)
    if args.bench:
        import torch

        torch.set_num_threads(1)
        dim = agent.model.observation_space.shape[0]
        obs = np.zeros(dim, dtype=np.float32)
        t_numpy = latency(policy, obs)
        t_sb3 = latency(lambda o: agent.predict(o, deterministic=True), obs, repeats=2000)
        text = (f"NumPy policy: {t_numpy * 1e6:.1f} µs per call; SB3 `predict`: "
                f"{t_sb3 * 1e6:.1f} µs per call (ratio {t_sb3 / t_numpy:.1f}); budget: 25 µs, "
                f"5% of the 500 µs servo period.")
        print(text)
        if args.readme:
            from baselines.reporting import replace_block

            replace_block(args.readme, "latency", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
