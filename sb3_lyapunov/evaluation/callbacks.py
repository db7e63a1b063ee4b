"""Training callbacks: safety-aware evaluation and a periodic UUB certificate, for any SB3 algorithm."""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, sync_envs_normalization

from sb3_lyapunov.common.edge import check_eta
from sb3_lyapunov.evaluation.certificate import LyapunovFn, UUBCertificate, certify_uub, resolve_lyapunov_fn
from sb3_lyapunov.evaluation.rollout import collect_episodes
from sb3_lyapunov.evaluation.safety import SafetyEvalResult


class SafetyEvalCallback(EvalCallback):
    """
    SB3's ``EvalCallback`` that also evaluates the safety cost and violations (docs/evaluation.md).

    Beside SB3's keys and arrays it logs ``eval/mean_ep_cost`` and ``eval/mean_ep_violations``, adds ``costs`` and
    ``violations`` (per-episode sums, shape ``(n_evaluations, n_eval_episodes)``) to ``evaluations.npz``, and saves
    ``best_safe_model.zip``: the best mean return among the evaluations whose mean episode cost is at most
    ``cost_limit`` (``callback_on_new_best_safe`` fires then). :class:`StopTrainingOnSafeReward` as
    ``callback_after_eval`` stops training on a safety criterion.

    :param eval_env: The evaluation environment (it must report ``info["cost"]``); a gymnasium env
        without SB3's ``Monitor`` is wrapped in one.
    :param callback_on_new_best: Callback triggered on a new best mean reward.
    :param callback_on_new_best_safe: Callback triggered on a new best safe model.
    :param callback_after_eval: Callback triggered after every evaluation.
    :param n_eval_episodes: Episodes per evaluation.
    :param eval_freq: Evaluate every ``eval_freq`` calls of the callback.
    :param log_path: Folder of ``evaluations.npz``.
    :param best_model_save_path: Folder of ``best_model.zip`` and ``best_safe_model.zip``.
    :param cost_limit: Largest mean episode cost of a "safe" evaluation.
    :param deterministic: Whether to evaluate with deterministic actions.
    :param render: Whether to render during evaluation.
    :param verbose: Verbosity level.
    :param warn: Whether to warn when a VecEnv eval env has no ``Monitor``.
    """

    def __init__(
        self,
        eval_env: gym.Env | VecEnv,
        callback_on_new_best: BaseCallback | None = None,
        callback_on_new_best_safe: BaseCallback | None = None,
        callback_after_eval: BaseCallback | None = None,
        n_eval_episodes: int = 5,
        eval_freq: int = 10000,
        log_path: str | None = None,
        best_model_save_path: str | None = None,
        cost_limit: float = 0.0,
        deterministic: bool = True,
        render: bool = False,
        verbose: int = 1,
        warn: bool = True,
    ) -> None:
        if isinstance(eval_env, gym.Env) and not is_wrapped(eval_env, Monitor):
            eval_env = Monitor(eval_env)  # SB3 would put a bare env in a DummyVecEnv without one
        super().__init__(
            eval_env,
            callback_on_new_best=callback_on_new_best,
            callback_after_eval=callback_after_eval,
            n_eval_episodes=n_eval_episodes,
            eval_freq=eval_freq,
            log_path=log_path,
            best_model_save_path=best_model_save_path,
            deterministic=deterministic,
            render=render,
            verbose=verbose,
            warn=warn,
        )
        cost_limit = float(cost_limit)
        if not np.isfinite(cost_limit) or cost_limit < 0.0:
            raise ValueError(f"cost_limit must be a finite number >= 0, got {cost_limit}")
        self.cost_limit = cost_limit
        self.callback_on_new_best_safe = callback_on_new_best_safe
        if self.callback_on_new_best_safe is not None:
            self.callback_on_new_best_safe.parent = self
        self.evaluations_costs: list[list[float]] = []
        self.evaluations_violations: list[list[int]] = []
        self.best_safe_mean_reward = -np.inf
        self.last_mean_cost = np.inf
        self.last_mean_violations = np.inf
        self.last_result: SafetyEvalResult | None = None

    def _init_callback(self) -> None:
        super()._init_callback()
        if self.callback_on_new_best_safe is not None:
            self.callback_on_new_best_safe.init_callback(self.model)

    def _on_step(self) -> bool:
        if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
            return True
        if self.model.get_vec_normalize_env() is not None:
            try:
                sync_envs_normalization(self.training_env, self.eval_env)
            except AttributeError as e:
                raise AssertionError("Training and eval env are not wrapped the same way (VecNormalize)") from e

        episodes = collect_episodes(
            self.model, self.eval_env, self.n_eval_episodes, self.deterministic, render=self.render, warn=self.warn
        )
        result = SafetyEvalResult.from_episodes(episodes)
        self.last_result = result
        successes = [bool(ep.is_success) for ep in episodes if ep.is_success is not None]

        if self.log_path is not None:
            self.evaluations_timesteps.append(self.num_timesteps)
            self.evaluations_results.append(result.episode_returns.tolist())
            self.evaluations_length.append(result.episode_lengths.tolist())
            self.evaluations_costs.append(result.episode_costs.tolist())
            self.evaluations_violations.append(result.episode_violations.tolist())
            extra: dict[str, list[list[bool]]] = {}
            if successes:
                self.evaluations_successes.append(successes)
                extra["successes"] = self.evaluations_successes
            np.savez(
                self.log_path,
                timesteps=self.evaluations_timesteps,
                results=self.evaluations_results,
                ep_lengths=self.evaluations_length,
                costs=self.evaluations_costs,
                violations=self.evaluations_violations,
                **extra,  # type: ignore[arg-type]
            )

        self.last_mean_reward = result.mean_return
        self.last_mean_cost = result.mean_cost
        self.last_mean_violations = result.mean_violations
        if self.verbose >= 1:
            print(
                f"Eval num_timesteps={self.num_timesteps}, episode_reward={result.mean_return:.2f} +/- {result.std_return:.2f}"
            )
            print(f"Episode length: {result.mean_length:.2f} +/- {result.std_length:.2f}")
            print(f"Episode cost: {result.mean_cost:.3f} +/- {result.std_cost:.3f}, violations: {result.mean_violations:.2f}")
        self.logger.record("eval/mean_reward", result.mean_return)
        self.logger.record("eval/mean_ep_length", result.mean_length)
        self.logger.record("eval/mean_ep_cost", result.mean_cost)
        self.logger.record("eval/mean_ep_violations", result.mean_violations)
        if successes:
            self.logger.record("eval/success_rate", float(np.mean(successes)))
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)

        continue_training = True
        if result.mean_return > self.best_mean_reward:
            if self.verbose >= 1:
                print("New best mean reward!")
            if self.best_model_save_path is not None:
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
            self.best_mean_reward = result.mean_return
            if self.callback_on_new_best is not None:
                continue_training = self.callback_on_new_best.on_step()
        if result.mean_cost <= self.cost_limit and result.mean_return > self.best_safe_mean_reward:
            if self.verbose >= 1:
                print(f"New best safe mean reward (mean cost {result.mean_cost:.3f} <= {self.cost_limit:g})!")
            if self.best_model_save_path is not None:
                self.model.save(os.path.join(self.best_model_save_path, "best_safe_model"))
            self.best_safe_mean_reward = result.mean_return
            if self.callback_on_new_best_safe is not None:
                continue_training = self.callback_on_new_best_safe.on_step() and continue_training
        if self.callback is not None:
            continue_training = continue_training and self._on_event()
        return continue_training


