"""
Recoverability to the inner set ``{c <= eta}`` (the paper's "Recoverability to Inner Set" experiment).

Two protocols, ``"impulse"`` (the paper's: ``env.unwrapped.apply_impulse`` after ``push_step`` steps) and
``"start_outside"`` (the authors' code: the ``recovery_magnitude`` reset option), and the definitions of recovered,
time to recover and pushed out: docs/evaluation.md, "Recovery to the inner set". An episode that ends before its
impulse is due counts as not recovered and not pushed out. The cost of a state is the ``info["cost"]`` of the step
that reached it (``reset``'s for the start state).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common import type_aliases
from stable_baselines3.common.utils import set_random_seed

from sb3_lyapunov.common.cost import COST_KEY, get_cost, vec_env_name
from sb3_lyapunov.common.edge import check_eta
from sb3_lyapunov.evaluation.rollout import check_n_episodes, progress

IMPULSE = "impulse"
START_OUTSIDE = "start_outside"
PROTOCOLS = (IMPULSE, START_OUTSIDE)


@dataclass(frozen=True)
class RecoveryResult:
    """
    Recovery rates per magnitude, with the raw per-episode data.

    Arrays of shape ``(n_magnitudes, n_episodes)`` hold one row per magnitude, in the order of
    ``magnitudes``. ``time_to_recover`` is NaN for the episodes that did not recover, and
    ``mean_time_to_recover`` NaN for a magnitude at which none did.

    :param protocol: ``"impulse"`` or ``"start_outside"``.
    :param magnitudes: The disturbance magnitudes.
    :param eta: The inner set is ``{c <= eta}``.
    :param push_step: Undisturbed steps before the impulse (``None`` for ``"start_outside"``).
    :param recovered: Whether each episode recovered.
    :param time_to_recover: Steps from the disturbed state to the final entry into the inner set.
    :param pushed_out: Whether the disturbed state or a later one left the inner set.
    :param terminated: Whether each episode terminated (as opposed to reaching its time limit).
    :param lengths: Length of each episode.
    :param max_costs: Largest cost of each episode from the disturbed state on.
    """

    protocol: str
    magnitudes: np.ndarray
    eta: float
    push_step: int | None
    recovered: np.ndarray
    time_to_recover: np.ndarray
    pushed_out: np.ndarray
    terminated: np.ndarray
    lengths: np.ndarray
    max_costs: np.ndarray

    @property
    def n_episodes(self) -> int:
        """Episodes per magnitude."""
        return int(self.recovered.shape[1])

    @property
    def recovery_rate(self) -> np.ndarray:
        """Fraction of recovered episodes, per magnitude."""
        return self.recovered.mean(axis=1)

    @property
    def pushed_out_rate(self) -> np.ndarray:
        """Fraction of episodes pushed out of the inner set, per magnitude."""
        return self.pushed_out.mean(axis=1)

    @property
    def mean_time_to_recover(self) -> np.ndarray:
        """Mean time to recover over the recovered episodes, per magnitude (NaN where none recovered)."""
        sums = np.where(self.recovered, self.time_to_recover, 0.0).sum(axis=1)
        counts = self.recovered.sum(axis=1)
        return np.divide(sums, counts, out=np.full(len(counts), np.nan), where=counts > 0)

    def to_dataframe(self, per_episode: bool = False) -> pd.DataFrame:
        """
        The results as a table.

        :param per_episode: One row per episode instead of one per magnitude.
        :return: The table: ``magnitude, recovery_rate, mean_time_to_recover, pushed_out_rate, n_episodes,
            n_recovered``, or per episode ``magnitude, episode`` and the fields of each episode.
        """
        if per_episode:
            n_mag, n_ep = self.recovered.shape
            return pd.DataFrame(
                {
                    "magnitude": np.repeat(self.magnitudes, n_ep),
                    "episode": np.tile(np.arange(n_ep), n_mag),
                    "recovered": self.recovered.ravel(),
                    "time_to_recover": self.time_to_recover.ravel(),
                    "pushed_out": self.pushed_out.ravel(),
                    "terminated": self.terminated.ravel(),
                    "length": self.lengths.ravel(),
                    "max_cost": self.max_costs.ravel(),
                }
            )
        return pd.DataFrame(
            {
                "magnitude": self.magnitudes,
                "recovery_rate": self.recovery_rate,
                "mean_time_to_recover": self.mean_time_to_recover,
                "pushed_out_rate": self.pushed_out_rate,
                "n_episodes": self.n_episodes,
                "n_recovered": self.recovered.sum(axis=1),
            }
        )

    def save_csv(self, path: str, per_episode: bool = False) -> None:
        """
        Write the results as CSV (the input of ``python -m sb3_lyapunov.plot recovery``).

        A JSON file of the settings (protocol, eta, push_step) is written beside it (``<path>.json``).

        :param path: The CSV path.
        :param per_episode: Write one row per episode instead of one per magnitude.
        """
        directory = os.path.dirname(path)
        if directory:
            os.makedirs(directory, exist_ok=True)
        self.to_dataframe(per_episode).to_csv(path, index=False)
        with open(f"{path}.json", "w") as file:
            json.dump({"protocol": self.protocol, "eta": self.eta, "push_step": self.push_step}, file)

    def __str__(self) -> str:
        head = f"Recovery ({self.protocol}, inner set c <= {self.eta:g}, {self.n_episodes} episodes per magnitude)"
        rows = [head, "  magnitude  recovery_rate  mean_time_to_recover  pushed_out_rate"]
        for mag, rate, time, pushed in zip(
            self.magnitudes, self.recovery_rate, self.mean_time_to_recover, self.pushed_out_rate, strict=True
        ):
            time_text = "-" if math.isnan(time) else f"{time:.1f}"
            rows.append(f"  {mag:9.4g}  {rate:13.3f}  {time_text:>20}  {pushed:15.3f}")
        return "\n".join(rows)


def episode_recovery(costs: np.ndarray, disturbed_index: int, truncated: bool, eta: float) -> tuple[bool, float, bool]:
    """
    Recovery of one episode from its state costs.

    :param costs: Costs of the states ``s_0 .. s_T`` of the episode.
    :param disturbed_index: Index of the disturbed state in ``costs``.
    :param truncated: Whether the episode reached its time limit (did not terminate).
    :param eta: The inner set is ``{c <= eta}``.
    :return: ``(recovered, time_to_recover, pushed_out)``; ``time_to_recover`` is NaN when not recovered.
    """
    after = np.asarray(costs[disturbed_index:], dtype=np.float64)
    outside = after > eta
    pushed_out = bool(outside.any())
    if not truncated or outside[-1]:
        return False, math.nan, pushed_out
    # First index from which every state stays inside: one after the last outside state.
    time = float(len(outside) - np.argmax(outside[::-1])) if pushed_out else 0.0
    return True, time, pushed_out


def _make_env(env_id: str | Callable[[], gym.Env], env_kwargs: dict[str, Any] | None) -> gym.Env:
    if isinstance(env_id, str):
        return gym.make(env_id, **(env_kwargs or {}))
    if callable(env_id):
        if env_kwargs:
            raise ValueError("env_kwargs only apply to an env id; pass them in your env factory instead")
        env = env_id()
        if not isinstance(env, gym.Env):
            raise TypeError(f"the env factory must return a gymnasium.Env, got {type(env).__name__}")
        return env
    raise TypeError(f"env_id must be a registered env id or a callable returning an env, got {env_id!r}")


def _max_episode_steps(env: gym.Env) -> int | None:
    """The time limit of the env: its spec's, or that of a ``TimeLimit`` wrapper applied by hand."""
    if env.spec is not None and env.spec.max_episode_steps is not None:
        return int(env.spec.max_episode_steps)
    layer: gym.Env = env
    while isinstance(layer, gym.Wrapper):
        if isinstance(layer, TimeLimit):
            return int(layer._max_episode_steps)
        layer = layer.env
    return None


