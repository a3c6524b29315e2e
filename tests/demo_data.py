"""Tiny expert datasets and direct roll-outs shared by tests/test_demos.py and tests/test_bc.py."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

ENV_ID = "HexDoorLocateHandle-v0"
DATASET_ID = "hexdoor/locate-handle/expert-v0"
SUITE = "paper"
SEEDS = (5000, 5001)
HORIZON = 60  # steps: 1.2 s of simulated time per episode, a few seconds of wall time for both


def record_tiny(root: Path | None, *, horizon: int = HORIZON, **kwargs: Any) -> dict[str, Any]:
    """Two expert episodes of ``ENV_ID`` (seeds ``SEEDS``) under ``root`` (None: MINARI_DATASETS_PATH)."""
    from train.demos import record_demos

    return record_demos(
        ENV_ID, SUITE, len(SEEDS), SEEDS[0], 1, root, max_steps=horizon, progress=False, **kwargs
    )


def direct_rollout(seed: int, horizon: int = HORIZON, env_id: str = ENV_ID) -> dict[str, np.ndarray]:
    """The expert's episode without Minari: as eval/harness.py runs it (warm start included)."""
    import gymnasium as gym

    from hexdoor_env.scenario import SUITES
    from policies.expert import ExpertPolicy
    from policies.expert_warm_start import warm_start

    env = gym.make(env_id, scenario_distribution=SUITES[SUITE], max_episode_steps=horizon)
    try:
        policy = ExpertPolicy()
        policy.reset()
        obs, _ = env.reset(seed=seed)
        warm_start(policy, env.unwrapped, obs)
        observations, actions, rewards, terms, truncs = [obs], [], [], [], []
        while True:
            action = policy.act(obs)
            obs, reward, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            rewards.append(reward)
            terms.append(terminated)
            truncs.append(truncated)
            if terminated or truncated:
                break
    finally:
        env.close()
    return {
        "observations": np.asarray(observations),
        "actions": np.asarray(actions),
        "rewards": np.asarray(rewards, dtype=np.float64),
        "terminations": np.asarray(terms, dtype=bool),
        "truncations": np.asarray(truncs, dtype=bool),
    }