class StopTrainingOnSafeReward(BaseCallback):
    """
    Stop training once an evaluation is both good and safe (use it as ``callback_after_eval``).

    Training stops after the first evaluation of the parent :class:`SafetyEvalCallback` whose mean return is at least
    ``reward_threshold`` and whose mean episode cost at most ``cost_limit`` (and mean violations ``max_violations``).

    :param reward_threshold: Smallest mean return to stop at.
    :param cost_limit: Largest mean episode cost to stop at; ``None``: the parent's ``cost_limit``.
    :param max_violations: Largest mean number of violations to stop at; ``None``: no condition.
    :param verbose: Verbosity level.
    """

    parent: SafetyEvalCallback

    def __init__(
        self, reward_threshold: float, cost_limit: float | None = None, max_violations: float | None = None, verbose: int = 0
    ) -> None:
        super().__init__(verbose=verbose)
        self.reward_threshold = float(reward_threshold)
        self.cost_limit = cost_limit
        self.max_violations = max_violations

    def _on_step(self) -> bool:
        if not isinstance(self.parent, SafetyEvalCallback):
            raise TypeError("StopTrainingOnSafeReward must be the callback_after_eval of a SafetyEvalCallback")
        limit = self.parent.cost_limit if self.cost_limit is None else self.cost_limit
        good = self.parent.last_mean_reward >= self.reward_threshold
        safe = self.parent.last_mean_cost <= limit
        if self.max_violations is not None:
            safe = safe and self.parent.last_mean_violations <= self.max_violations
        if good and safe:
            if self.verbose >= 1:
                print(
                    f"Stopping training: mean reward {self.parent.last_mean_reward:.2f} >= {self.reward_threshold} "
                    f"with mean cost {self.parent.last_mean_cost:.3f} <= {limit}"
                )
            return False
        return True