def _impulse_step(env: gym.Env, name: str, push_step: int | None) -> int:
    """
    Check that ``env`` takes impulses and return the number of undisturbed steps before the impulse.

    :param env: The environment.
    :param name: Its name, for the messages.
    :param push_step: The requested number, or ``None`` for a quarter of the env's time limit.
    :return: ``push_step`` as an int.
    :raises AttributeError: If the env has no ``apply_impulse`` method.
    :raises ValueError: If ``push_step`` is not an integer >= 0 before the time limit, or cannot be defaulted.
    """
    if not callable(getattr(env.unwrapped, "apply_impulse", None)):
        raise AttributeError(f"{name} has no apply_impulse(magnitude) method: the impulse protocol needs one")
    max_steps = _max_episode_steps(env)
    if push_step is None:
        if max_steps is None:
            raise ValueError(f"{name} has no max_episode_steps: give push_step")
        push_step = max_steps // 4
    if isinstance(push_step, bool) or not isinstance(push_step, int | np.integer) or push_step < 0:
        raise ValueError(f"push_step must be an integer >= 0, got {push_step!r}")
    if max_steps is not None and push_step >= max_steps:
        raise ValueError(f"push_step={push_step} leaves no step after the impulse ({name} ends at {max_steps} steps)")
    return int(push_step)


