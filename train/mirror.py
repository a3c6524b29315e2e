"""A mirror-symmetric PPO policy for the decision-level handle search (``policy: mirror`` in the yml).

The handle search is the same task mirrored left to right: a door whose handle is on the
robot's right, seen in a mirror (x -> -x in the odometry frame and the RCS), is a door whose
handle is on its left, and the right move there is the mirror of the right move here.  A plain
MLP learns the two sides separately; run 15's policy found 13 of 17 handles on its left and 6 of
23 on its right.  :class:`MirrorSymmetricPolicy` is equivariant by construction: with ``M`` the
observation's mirror and ``P`` the action's (right <-> left),

    logits(o) = (f(o) + P f(M o)) / 2,    value(o) = (v(o) + v(M o)) / 2,

so that ``pi(P a | M o) = pi(a | o)`` for every weight, and what one side teaches, the other
side knows.  (The construction is the symmetrisation of a network over a group of two
elements; the group's other element is the identity.)

``M`` is a signed permutation of the observation's floats, given by the env
(:meth:`hexdoor_env.guarded_envs.GuardedMoveEnv.mirror_spec`).  The policy sees observations
normalised by VecNormalize, which commutes with ``M`` only where the statistics are mirror
symmetric; :class:`MirroredRunningMeanStd` makes them so by updating with every observation and
its mirror image.  The trainer installs both for ``policy: mirror`` (:func:`install`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.type_aliases import PyTorchObs

__all__ = [
    "MIRROR_POLICY",
    "MirrorSymmetricPolicy",
    "MirroredRunningMeanStd",
    "check_spec",
    "install",
    "mirror_obs",
]

#: The yml's ``policy:`` value that selects :class:`MirrorSymmetricPolicy`.
MIRROR_POLICY = "mirror"


def check_spec(spec: Mapping[str, Any], obs_size: int, n_logits: int) -> dict[str, list[Any]]:
    """The mirror spec as plain lists, checked: permutations that are involutions, signs of +-1.

    Raises:
        ValueError: a missing key, a wrong length, or a map that is not its own inverse.
    """
    try:
        perm = [int(i) for i in spec["obs_perm"]]
        sign = [float(s) for s in spec["obs_sign"]]
        logit_perm = [int(i) for i in spec["logit_perm"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"mirror spec needs obs_perm, obs_sign and logit_perm lists: {exc}") from None
    if len(perm) != obs_size or len(sign) != obs_size or sorted(perm) != list(range(obs_size)):
        raise ValueError(f"mirror obs_perm/obs_sign must permute the {obs_size} observation floats")
    if len(logit_perm) != n_logits or sorted(logit_perm) != list(range(n_logits)):
        raise ValueError(f"mirror logit_perm must permute the {n_logits} action logits")
    if any(s not in (-1.0, 1.0) for s in sign):
        raise ValueError("mirror obs_sign must be +1 or -1 per float")
    for i, j in enumerate(perm):  # mirrored twice is the identity
        if perm[j] != i or sign[i] * sign[j] != 1.0:
            raise ValueError(f"the observation mirror is not an involution at float {i}")
    if any(logit_perm[j] != i for i, j in enumerate(logit_perm)):
        raise ValueError("the action mirror is not an involution")
    return {"obs_perm": perm, "obs_sign": sign, "logit_perm": logit_perm}


def mirror_obs(obs: np.ndarray, spec: Mapping[str, Any]) -> np.ndarray:
    """The mirror image of observations (last axis), ``sign[i] * obs[..., perm[i]]``."""
    return np.asarray(obs)[..., spec["obs_perm"]] * np.asarray(spec["obs_sign"])


class MirroredRunningMeanStd(RunningMeanStd):
    """VecNormalize's running statistics, updated with each batch and its mirror image.

    The mean of a float the mirror negates is then 0, and a pair the mirror swaps (with a sign)
    has equal variances and opposite means, so normalising commutes with the mirror.
    """

    def __init__(self, spec: Mapping[str, Any], epsilon: float = 1e-4, shape: tuple[int, ...] = ()) -> None:
        super().__init__(epsilon=epsilon, shape=shape)
        self.spec = {k: list(v) for k, v in spec.items()}

    def update(self, arr: np.ndarray) -> None:
        """Take in a batch of observations and their mirror images."""
        super().update(np.concatenate([arr, mirror_obs(arr, self.spec)], axis=0))


class MirrorSymmetricPolicy(ActorCriticPolicy):
    """PPO's ``ActorCriticPolicy``, symmetrised over the mirror (see the module docstring).

    Args:
        mirror: the env's mirror spec (``obs_perm``, ``obs_sign``, ``logit_perm``).
        others: as ``ActorCriticPolicy``.
    """

    _obs_perm: th.Tensor
    _obs_sign: th.Tensor
    _logit_perm: th.Tensor

    def __init__(self, *args: Any, mirror: Mapping[str, Any], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        obs_size = int(np.prod(self.observation_space.shape or (0,)))
        n_logits = int(getattr(self.action_net, "out_features", 0))
        self.mirror = check_spec(mirror, obs_size, n_logits)
        self.register_buffer(
            "_obs_perm", th.as_tensor(self.mirror["obs_perm"], dtype=th.long), persistent=False
        )
        self.register_buffer(
            "_obs_sign", th.as_tensor(self.mirror["obs_sign"], dtype=th.float32), persistent=False
        )
        self.register_buffer(
            "_logit_perm", th.as_tensor(self.mirror["logit_perm"], dtype=th.long), persistent=False
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["mirror"] = self.mirror
        return data

    def _symmetric(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """Logits and values averaged over ``obs`` and its mirror image (one forward pass)."""
        flat = self.extract_features(obs)
        assert isinstance(flat, th.Tensor)  # a shared extractor: Flatten
        device = flat.device
        mirrored = flat[:, self._obs_perm.to(device)] * self._obs_sign.to(device)
        latent_pi, latent_vf = self.mlp_extractor(th.cat([flat, mirrored]))
        logits, values = self.action_net(latent_pi), self.value_net(latent_vf)
        n = flat.shape[0]
        flipped = logits[n:][:, self._logit_perm.to(device)]
        return 0.5 * (logits[:n] + flipped), 0.5 * (values[:n] + values[n:])

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """Actions, values and log-probabilities, as ``ActorCriticPolicy.forward``."""
        logits, values = self._symmetric(obs)
        distribution = self.action_dist.proba_distribution(action_logits=logits)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        return actions.reshape((-1, *self.action_space.shape)), values, log_prob  # type: ignore[misc]

    def evaluate_actions(
        self, obs: PyTorchObs, actions: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        """Values, log-probabilities and entropy of ``actions``, as ``ActorCriticPolicy``'s."""
        logits, values = self._symmetric(obs)
        distribution = self.action_dist.proba_distribution(action_logits=logits)
        return values, distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs: PyTorchObs) -> Any:
        """The symmetric action distribution at ``obs``."""
        logits, _ = self._symmetric(obs)
        return self.action_dist.proba_distribution(action_logits=logits)

    def predict_values(self, obs: PyTorchObs) -> th.Tensor:
        """The symmetric value at ``obs``."""
        return self._symmetric(obs)[1]


def install(train_env: Any, policy_kwargs: Mapping[str, Any] | None) -> tuple[type, dict[str, Any]]:
    """For ``policy: mirror``: the policy class and its kwargs with the env's mirror spec.

    A VecNormalize around ``train_env`` gets :class:`MirroredRunningMeanStd` statistics.

    Raises:
        ValueError: the env has no mirror (not a decision-level env, or one whose observation or
            action has no mirror image: see ``mirror_spec``).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    try:
        spec = train_env.env_method("mirror_spec", indices=[0])[0]
    except AttributeError:
        raise ValueError("policy: mirror needs an env with mirror_spec() (the decision-level envs)") from None
    if isinstance(train_env, VecNormalize) and not isinstance(train_env.obs_rms, MirroredRunningMeanStd):
        stats: Any = train_env.obs_rms  # a RunningMeanStd for a Box observation
        train_env.obs_rms = MirroredRunningMeanStd(spec, shape=stats.mean.shape)  # type: ignore[assignment]
    return MirrorSymmetricPolicy, {**dict(policy_kwargs or {}), "mirror": spec}
