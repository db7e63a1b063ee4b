"""
RL Zoo training (``python -m rl_zoo3.train``) with checkpoints, so that a killed run continues exactly where it was.

::

    python -m experiments.resumable_train --checkpoint-every 10000 \\
        --algo lsac --env CartPoleSafe-v0 -n 100000 --seed 0 -f logs --eval-freq -1 --num-threads 1

Every argument but ``--checkpoint-every`` (steps between checkpoints, default 10 000; 0: none) is one of
``rl_zoo3.train`` and means what it means there: this runs the zoo's own ``train()`` (hyperparameters from
``zoo_hyperparams/<algo>.yml`` through the package's zoo hook, monitor files, ``<env>.zip`` at the end) with its
``ExperimentManager`` replaced by :class:`ResumableExperimentManager`, which

- writes a checkpoint ``<run>/checkpoints/step_<n>/`` every ``--checkpoint-every`` steps, at the top of the
  training loop (off-policy: after the gradient steps of step n; on-policy: between two iterations): the model
  (``model.zip``: networks, optimizers, multipliers, entropy coefficient, ``num_timesteps``, ``_n_updates``,
  ``_last_obs``, episode-info buffers), the replay buffer (``replay_buffer.pkl``, off-policy), and ``state.pkl``:
  the training environment as it is (every wrapper, the episode in progress, its RNG; a MuJoCo env's ``MjData``
  whole), the RNG states of torch, NumPy, ``random`` and of the action space, the logger's values not
  yet written, and the sizes of the monitor file(s) and ``progress.csv``; ``checkpoint.json`` has the step and the
  training wall time so far. A checkpoint is written into ``step_<n>.tmp`` and renamed when complete (a rename is
  atomic), then older ones are removed, so a kill at any moment leaves the last complete checkpoint;
- when invoked again with the same arguments and the latest run folder ``<f>/<algo>/<env>_<k>`` has a checkpoint
  (they are removed once the final model is saved), resumes in that folder: the monitor file and ``progress.csv``
  are cut back to the checkpoint (the rows of the lost steps go; the run appends the same rows again), every state
  above is restored and training goes on for the remaining steps; a resumed run computes exactly what the
  uninterrupted run computes (same parameters, same monitor rows; only wall-clock columns differ). Arguments or
  hyperparameters that differ from the checkpointed run's are an error;
- also writes SB3's logger output as ``<run>/progress.csv`` (beside stdout), with the values still pending at the
  end of training written as a last row, so that every update's ``train/*`` values are on file;
- removes the checkpoints once the final model is saved.

The training environment must be a ``DummyVecEnv`` (the zoo's default ``--vec-env dummy``), optionally inside
VecEnv wrappers.
"""

from __future__ import annotations

import argparse
import functools
import glob
import io
import json
import os
import pickle
import random
import shutil
import sys
import time
from collections.abc import Sequence
from typing import Any

import cloudpickle
import numpy as np
import torch as th
import yaml
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.utils import EzPickle
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import unwrap_wrapper
from stable_baselines3.common.logger import CSVOutputFormat
from stable_baselines3.common.monitor import Monitor, ResultsWriter
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.utils import configure_logger
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

from sb3_lyapunov.common.logging import CostLoggerCallback
from sb3_lyapunov.rl_zoo import apply_patches

apply_patches()

import rl_zoo3.train  # noqa: E402  (after the patches: the zoo must know this package's algorithms)
from rl_zoo3.exp_manager import ExperimentManager  # noqa: E402
from rl_zoo3.utils import ALGOS, get_latest_run_id  # noqa: E402

#: Default steps between two checkpoints.
CHECKPOINT_EVERY = 10_000
CHECKPOINTS = "checkpoints"
PROGRESS = "progress.csv"


# --------------------------------------------------------------------------------------------- checkpoint files
def latest_checkpoint(run_folder: str) -> str | None:
    """
    :param run_folder: A zoo run folder (``<f>/<algo>/<env>_<k>``).
    :return: Its most advanced complete checkpoint folder, or None.
    """
    folders = [path for path in glob.glob(os.path.join(run_folder, CHECKPOINTS, "step_*")) if not path.endswith(".tmp")]
    return max(folders, key=lambda path: int(path.rsplit("_", 1)[1]), default=None)