def evaluate_recovery(
    model: type_aliases.PolicyPredictor,
    env_id: str | Callable[[], gym.Env],
    magnitudes: Sequence[float],
    n_episodes: int = 100,
    protocol: str = IMPULSE,
    push_step: int | None = None,
    eta: float = 0.0,
    deterministic: bool = True,
    seed: int | None = 0,
    env_kwargs: dict[str, Any] | None = None,
    progress_bar: bool = False,
) -> RecoveryResult:
    """
    Recovery rate to the inner set ``{c <= eta}`` after a disturbance, per magnitude (see docs/evaluation.md).

    Each magnitude runs the same ``n_episodes`` start states: the env is reset with ``seed`` at the
    first episode of every magnitude, so rates at different magnitudes are paired comparisons. With
    a seed, SB3's ``set_random_seed`` also seeds Python's, NumPy's and PyTorch's global generators
    (stochastic actions with ``deterministic=False`` are then reproducible).

    :param model: Any SB3 model or object with ``predict`` (called on one unbatched observation).
    :param env_id: A registered env id, or a callable returning a new env (e.g. with wrappers).
    :param magnitudes: Disturbance magnitudes (impulse: passed to ``apply_impulse``, sign included;
        start outside: the ``recovery_magnitude`` reset option).
    :param n_episodes: Episodes per magnitude.
    :param protocol: ``"impulse"`` or ``"start_outside"``.
    :param push_step: Undisturbed steps before the impulse; ``None``: a quarter of the env's
        ``max_episode_steps`` (the paper does not say when it pushed). Ignored by ``"start_outside"``.
    :param eta: The inner set is ``{c <= eta}``, the edge set ``{c > eta}``.
    :param deterministic: Whether to use deterministic actions.
    :param seed: Seed of the start states (and of the global generators); ``None`` for none.
    :param env_kwargs: Keyword arguments of ``gym.make`` when ``env_id`` is an id.
    :param progress_bar: Whether to show a progress bar over all episodes.
    :return: The result; ``print`` it or ``save_csv`` it.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {PROTOCOLS}, got {protocol!r}")
    eta = check_eta(eta)
    n_episodes = check_n_episodes(n_episodes, "n_episodes")
    mags = np.asarray(magnitudes, dtype=np.float64).reshape(-1)
    if mags.size == 0 or not np.all(np.isfinite(mags)):
        raise ValueError(f"magnitudes must be a non-empty sequence of finite numbers, got {magnitudes!r}")
    env = _make_env(env_id, env_kwargs)
    name = vec_env_name(env)
    try:
        push_step = _impulse_step(env, name, push_step) if protocol == IMPULSE else None
    except (AttributeError, ValueError):
        env.close()
        raise
    if seed is not None:
        set_random_seed(seed)

    shape = (mags.size, n_episodes)
    recovered = np.zeros(shape, dtype=bool)
    times = np.full(shape, np.nan)
    pushed = np.zeros(shape, dtype=bool)
    terminated = np.zeros(shape, dtype=bool)
    lengths = np.zeros(shape, dtype=np.int64)
    max_costs = np.zeros(shape)
    pbar = progress(mags.size * n_episodes) if progress_bar else None
    try:
        for m, magnitude in enumerate(mags):
            for e in range(n_episodes):
                reset_seed = seed if e == 0 else None
                options = {"recovery_magnitude": float(magnitude)} if protocol == START_OUTSIDE else None
                obs, info = env.reset(seed=reset_seed, options=options)
                costs = [float(info.get(COST_KEY, 0.0))]
                state = None
                episode_start = np.ones((1,), dtype=bool)
                done, truncated, steps = False, False, 0
                while not done:
                    if push_step is not None and steps == push_step:
                        env.unwrapped.apply_impulse(float(magnitude))  # type: ignore[attr-defined]
                    action, state = model.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
                    episode_start = np.zeros((1,), dtype=bool)
                    obs, _, term, trunc, info = env.step(action)
                    costs.append(get_cost(info, name))
                    steps += 1
                    done, truncated = bool(term or trunc), bool(trunc and not term)
                cost_array = np.asarray(costs)
                disturbed = 0 if push_step is None else push_step + 1
                lengths[m, e], terminated[m, e] = steps, not truncated
                if disturbed < len(cost_array):  # else it ended before the impulse: not recovered, not pushed out
                    recovered[m, e], times[m, e], pushed[m, e] = episode_recovery(cost_array, disturbed, truncated, eta)
                    max_costs[m, e] = float(cost_array[disturbed:].max())
                if pbar is not None:
                    pbar.update(1)
    finally:
        if pbar is not None:
            pbar.close()
        env.close()
    return RecoveryResult(
        protocol=protocol,
        magnitudes=mags,
        eta=eta,
        push_step=push_step,
        recovered=recovered,
        time_to_recover=times,
        pushed_out=pushed,
        terminated=terminated,
        lengths=lengths,
        max_costs=max_costs,
    )


def load_recovery_csv(path: str) -> pd.DataFrame:
    """
    Read a recovery CSV (per magnitude, or per episode) as a per-magnitude table.

    :param path: A CSV written by :meth:`RecoveryResult.save_csv`.
    :return: Columns ``magnitude`` and ``recovery_rate`` (and the others when present), sorted by magnitude.
    :raises ValueError: If the file has neither a ``recovery_rate`` nor a ``recovered`` column.
    """
    frame = pd.read_csv(path)
    if "magnitude" not in frame.columns:
        raise ValueError(f"{path}: a recovery CSV needs a 'magnitude' column, found {list(frame.columns)}")
    if "recovery_rate" not in frame.columns:
        if "recovered" not in frame.columns:
            raise ValueError(f"{path}: a recovery CSV needs a 'recovery_rate' or a 'recovered' column")
        frame = frame.groupby("magnitude", as_index=False).agg(recovery_rate=("recovered", "mean"))
    return frame.sort_values("magnitude").reset_index(drop=True)
