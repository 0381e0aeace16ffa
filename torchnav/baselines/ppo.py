"""PPO (stable-baselines3) on torchnav's native vector environment.

The policy sees the egocentric memory window and the naive planner's action (the observation keys
``window`` and ``naive``). It trains on the environment's dense ``supervised`` reward by default
(the paper's supervised potential, ``(rho(s) - rho(s')) / rho(s0)`` on the true map: each optimal
action earns ``1 / |p*|``), the same privileged signal as the LCS's supervised pool; with the sparse
per-step ``cost`` reward (return ``-C``) PPO learned nothing in 3 minutes (every robot at the cap). stable-baselines3
has its own vector-environment interface; :class:`SB3VecEnv` adapts :class:`NavVectorEnv` (in its
same-step autoreset mode) to it, still stepping all robots as one batch.
"""

from __future__ import annotations

import numpy as np
import torch

from torchnav.baselines.common import Budget

KEYS = ("window", "naive")


def _sb3_vec_env_class():
    # local: gymnasium and stable-baselines3 are optional extras ([baselines])
    from gymnasium import spaces
    from gymnasium.vector import AutoresetMode
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    from torchnav.envs.vector import NavVectorEnv

    class SB3VecEnv(VecEnv):
        """stable-baselines3's ``VecEnv`` over :class:`NavVectorEnv` (observation keys :data:`KEYS`)."""

        def __init__(self, num_envs: int, seed: int, **options):
            self.env = NavVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **options)
            single = self.env.single_observation_space
            obs_space = spaces.Dict({k: single[k] for k in KEYS})
            super().__init__(num_envs, obs_space, self.env.single_action_space)
            self._seed = seed
            self._actions = None
            self.steps = 0

        def _pick(self, obs):
            return {k: obs[k] for k in KEYS}

        def reset(self):
            obs, _ = self.env.reset(seed=self._seed)
            return self._pick(obs)

        def step_async(self, actions):
            self._actions = actions

        def step_wait(self):
            obs, reward, term, trunc, infos = self.env.step(self._actions)
            self.steps += self.num_envs
            dones = term | trunc
            out = [{} for _ in range(self.num_envs)]
            for b in np.flatnonzero(dones):
                out[b]["terminal_observation"] = self._pick(infos["final_obs"][b])
                out[b]["TimeLimit.truncated"] = bool(trunc[b])
            return self._pick(obs), reward.astype(np.float32), dones, out

        def close(self):
            pass

        def get_attr(self, attr_name, indices=None):
            return [getattr(self.env, attr_name)] * len(self._indices(indices))

        def set_attr(self, attr_name, value, indices=None):
            setattr(self.env, attr_name, value)

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [getattr(self.env, method_name)(*args, **kwargs)] * len(self._indices(indices))

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * len(self._indices(indices))

        def _indices(self, indices):
            if indices is None:
                return range(self.num_envs)
            return [indices] if isinstance(indices, int) else indices

    return SB3VecEnv


def train_ppo(domains: list, options: dict, seconds: float, seed: int = 0, num_envs: int = 64, device="cpu",
              n_steps: int = 128, batch_size: int = 1024, learning_rate: float = 3e-4, timesteps: int | None = None,
              reward: str = "supervised", gamma: float = 0.99):
    """Train PPO for about ``seconds`` of wall time (or exactly ``timesteps`` environment steps);
    returns ``(policy, robot steps used)``.

    ``policy(obs) -> [B] actions`` samples PPO's stochastic policy (what PPO optimises) over the
    observation keys :data:`KEYS`, with torch's generator seeded by ``seed`` at its first call; the
    greedy policy (``deterministic=True``) loops: a stateless deterministic policy that turns back and
    forth at some memory window never leaves it (measured: every robot at the cap).
    """
    from stable_baselines3 import PPO  # local: an optional extra ([baselines])
    from stable_baselines3.common.callbacks import BaseCallback

    budget = Budget(seconds)
    env = _sb3_vec_env_class()(num_envs, seed, domains=domains, device=device, reward=reward, **options)

    class Stop(BaseCallback):
        def _on_step(self) -> bool:
            return timesteps is not None or budget.left() > 0

    model = PPO("MultiInputPolicy", env, n_steps=n_steps, batch_size=batch_size, learning_rate=learning_rate,
                seed=seed, device="cpu", verbose=0, gamma=gamma)
    model.learn(total_timesteps=10**12 if timesteps is None else timesteps, callback=Stop())

    gen = torch.Generator().manual_seed(seed)

    def policy(obs):
        with torch.no_grad():
            tensor, _ = model.policy.obs_to_tensor({k: obs[k] for k in KEYS})
            probs = model.policy.get_distribution(tensor).distribution.probs
            return torch.multinomial(probs, 1, generator=gen)[:, 0].numpy()

    return policy, env.steps