class UUBCertificateCallback(BaseCallback):
    """
    Check Theorem 1 (:func:`~sb3_lyapunov.evaluation.certificate.certify_uub`) every ``eval_freq`` calls.

    It logs ``uub/decrease_margin`` (left minus right side of the decrease condition; < 0 when it holds),
    ``uub/decrease_margin_high`` (upper end of its interval), ``uub/decrease_lhs``, ``uub/decrease_rhs``,
    ``uub/last_edge_instant``, ``uub/n_edge_states``, ``uub/alpha1``, ``uub/alpha2``, ``uub/cost_bound``,
    ``uub/max_expected_cost`` and ``uub/holds`` (1 or 0), and keeps every certificate in ``certificates`` (with the
    timesteps in ``timesteps``).

    :param eval_env: The environment to sample episodes from (it must report ``info["cost"]``).
    :param eval_freq: Certify every ``eval_freq`` calls of the callback.
    :param n_episodes: Episodes per certificate.
    :param eta: Edge threshold.
    :param alpha3: Decrease rate; ``None`` reads ``model.alpha3``.
    :param lyapunov_fn: ``observations -> values``; ``None`` uses ``model.lyapunov_value``.
    :param deterministic: Whether to sample with deterministic actions.
    :param confidence: Confidence level of the intervals.
    :param n_bootstrap: Number of bootstrap resamples.
    :param min_edge_samples: Fewest edge states for a verdict.
    :param seed: Seed of the bootstrap.
    :param verbose: Verbosity level (1 prints each report).
    """

    def __init__(
        self,
        eval_env: gym.Env | VecEnv,
        eval_freq: int = 10000,
        n_episodes: int = 10,
        eta: float = 0.0,
        alpha3: float | None = None,
        lyapunov_fn: LyapunovFn | None = None,
        deterministic: bool = True,
        confidence: float = 0.95,
        n_bootstrap: int = 500,
        min_edge_samples: int = 10,
        seed: int | None = 0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        if not isinstance(eval_env, VecEnv):
            eval_env = DummyVecEnv([lambda: eval_env])  # type: ignore[list-item, return-value]
        self.eval_env = eval_env
        self.eval_freq = int(eval_freq)
        self.n_episodes = n_episodes
        self.eta = check_eta(eta)
        self.alpha3 = alpha3
        self.lyapunov_fn = lyapunov_fn
        self.deterministic = deterministic
        self.confidence = confidence
        self.n_bootstrap = n_bootstrap
        self.min_edge_samples = min_edge_samples
        self.seed = seed
        self.certificates: list[UUBCertificate] = []
        self.timesteps: list[int] = []

    def _init_callback(self) -> None:
        # Fail at the start of training, not at the first certificate, when there is no Lyapunov function.
        resolve_lyapunov_fn(self.model, self.lyapunov_fn)

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            if self.model.get_vec_normalize_env() is not None:
                sync_envs_normalization(self.training_env, self.eval_env)
            cert = certify_uub(
                self.model,
                self.eval_env,
                n_episodes=self.n_episodes,
                eta=self.eta,
                alpha3=self.alpha3,
                lyapunov_fn=self.lyapunov_fn,
                deterministic=self.deterministic,
                confidence=self.confidence,
                n_bootstrap=self.n_bootstrap,
                min_edge_samples=self.min_edge_samples,
                seed=self.seed,
            )
            self.certificates.append(cert)
            self.timesteps.append(self.num_timesteps)
            self.logger.record("uub/decrease_margin", cert.decrease_margin.estimate)
            self.logger.record("uub/decrease_margin_high", cert.decrease_margin.high)
            self.logger.record("uub/decrease_lhs", cert.decrease_lhs.estimate)
            self.logger.record("uub/decrease_rhs", cert.decrease_rhs.estimate)
            self.logger.record("uub/last_edge_instant", cert.last_edge_instant.estimate)
            self.logger.record("uub/n_edge_states", cert.n_edge_states)
            if cert.alpha1 is not None and cert.alpha2 is not None:
                self.logger.record("uub/alpha1", cert.alpha1.estimate)
                self.logger.record("uub/alpha2", cert.alpha2.estimate)
            if cert.cost_bound is not None:
                self.logger.record("uub/cost_bound", cert.cost_bound.estimate)
            self.logger.record("uub/max_expected_cost", cert.max_expected_cost.estimate)
            self.logger.record("uub/holds", int(cert.holds))
            if self.verbose >= 1:
                print(cert.report())
        return True