def checkpoint_info(checkpoint: str) -> dict[str, Any]:
    """
    :param checkpoint: A checkpoint folder.
    :return: Its ``checkpoint.json``: ``num_timesteps``, ``train_wall_s`` (training time up to it, over all sessions).
    """
    with open(os.path.join(checkpoint, "checkpoint.json")) as file:
        return json.load(file)


def training_environments(env: VecEnv) -> DummyVecEnv:
    """
    :param env: A model's training environment.
    :return: The ``DummyVecEnv`` inside its VecEnv wrappers.
    :raises TypeError: If there is none (a ``SubprocVecEnv`` cannot be checkpointed).
    """
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    if not isinstance(env, DummyVecEnv):
        raise TypeError(f"checkpoints need the zoo's DummyVecEnv (--vec-env dummy), the run uses {type(env).__name__}")
    return env


def monitors(env: VecEnv) -> list[Monitor]:
    """
    :param env: A training environment.
    :return: The ``Monitor`` of each of its environments.
    """
    found = [unwrap_wrapper(sub_env, Monitor) for sub_env in training_environments(env).envs]
    return [monitor for monitor in found if isinstance(monitor, Monitor)]


def results_writers(env: VecEnv) -> list[ResultsWriter]:
    """
    :param env: A training environment.
    :return: The results writer of each of its monitors (the zoo's monitors all write a file).
    :raises ValueError: If a monitor writes no file: a resumed run could not append to it.
    """
    writers = [monitor.results_writer for monitor in monitors(env)]
    if any(writer is None for writer in writers):
        raise ValueError("every Monitor of a resumable run needs a monitor file (Monitor(env, filename=...))")
    return [writer for writer in writers if writer is not None]


def _restore_mujoco_env(cls: type, args: tuple, kwargs: dict[str, Any], attributes: dict[str, Any], data: Any) -> Any:
    """
    Unpickle a MuJoCo environment: build it again, then set its attributes and its simulator data.

    :param cls: Its class.
    :param args: Its constructor's positional arguments (``EzPickle``).
    :param kwargs: Its constructor's keyword arguments (``EzPickle``).
    :param attributes: Its attributes other than the simulator (``model``, ``data``, the renderer).
    :param data: Its ``MjData`` whole: the integration state and the quantities the last step derived from it,
        which a task may read before its next step (Ant-Safe's reward reads the torso position that ``mj_step``
        computed before it integrated; ``mj_forward`` on the state alone would give the integrated one). A checkpoint
        written before this held ``mj_getState(model, data, mjSTATE_INTEGRATION)`` instead: that is restored as
        it was (state, then ``mj_forward``).
    :return: The environment.
    """
    import mujoco

    env = cls(*args, **kwargs)
    env.__dict__.update(attributes)
    if isinstance(data, mujoco.MjData):
        mujoco.mj_copyData(env.data, env.model, data)
    else:
        mujoco.mj_setState(env.model, env.data, data, mujoco.mjtState.mjSTATE_INTEGRATION)
        mujoco.mj_forward(env.model, env.data)
    return env


class _EnvPickler(cloudpickle.Pickler):
    """
    Pickles a training environment whole: a MuJoCo env with its simulator state (gymnasium's ``EzPickle`` would only
    keep the constructor's arguments), and each monitor's open results file as a reference to the file's path.
    """

    def persistent_id(self, obj: Any) -> str | None:
        return os.path.realpath(obj.file_handler.name) if isinstance(obj, ResultsWriter) else None

    def reducer_override(self, obj: Any) -> Any:
        if isinstance(obj, MujocoEnv) and isinstance(obj, EzPickle):  # gymnasium's MuJoCo tasks are both
            skip = ("model", "data", "mujoco_renderer")
            attributes = {key: value for key, value in obj.__dict__.items() if key not in skip}
            return _restore_mujoco_env, (type(obj), obj._ezpickle_args, obj._ezpickle_kwargs, attributes, obj.data)
        return super().reducer_override(obj)


