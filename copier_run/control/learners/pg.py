"""The paper's learner: vanilla policy gradient with a linear feature baseline (garage's VPG).

Built on SB3's :class:`OnPolicyAlgorithm`, so it shares SB3's policy, buffer, save/load and
``learn()``; only :meth:`VPG.train` is new. The linear baseline replaces the value network: its
prediction fills the buffer's ``values`` and GAE with lambda = 1 turns them into Monte-Carlo
advantages, A_t = G_t - b(s_t, t).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv


class LinearFeatureBaseline:
    """b(s, t) = w . [clip(s), clip(s)^2, t/100, (t/100)^2, (t/100)^3, 1], ridge-fitted to returns.

    As in garage (after rllab): observations are clipped to [-10, 10]; if the ridge system is
    singular the coefficient is raised tenfold, up to five times.
    """

    def __init__(self, reg_coeff: float = 1e-5):
        self.reg_coeff = reg_coeff
        self.coeffs: np.ndarray | None = None

    @staticmethod
    def features(obs: np.ndarray, t: np.ndarray) -> np.ndarray:
        o = np.clip(obs.reshape(len(obs), -1), -10, 10).astype(np.float64)
        al = (np.asarray(t, dtype=np.float64).reshape(-1, 1)) / 100.0
        return np.concatenate([o, o**2, al, al**2, al**3, np.ones_like(al)], axis=1)

    def fit(self, obs: np.ndarray, t: np.ndarray, returns: np.ndarray) -> None:
        x = self.features(obs, t)
        y = np.asarray(returns, dtype=np.float64).reshape(-1)
        reg = self.reg_coeff
        for _ in range(5):
            a = x.T @ x + reg * np.eye(x.shape[1])
            coeffs = np.linalg.lstsq(a, x.T @ y, rcond=-1)[0]
            if np.all(np.isfinite(coeffs)):
                self.coeffs = coeffs
                return
            reg *= 10

    def predict(self, obs: np.ndarray, t: np.ndarray) -> np.ndarray:
        if self.coeffs is None:
            return np.zeros(len(obs), dtype=np.float64)
        return self.features(obs, t) @ self.coeffs


class EpisodeReturns:
    """Discounted returns of finished episodes, for fitting the baseline on Monte-Carlo targets.

    Rollouts cut episodes; the steps of an unfinished episode wait here until a later rollout
    finishes it. The baseline is fitted only on such complete returns: fitting it on returns that
    contain its own bootstrapped predictions is a feedback loop that diverged on Swimmer (1000-step
    episodes cut every 256 steps: returns of 1e34 within 60 iterations), while fitting only on the
    episodes that happen to end inside one rollout leaves it unfitted for the long ones.
    """

    def __init__(self, gamma: float):
        self.gamma = gamma
        self.pending: dict[int, tuple[list, list, list]] = {}  # env -> (obs, t, rewards) so far

    def add(self, obs: np.ndarray, t: np.ndarray, rewards: np.ndarray, episode_starts: np.ndarray, last_done: np.ndarray):
        """Take a rollout, (T, E, ...) arrays; return (obs, t, returns) of the episodes it finished."""
        T, E = rewards.shape
        out_obs, out_t, out_ret = [], [], []
        for e in range(E):
            po, pt, pr = self.pending.get(e, ([], [], []))
            for s in range(T):
                po.append(obs[s, e])
                pt.append(t[s, e])
                pr.append(rewards[s, e])
                ended = bool(last_done[e]) if s == T - 1 else bool(episode_starts[s + 1, e])
                if ended:
                    g, ret = 0.0, np.empty(len(pr))
                    for k in range(len(pr) - 1, -1, -1):
                        g = pr[k] + self.gamma * g
                        ret[k] = g
                    out_obs += po
                    out_t += pt
                    out_ret.append(ret)
                    po, pt, pr = [], [], []
            self.pending[e] = (po, pt, pr)
        if not out_ret:
            return None
        return np.asarray(out_obs), np.asarray(out_t), np.concatenate(out_ret)


class VPG(OnPolicyAlgorithm):
    """Vanilla policy gradient: one gradient step per batch on -mean(A_t log pi(a_t|s_t)).

    :param policy: policy class or SB3 alias (``"MlpPolicy"``)
    :param env: environment or VecEnv
    :param learning_rate: Adam step size (or schedule)
    :param n_steps: steps per env per update
    :param gamma: discount
    :param ent_coef: entropy bonus weight
    :param max_grad_norm: gradient-norm clip
    :param normalize_advantage: centre and scale advantages over the batch (garage's center_adv)
    :param baseline_reg: ridge coefficient of the linear feature baseline
    """

    policy_aliases = {"MlpPolicy": ActorCriticPolicy}

    def __init__(
        self,
        policy: str | type[ActorCriticPolicy],
        env: VecEnv | str,
        learning_rate: float = 1e-2,
        n_steps: int = 256,
        gamma: float = 0.99,
        ent_coef: float = 0.0,
        max_grad_norm: float = 10.0,
        normalize_advantage: bool = True,
        baseline_reg: float = 1e-5,
        policy_kwargs: dict[str, Any] | None = None,
        seed: int | None = None,
        device: str = "cpu",
        verbose: int = 0,
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=1.0,  # Monte-Carlo returns minus the baseline
            ent_coef=ent_coef,
            vf_coef=0.0,  # no value network is trained
            max_grad_norm=max_grad_norm,
            use_sde=False,
            sde_sample_freq=-1,
            policy_kwargs=policy_kwargs,
            seed=seed,
            device=device,
            verbose=verbose,
            _init_setup_model=False,
            supported_action_spaces=(spaces.Box, spaces.Discrete),
        )
        self.normalize_advantage = normalize_advantage
        self.baseline = LinearFeatureBaseline(baseline_reg)
        self._step_in_episode: np.ndarray | None = None
        self.episodes: EpisodeReturns | None = None  # unfinished episodes awaiting their returns
        if _init_setup_model:
            self._setup_model()

    # -- the baseline in place of a value network -------------------------------------------
    def rollout_values(self, obs: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Baseline prediction for a batch of (view) observations at episode steps t."""
        return self.baseline.predict(obs, t)

    def after_rollout(self, obs: np.ndarray, t: np.ndarray, rewards: np.ndarray, episode_starts: np.ndarray, last_done: np.ndarray) -> None:
        """Refit the baseline on the episodes this batch finished (Monte-Carlo returns), for the next batch.

        As garage does, the fit follows the advantage computation. ``obs`` and ``t`` are flat
        (T * E, ...); ``rewards`` (un-bootstrapped) and ``episode_starts`` are (T, E).
        """
        T, E = rewards.shape
        if self.episodes is None:
            self.episodes = EpisodeReturns(self.gamma)
        done = self.episodes.add(obs.reshape(T, E, -1), t.reshape(T, E), rewards, episode_starts, last_done)
        if done is not None:
            self.baseline.fit(*done)

    def _setup_learn(self, total_timesteps, callback=None, reset_num_timesteps=True, tb_log_name="run", progress_bar=False):
        if reset_num_timesteps or self._last_obs is None:  # SB3 resets the envs: episodes restart
            self._step_in_episode = None
            self.episodes = None
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def collect_rollouts(
        self, env: VecEnv, callback: BaseCallback, rollout_buffer: RolloutBuffer, n_rollout_steps: int
    ) -> bool:
        """SB3's collection with the baseline in place of the value net, so plain ``learn()`` works.

        SB3's loop runs unchanged; a callback records each step's episode index t and the time-limit
        truncations, and afterwards values, truncation bootstraps and advantages are redone with the
        baseline. (The co-training runner collects in batch instead, see ``rollout.py``.)
        """
        if self._step_in_episode is None:
            self._step_in_episode = np.zeros(env.num_envs, dtype=np.int64)
        steps, t_hist, truncations = self._step_in_episode, [], []
        user = callback

        class _Track(BaseCallback):
            def _on_step(self) -> bool:
                t_hist.append(steps.copy())
                for i, (done, info) in enumerate(zip(self.locals["dones"], self.locals["infos"])):
                    if done and info.get("TimeLimit.truncated", False) and info.get("terminal_observation") is not None:
                        truncations.append((len(t_hist) - 1, i, info["terminal_observation"], steps[i] + 1))
                steps[:] = np.where(self.locals["dones"], 0, steps + 1)
                return user.on_step()

            def update_child_locals(self, locals_: dict) -> None:
                user.update_locals(locals_)

            def _on_rollout_start(self) -> None:
                user.on_rollout_start()

            def _on_rollout_end(self) -> None:
                user.on_rollout_end()

        tracker = _Track()
        tracker.init_callback(self)
        if not super().collect_rollouts(env, tracker, rollout_buffer, n_rollout_steps):
            return False
        raw_rewards = rollout_buffer.rewards.copy()
        for step, i, final_obs, t_final in truncations:  # SB3 bootstrapped with the value head
            with th.no_grad():
                head = self.policy.predict_values(self.policy.obs_to_tensor(final_obs)[0]).item()
            base = self.rollout_values(np.asarray(final_obs)[None], np.array([t_final]))[0]
            raw_rewards[step, i] -= self.gamma * head
            rollout_buffer.rewards[step, i] += self.gamma * (base - head)
        obs = rollout_buffer.observations.reshape(-1, *rollout_buffer.obs_shape)
        t = np.stack(t_hist).reshape(-1)
        rollout_buffer.values[:] = self.rollout_values(obs, t).reshape(rollout_buffer.values.shape)
        last_values = th.as_tensor(self.rollout_values(self._last_obs, steps))
        rollout_buffer.compute_returns_and_advantage(last_values, self._last_episode_starts)
        self.after_rollout(obs, t, raw_rewards, rollout_buffer.episode_starts, self._last_episode_starts)
        return True

    def train(self) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        data = next(self.rollout_buffer.get(batch_size=None))
        actions = data.actions
        if isinstance(self.action_space, spaces.Discrete):
            actions = actions.long().flatten()
        _, log_prob, entropy = self.policy.evaluate_actions(data.observations, actions)
        adv = data.advantages
        if self.normalize_advantage and len(adv) > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        pg_loss = -(adv * log_prob).mean()
        entropy_loss = -th.mean(entropy) if entropy is not None else -th.mean(-log_prob)
        loss = pg_loss + self.ent_coef * entropy_loss
        self.policy.optimizer.zero_grad()  # also adds the auxiliary CoPiEr loss, see aux.py
        loss.backward()
        th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
        self.policy.optimizer.step()
        self._n_updates += 1
        self.logger.record("train/n_updates", self._n_updates)
        self.logger.record("train/policy_gradient_loss", pg_loss.item())
        self.logger.record("train/entropy_loss", entropy_loss.item())