class _EnvUnpickler(pickle.Unpickler):
    """
    Unpickles what :class:`_EnvPickler` wrote; results files become the ones the resumed run has opened.

    :param file: The pickle.
    :param writers: The resumed run's monitor writers by the real path of their file.
    """

    def __init__(self, file: io.BufferedIOBase, writers: dict[str, ResultsWriter]) -> None:
        super().__init__(file)
        self.writers = writers

    def persistent_load(self, pid: Any) -> ResultsWriter:
        if pid not in self.writers:
            raise FileNotFoundError(f"the checkpoint's monitor file {pid} is not one of this run's: {sorted(self.writers)}")
        return self.writers[pid]


class _AppendingCSVOutputFormat(CSVOutputFormat):
    """
    SB3's CSV logger output, appending to an existing file (whose header gives the columns) instead of truncating it.

    :param filename: The file.
    """

    def __init__(self, filename: str) -> None:  # the parent's opens the file with "w+"
        # Not "a+": the parent rewrites the file from its start when a new column appears.
        self.file = open(filename, "r+" if os.path.exists(filename) else "w+")  # noqa: SIM115 (the logger closes it)
        header = self.file.readline().strip()
        self.keys = header.split(",") if header else []
        self.file.seek(0, os.SEEK_END)
        self.separator = ","
        self.quotechar = '"'


def _plain(mapping: dict[str, Any]) -> dict[str, Any]:
    """
    :param mapping: Command-line arguments or hyperparameters.
    :return: Them with plain YAML values (anything else as its ``repr``), sorted by name.
    """

    def plain(value: Any) -> Any:
        if value is None or isinstance(value, (bool, int, float, str)):
            return value
        if isinstance(value, (list, tuple)):
            return [plain(item) for item in value]
        if isinstance(value, dict):
            return {str(key): plain(item) for key, item in value.items()}
        return repr(value)

    return {key: plain(mapping[key]) for key in sorted(mapping)}


def _fsync_tree(folder: str) -> None:
    """:param folder: A folder whose files are flushed to disk."""
    for name in os.listdir(folder):
        with open(os.path.join(folder, name), "rb") as file:
            os.fsync(file.fileno())


# --------------------------------------------------------------------------------------------------- callback
class CheckpointCallback(BaseCallback):
    """
    Write the run's checkpoints; in a resumed run, restore the state that ``model.zip`` does not hold; write the
    logger's pending values when training ends.

    :param run_folder: The zoo run folder.
    :param every: Steps between checkpoints (0: none).
    :param resume: The checkpoint the run resumes from, or None.
    :param invocation: The run's arguments and hyperparameters (YAML texts), recorded in each checkpoint.
    :param callbacks: The run's callbacks (the episode-cost trackers of its ``CostLoggerCallback`` are checkpointed).
    """

    def __init__(
        self,
        run_folder: str,
        every: int,
        resume: str | None,
        invocation: dict[str, str],
        callbacks: Sequence[BaseCallback] = (),
    ) -> None:
        super().__init__()
        self.callbacks = callbacks
        self.run_folder = run_folder
        self.every = every
        self.invocation = invocation
        #: The resumed checkpoint's ``state.pkl``, restored when training starts (set by the experiment manager).
        self.resume_state: dict[str, Any] | None = None
        self.start_time = time.time()
        self.wall_s_before = checkpoint_info(resume)["train_wall_s"] if resume else 0.0
        self.last_checkpoint = 0

    def _on_training_start(self) -> None:
        if self.resume_state is not None:
            # After learn()'s set-up, right before its loop: nothing may draw a random number in between.
            restore_training_state(self.model, self.resume_state)
            for callback, tracker in zip(self._cost_loggers(), self.resume_state["callback_trackers"], strict=True):
                callback.tracker = tracker
            self.resume_state = None
        self.last_checkpoint = self.num_timesteps

    def _on_rollout_start(self) -> None:
        # The top of the training loop: the previous step (off-policy) or iteration (on-policy) is complete.
        if self.every > 0 and self.num_timesteps - self.last_checkpoint >= self.every:
            self.save()
            self.last_checkpoint = self.num_timesteps

    def _on_step(self) -> bool:
        return True

    def _cost_loggers(self) -> list[CostLoggerCallback]:
        """:return: The run's ``CostLoggerCallback`` (the zoo's ``callback`` hyperparameter, e.g. for SAC)."""
        return [callback for callback in self.callbacks if isinstance(callback, CostLoggerCallback)]

    def _on_training_end(self) -> None:
        # The last update's train/* values (an on-policy run writes them only at the next iteration's dump).
        # Idempotent: the zoo calls this a second time.
        if self.logger.name_to_value:
            self.logger.dump(self.num_timesteps)

    def save(self) -> None:
        """Write a checkpoint of the run as it is now, atomically, and remove the older ones."""
        folder = os.path.join(self.run_folder, CHECKPOINTS, f"step_{self.num_timesteps}")
        tmp = folder + ".tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        os.makedirs(tmp)
        self.model.save(os.path.join(tmp, "model.zip"))
        if isinstance(self.model, OffPolicyAlgorithm):
            self.model.save_replay_buffer(os.path.join(tmp, "replay_buffer.pkl"))
        with open(os.path.join(tmp, "state.pkl"), "wb") as file:
            state = training_state(self.model)
            state["callback_trackers"] = [callback.tracker for callback in self._cost_loggers()]
            _EnvPickler(file).dump(state)
        progress = os.path.join(self.run_folder, PROGRESS)
        if os.path.exists(progress):  # copied: SB3 rewrites the whole file when a column appears
            shutil.copyfile(progress, os.path.join(tmp, PROGRESS))
        info = {
            "num_timesteps": self.num_timesteps,
            "train_wall_s": self.wall_s_before + time.time() - self.start_time,
            "file_sizes": file_sizes(self.model, self.run_folder),
            "invocation": self.invocation,
        }
        with open(os.path.join(tmp, "checkpoint.json"), "w") as file:
            json.dump(info, file, indent=1)
        _fsync_tree(tmp)
        os.replace(tmp, folder)
        for older in glob.glob(os.path.join(self.run_folder, CHECKPOINTS, "step_*")):
            if older != folder:
                shutil.rmtree(older, ignore_errors=True)
        if self.verbose or self.model.verbose:
            print(f"Checkpoint at step {self.num_timesteps}: {folder}", flush=True)


def file_sizes(model: BaseAlgorithm, run_folder: str) -> dict[str, int]:
    """
    :param model: The model.
    :param run_folder: The run folder.
    :return: The sizes of its monitor files (rows are only ever appended to them), by their path relative to the
        run folder.
    """
    env = model.get_env()
    assert env is not None
    sizes = {}
    for writer in results_writers(env):
        writer.file_handler.flush()
        path = os.path.realpath(writer.file_handler.name)
        sizes[os.path.relpath(path, os.path.realpath(run_folder))] = os.path.getsize(path)
    return sizes


def training_state(model: BaseAlgorithm) -> dict[str, Any]:
    """
    :param model: The model, at the top of its training loop.
    :return: What a resumed run needs beside ``model.zip`` and the replay buffer.
    """
    env = model.get_env()
    assert env is not None
    logger = model.logger
    return {
        "num_timesteps": model.num_timesteps,
        "env": env,
        "monitor_elapsed": [time.time() - monitor.t_start for monitor in monitors(env)],
        # Not in model.zip (excluded from saving by sb3_lyapunov's CostLoggingMixin): rollout/ep_cost_mean's episodes.
        "cost_tracker": getattr(model, "_cost_tracker", None),
        "rng": {
            "torch": th.get_rng_state(),
            "cuda": th.cuda.get_rng_state_all() if th.cuda.is_available() else None,
            "numpy": np.random.get_state(),  # noqa: NPY002 (SB3 draws from the legacy global generator)
            "random": random.getstate(),
            "action_space": model.action_space.np_random,
            "observation_space": model.observation_space.np_random,
        },
        "logger": {
            "name_to_value": dict(logger.name_to_value),
            "name_to_count": dict(logger.name_to_count),
            "name_to_excluded": dict(logger.name_to_excluded),
        },
    }


def restore_training_state(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    """
    Put back the RNG states, the logger's pending values and the monitors' clocks of :func:`training_state`.

    :param model: The model loaded from the checkpoint's ``model.zip``, with the checkpoint's environment.
    :param state: The unpickled ``state.pkl``.
    """
    for monitor, elapsed in zip(monitors(state["env"]), state["monitor_elapsed"], strict=True):
        monitor.t_start = time.time() - elapsed  # the "t" column goes on from where it was
    if state["cost_tracker"] is not None:
        model._cost_tracker = state["cost_tracker"]  # type: ignore[attr-defined]
    rng = state["rng"]
    th.set_rng_state(rng["torch"])
    if rng["cuda"] is not None:
        th.cuda.set_rng_state_all(rng["cuda"])
    np.random.set_state(rng["numpy"])  # noqa: NPY002
    random.setstate(rng["random"])
    model.action_space._np_random = rng["action_space"]
    model.observation_space._np_random = rng["observation_space"]
    for name, values in state["logger"].items():
        getattr(model.logger, name).update(values)


# ------------------------------------------------------------------------------------------ experiment manager
class ResumableExperimentManager(ExperimentManager):
    """
    RL Zoo's ``ExperimentManager`` with checkpoints, resume and a ``progress.csv`` (see the module's docstring).

    :param args: As ``ExperimentManager``'s.
    :param checkpoint_every: Steps between checkpoints (0: none).
    :param kwargs: As ``ExperimentManager``'s.
    """

    def __init__(self, *args: Any, checkpoint_every: int = CHECKPOINT_EVERY, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if checkpoint_every < 0:
            raise ValueError(f"--checkpoint-every must be >= 0 (0: no checkpoints), got {checkpoint_every}")
        self.checkpoint_every = checkpoint_every
        self.resume: str | None = None
        latest = get_latest_run_id(self.log_path, self.env_name)
        if latest > 0 and not self.optimize_hyperparameters:
            # Checkpoints are removed once the final model is saved: a run folder that still has one is unfinished
            # (even with an <env>.zip: its writing may have been cut off).
            self.resume = latest_checkpoint(os.path.join(self.log_path, f"{self.env_name}_{latest}"))
        if self.resume is not None:
            self.save_path = os.path.dirname(os.path.dirname(self.resume))
            self.params_path = f"{self.save_path}/{self.env_name}"
            self.continue_training = True  # setup_experiment then calls _load_pretrained_agent
        self.checkpoint_callback: CheckpointCallback | None = None
        self.invocation: dict[str, str] = {}

    def setup_experiment(self) -> tuple[BaseAlgorithm, dict[str, Any]] | None:
        if self.resume is not None:
            info = checkpoint_info(self.resume)
            print(f"Resuming from {self.resume} (step {info['num_timesteps']})", flush=True)
            for name, size in info["file_sizes"].items():  # the rows of the steps after the checkpoint go
                os.truncate(os.path.join(self.save_path, name), size)
            progress = os.path.join(self.save_path, PROGRESS)
            if os.path.exists(os.path.join(self.resume, PROGRESS)):
                shutil.copyfile(os.path.join(self.resume, PROGRESS), progress)
            elif os.path.exists(progress):
                os.remove(progress)
        return super().setup_experiment()

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> Any:
        result = super()._preprocess_hyperparams(hyperparams)
        if self.resume is not None:  # the hyperparameter file's monitor_kwargs are read here
            self.monitor_kwargs = {**self.monitor_kwargs, "override_existing": False}
        return result

    def create_callbacks(self) -> None:
        super().create_callbacks()
        self.checkpoint_callback = CheckpointCallback(
            self.save_path, self.checkpoint_every, self.resume, self.invocation, self.callbacks
        )
        self.callbacks.append(self.checkpoint_callback)

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> BaseAlgorithm:
        if self.resume is None:
            return super()._load_pretrained_agent(hyperparams, env)
        model = ALGOS[self.algo].load(os.path.join(self.resume, "model.zip"), env=env, device=self.device, force_reset=False)
        replay_buffer = os.path.join(self.resume, "replay_buffer.pkl")
        if os.path.exists(replay_buffer):
            assert isinstance(model, OffPolicyAlgorithm)  # only off-policy checkpoints save a replay buffer
            model.load_replay_buffer(replay_buffer, truncate_last_traj=False)
        writers = {os.path.realpath(writer.file_handler.name): writer for writer in results_writers(env)}
        with open(os.path.join(self.resume, "state.pkl"), "rb") as file:
            state = _EnvUnpickler(file, writers).load()
        if state["num_timesteps"] != model.num_timesteps:
            steps = f"state.pkl is of step {state['num_timesteps']}, model.zip of step {model.num_timesteps}"
            raise RuntimeError(f"{self.resume}: {steps}")
        model.set_env(state["env"], force_reset=False)
        # The RNG states and logger values follow at the start of training.
        assert self.checkpoint_callback is not None
        self.checkpoint_callback.resume_state = state
        return model

    def _save_config(self, saved_hyperparams: dict[str, Any]) -> None:
        if self.resume is None:
            super()._save_config(saved_hyperparams)
        else:  # the run's files stay as its first invocation wrote them (the same arguments: checked)
            print(f"Log path: {self.save_path}")

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        hyperparams, saved_hyperparams = super().read_hyperparameters()
        # As given (model creation later adds entries to policy_kwargs in place).
        self.invocation = {
            "args": yaml.safe_dump(_plain(vars(self.args))),
            "hyperparams": yaml.safe_dump(_plain(saved_hyperparams)),
        }
        if self.resume is not None:
            self._check_same_run()
        return hyperparams, saved_hyperparams

    def _check_same_run(self) -> None:
        """:raises ValueError: If the arguments or hyperparameters differ from those of the run being resumed."""
        before = checkpoint_info(self.resume)["invocation"]  # type: ignore[arg-type]
        for name in ("args", "hyperparams"):
            old, new = yaml.safe_load(before[name]), yaml.safe_load(self.invocation[name])
            differ = sorted(key for key in old.keys() | new.keys() if old.get(key) != new.get(key))
            if differ:
                changes = ", ".join(f"{key}: {old.get(key)!r} -> {new.get(key)!r}" for key in differ)
                raise ValueError(
                    f"cannot resume {self.save_path}: its {name} differ from this invocation's ({changes}); "
                    "resume with the same arguments, or remove the run folder to start again"
                )

    def learn(self, model: BaseAlgorithm) -> None:
        progress = os.path.join(self.save_path, PROGRESS)
        logger = configure_logger(model.verbose, model.tensorboard_log, type(model).__name__, self.resume is None)
        if self.resume is None and os.path.exists(progress):
            os.remove(progress)
        logger.output_formats.append(_AppendingCSVOutputFormat(progress))
        model.set_logger(logger)
        if self.resume is None:
            super().learn(model)
            return
        # The zoo calls model.learn(n_timesteps): go on for the remaining steps, with the step counter kept. The
        # instance's learn is left out of every save (the zoo's --save-freq models too): it holds the model itself.
        self.n_timesteps -= model.num_timesteps
        model.learn = functools.partial(type(model).learn, model, reset_num_timesteps=False)  # type: ignore[method-assign]
        excluded = model._excluded_save_params
        model._excluded_save_params = lambda: [*excluded(), "learn", "_excluded_save_params"]  # type: ignore[method-assign]
        # The zoo's callbacks count their calls (--save-freq, --eval-freq): count on from the resumed step.
        for callback in self.callbacks:
            callback.n_calls = model.num_timesteps // model.n_envs
        try:
            super().learn(model)
        finally:
            del model.learn, model._excluded_save_params
            self.n_timesteps += model.num_timesteps

    def save_trained_model(self, model: BaseAlgorithm) -> None:
        super().save_trained_model(model)
        shutil.rmtree(os.path.join(self.save_path, CHECKPOINTS), ignore_errors=True)


def main(argv: Sequence[str] | None = None, extra_callbacks: Sequence[BaseCallback] = ()) -> None:
    """
    Run ``rl_zoo3.train`` with checkpoints and resume.

    :param argv: ``--checkpoint-every N`` and the arguments of ``rl_zoo3.train`` (default: ``sys.argv[1:]``).
    :param extra_callbacks: More callbacks for the training run (after the checkpoint callback).
    """
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--checkpoint-every", type=int, default=CHECKPOINT_EVERY)
    args, zoo_args = parser.parse_known_args(list(sys.argv[1:] if argv is None else argv))

    class Manager(ResumableExperimentManager):
        def create_callbacks(self) -> None:
            super().create_callbacks()
            self.callbacks.extend(extra_callbacks)

    rl_zoo3.train.ExperimentManager = functools.partial(Manager, checkpoint_every=args.checkpoint_every)  # type: ignore[misc,assignment]
    sys.argv = [sys.argv[0], *zoo_args]
    rl_zoo3.train.train()


if __name__ == "__main__":
    main()
