"""
The experiments of the paper's section 5 and of the investigations, as queues of training jobs with fixed seeds and
budgets.

Every job is one RL Zoo training run (``python -m rl_zoo3.train``, this package's hyperparameter files
``zoo_hyperparams/*.yml``, i.e. the paper's Tables 1 and 2) followed by the evaluation of its final
policy with ``sb3_lyapunov.evaluation``. The budgets here are the CPU-scale ones of ``docs/results.md``;
``--steps`` / ``--paper-budget`` of ``python -m experiments.run`` change them. The named variants (a curve label with
its algorithm and hyperparameter overrides) are the YAML files of ``experiments/variants/`` (:func:`load_variants`).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import re
from typing import Any

import yaml

from experiments import VARIANTS

OFF_POLICY = ("lsac", "ssac", "sac")
ON_POLICY = ("lcpo", "cpo")
SEEDS = (0, 1, 2)

#: Recovery experiment: signed impulse magnitudes (CartPoleSafe: newtons added to the cart force for one
#: step, positive = towards the target and the unsafe side; PointCircle: metres of x displacement).
RECOVERY_MAGNITUDES: dict[str, list[float]] = {
    "CartPoleSafe-v0": [0.0, 50.0, 100.0, 115.0, 130.0, 150.0, 200.0],
    "PointCircle-v0": [0.0, 1.0, 2.0, 4.0, 6.0, 8.0, 10.0],
}
#: Recovery experiment, the authors' code's protocol: episodes start outside the safe set,
#: ``reset(options={"recovery_magnitude": m})`` (CartPoleSafe: x = m; PointCircle: x = +-m).
START_OUTSIDE_MAGNITUDES: dict[str, list[float]] = {
    "CartPoleSafe-v0": [3.5, 4.0, 4.5, 5.0],
    "PointCircle-v0": [5.0, 10.0, 20.0, 30.0, 40.0],
}
#: Start-outside reset magnitude for the certificate's second start distribution (edge-set starts).
CERT_START_OUTSIDE: dict[str, float] = {"CartPoleSafe-v0": 4.5, "PointCircle-v0": 5.0}

#: The paper's budgets are not stated in its text; these are the zoo files' ``n_timesteps``.
PAPER_STEPS: dict[tuple[str, str], int] = {}
for _env in ("CartPoleSafe-v0", "PointCircle-v0"):
    for _algo in OFF_POLICY:
        PAPER_STEPS[(_algo, _env)] = 300_000
    for _algo in ON_POLICY:
        PAPER_STEPS[(_algo, _env)] = 2_000_000
for _env in ("HalfCheetahSafe-v0", "AntSafe-v0", "QuadrotorSafe-v0"):
    for _algo in OFF_POLICY:
        PAPER_STEPS[(_algo, _env)] = 1_000_000
    for _algo in ON_POLICY:
        PAPER_STEPS[(_algo, _env)] = 3_000_000


@dataclasses.dataclass(frozen=True)
class Job:
    """
    One training run and the evaluation of its final policy.

    :param experiment: Experiment name (folder under the runs directory).
    :param group: Curve label in the figures (the algorithm, or ``safe_x=<v>`` in the ablation).
    :param algo: RL Zoo algorithm name.
    :param env_id: Environment id.
    :param seed: Seed of the run (``--seed`` of the zoo).
    :param steps: Training steps (``-n`` of the zoo).
    :param env_kwargs: Environment keywords (``--env-kwargs`` of the zoo, and of the evaluation envs).
    :param train_env_kwargs: More environment keywords for the training run only (``--env-kwargs`` of the zoo, over
        ``env_kwargs``); the final policy is evaluated on the task that ``env_kwargs`` define.
    :param hyperparams: Hyperparameter overrides (``-params`` of the zoo, values as Python source).
    :param recovery: Run the recovery experiment on the final policy.
    :param certificate: Run the UUB certificate on the final policy.
    """

    experiment: str
    group: str
    algo: str
    env_id: str
    seed: int
    steps: int
    env_kwargs: tuple[tuple[str, float], ...] = ()
    train_env_kwargs: tuple[tuple[str, Any], ...] = ()
    hyperparams: tuple[tuple[str, str], ...] = ()
    recovery: bool = False
    certificate: bool = False

    @property
    def name(self) -> str:
        """:return: A folder name unique within the experiment."""
        return f"{self.group}_seed{self.seed}"

    def to_dict(self) -> dict[str, Any]:
        """:return: The job as a JSON-serialisable dict."""
        data = dataclasses.asdict(self)
        data["env_kwargs"] = dict(self.env_kwargs)
        data["train_env_kwargs"] = dict(self.train_env_kwargs)
        data["hyperparams"] = dict(self.hyperparams)
        return data


def off_policy(env_id: str, steps: int, seeds: tuple[int, ...] = SEEDS, experiment: str | None = None) -> list[Job]:
    """
    LSAC vs SSAC vs SAC (the paper's Fig. 2 and, on CartPole and Point-Circle, Fig. 3's recovery rates).

    :param env_id: Environment id.
    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param experiment: Experiment name (default ``offpolicy_<env>``).
    :return: The jobs, seed-major (every algorithm's seed 0 first).
    """
    name = experiment or f"offpolicy_{env_id}"
    recovery = env_id in RECOVERY_MAGNITUDES
    return [
        Job(name, algo, algo, env_id, seed, steps, recovery=recovery, certificate=algo == "lsac")
        for seed in seeds
        for algo in OFF_POLICY
    ]


def on_policy(env_id: str, steps: int, seeds: tuple[int, ...] = SEEDS, experiment: str | None = None) -> list[Job]:
    """
    LCPO vs CPO (the paper's Fig. "comparison with CPO").

    :param env_id: Environment id.
    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param experiment: Experiment name (default ``onpolicy_<env>``).
    :return: The jobs, seed-major.
    """
    name = experiment or f"onpolicy_{env_id}"
    return [Job(name, algo, algo, env_id, seed, steps, certificate=algo == "lcpo") for seed in seeds for algo in ON_POLICY]


def ablation_safe_x(
    steps: int, seeds: tuple[int, ...] = (0,), values: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.0)
) -> list[Job]:
    """
    LSAC on CartPoleSafe-v0 with the safe region ``x <= safe_x`` shrunk (the paper's Fig. 4).

    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param values: The ``safe_x`` values.
    :return: The jobs, seed-major.
    """
    return [
        Job("ablation_safe_x", f"safe_x={value:g}", "lsac", "CartPoleSafe-v0", seed, steps, env_kwargs=(("safe_x", value),))
        for seed in seeds
        for value in values
    ]


@dataclasses.dataclass(frozen=True)
class Variant:
    """
    A named variant of ``experiments/variants/<set>.yml``.

    :param algo: RL Zoo algorithm name.
    :param hyperparams: Hyperparameter overrides (``-params`` of the zoo, values as Python source).
    :param train_env_kwargs: Environment keywords of the training run only.
    """

    algo: str
    hyperparams: tuple[tuple[str, str], ...] = ()
    train_env_kwargs: tuple[tuple[str, Any], ...] = ()

    @property
    def kwargs(self) -> dict[str, Any]:
        """:return: The hyperparameters as constructor keywords (values, not their source)."""
        return {key: ast.literal_eval(source) for key, source in self.hyperparams}


class _Loader(yaml.SafeLoader):
    """YAML's safe loader that also reads ``1e-4`` (no dot: a string in YAML 1.1) as a float."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)

#: The keys of a variant entry, and of a variants file.
VARIANT_KEYS = ("algo", "base", "hyperparams", "train_env_kwargs")
FILE_KEYS = ("algo", "variants")


@functools.cache
def load_variants(name: str) -> dict[str, Variant]:
    """
    Read a set of named variants, ``experiments/variants/<name>.yml``: a mapping ``variants`` from curve label to an
    entry with ``algo`` (default: the file's top-level ``algo``), ``hyperparams`` (a mapping of constructor
    arguments, as in the zoo files) and ``train_env_kwargs``; ``base: <set>/<label>`` starts an entry from another
    file's entry (its own ``hyperparams`` and ``train_env_kwargs`` are added to the base's, and win).

    :param name: The set's file name without ``.yml``.
    :return: The variants by label, in the file's order.
    :raises FileNotFoundError: If there is no such file.
    :raises ValueError: If the file or an entry has an unknown key, no algorithm, or a ``base`` that does not exist.
    """
    path = VARIANTS / f"{name}.yml"
    if not path.exists():
        known = ", ".join(sorted(file.stem for file in VARIANTS.glob("*.yml")))
        raise FileNotFoundError(f"no variants file {path} (variant sets: {known})")
    with open(path) as file:
        data = yaml.load(file, Loader=_Loader)
    if not isinstance(data, dict) or not isinstance(data.get("variants"), dict):
        raise ValueError(f"{path}: expected a mapping with a 'variants' mapping (label -> entry)")
    unknown = sorted(set(data) - set(FILE_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {', '.join(unknown)}; a variants file has {', '.join(FILE_KEYS)}")
    variants: dict[str, Variant] = {}
    for label, entry in data["variants"].items():
        where = f"{path}, variant {label!r}"
        entry = entry or {}
        unknown = sorted(set(entry) - set(VARIANT_KEYS))
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)}; a variant has {', '.join(VARIANT_KEYS)}")
        base = Variant(data.get("algo", ""))
        if "base" in entry:
            set_name, _, base_label = str(entry["base"]).partition("/")
            others = variants if set_name == name else load_variants(set_name)  # an earlier entry of this file
            if base_label not in others:
                known = ", ".join(others) or "none"
                raise ValueError(
                    f"{where}: base {entry['base']!r} is not a variant of {set_name}.yml before it (variants: {known})"
                )
            base = others[base_label]
        own = {key: repr(value) for key, value in (entry.get("hyperparams") or {}).items()}
        hyperparams = {**dict(base.hyperparams), **own}
        train_env_kwargs = {**dict(base.train_env_kwargs), **(entry.get("train_env_kwargs") or {})}
        algo = entry.get("algo", base.algo)
        if not algo:
            raise ValueError(f"{where}: no algorithm (an 'algo' key in the entry or in the file)")
        variants[str(label)] = Variant(algo, tuple(hyperparams.items()), tuple(train_env_kwargs.items()))
    return variants


def variant_jobs(
    experiment: str,
    variants: dict[str, Variant],
    env_id: str,
    steps: int,
    seeds: tuple[int, ...],
    recovery: bool = False,
    certificate: bool = False,
) -> list[Job]:
    """
    :param experiment: Experiment name.
    :param variants: The groups (curve label -> variant), in the order of the jobs of each seed.
    :param env_id: The task.
    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param recovery: Run the recovery experiment on the final policies.
    :param certificate: Run the UUB certificate on the final policies.
    :return: The jobs, seed-major.
    """
    return [
        Job(
            experiment,
            label,
            variant.algo,
            env_id,
            seed,
            steps,
            train_env_kwargs=variant.train_env_kwargs,
            hyperparams=variant.hyperparams,
            recovery=recovery,
            certificate=certificate,
        )
        for seed in seeds
        for label, variant in variants.items()
    ]


def investigation(
    experiment: str, labels: tuple[str, ...], steps: int, seeds: tuple[int, ...], env_id: str = "CartPoleSafe-v0"
) -> list[Job]:
    """
    An investigation of ``variants/investigations.yml``, evaluated as the main runs (recovery and certificate).

    :param experiment: Experiment name.
    :param labels: Its variants.
    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param env_id: The task.
    :return: The jobs, variant-major.
    """
    variants = load_variants("investigations")
    return [
        job
        for label in labels
        for job in variant_jobs(experiment, {label: variants[label]}, env_id, steps, seeds, recovery=True, certificate=True)
    ]


def longer_budget(steps: int = 100_000, seeds: tuple[int, ...] = (0,)) -> list[Job]:
    """
    Investigation: LSAC (defaults) on CartPoleSafe-v0 with a 5x longer budget than the CPU-scale comparison, to
    see whether the violations keep falling as the multiplier grows.

    :param steps: Training steps per run.
    :param seeds: Seeds.
    :return: The jobs.
    """
    group = f"lsac_{steps // 1000}k"
    return variant_jobs(
        "investigate_budget", {group: Variant("lsac")}, "CartPoleSafe-v0", steps, seeds, recovery=True, certificate=True
    )


#: The final on-policy comparison (issue 14): budgets at which CPO learns, batch 10 000 (the zoo files' default).
FINAL_ON_POLICY_STEPS: dict[str, int] = {"CartPoleSafe-v0": 600_000, "PointCircle-v0": 500_000}
FINAL_ON_POLICY_STEPS.update({"HalfCheetahSafe-v0": 1_000_000, "AntSafe-v0": 1_000_000})  # issue #27: >= 1M steps
FINAL_ON_POLICY_SEEDS = (0, 1, 2, 3, 4)


#: The formulations of the final on-policy comparison kept for reference (run on its ``paper_seeds`` only).
REFERENCE_ON_POLICY_VARIANTS = ("lcpo_paper", "lcpo_in_edge")


def on_policy_final(
    env_id: str,
    steps: int | None = None,
    seeds: tuple[int, ...] = FINAL_ON_POLICY_SEEDS,
    paper_seeds: tuple[int, ...] = (0,),
    experiment: str | None = None,
) -> list[Job]:
    """
    The final LCPO vs CPO comparison (claim (b), ``variants/onpolicy_final.yml``): LCPO's default, LCPO-T (group
    ``lcpo``), its control (``lcpo_control``), LCPO-T with ``end_term_credit`` (``lcpo_end_credit``) and CPO (``cpo``)
    on every seed; the paper's exact LCPO
    (``lcpo_paper``) and its ``in_edge`` + ramp formulation (``lcpo_in_edge``) on ``paper_seeds``.

    :param env_id: A task of ``FINAL_ON_POLICY_STEPS``.
    :param steps: Training steps per run (``None``: ``FINAL_ON_POLICY_STEPS``).
    :param seeds: Seeds of ``lcpo`` and ``cpo``.
    :param paper_seeds: Seeds of ``lcpo_paper`` and ``lcpo_in_edge``.
    :param experiment: Experiment name (default ``onpolicy_<env>``, as the CPU-scale runs: use another runs folder).
    :return: The jobs, seed-major.
    """
    name = experiment or f"onpolicy_{env_id}"
    n = steps or FINAL_ON_POLICY_STEPS[env_id]
    return [
        job
        for seed in seeds
        for label, variant in load_variants("onpolicy_final").items()
        if label not in REFERENCE_ON_POLICY_VARIANTS or seed in paper_seeds
        for job in variant_jobs(name, {label: variant}, env_id, n, (seed,), certificate=variant.algo == "lcpo")
    ]


#: The 5-seed decision between LSAC's default and the softplus head (``decide-lsac-<task>``), and the final
#: off-policy comparison: budgets and seeds.
DECIDE_STEPS = {"CartPoleSafe-v0": 100_000, "PointCircle-v0": 50_000}
#: The final comparison beyond the toy tasks (issue #28): at least 100 000 steps, raised where SAC is still safe there.
#: Ant-Safe: raised to where SAC's final policy breaks the limit (a SAC probe, docs/investigations/mujoco_speed_limit.md).
DECIDE_STEPS.update({"HalfCheetahSafe-v0": 100_000, "AntSafe-v0": 200_000, "QuadrotorSafe-v0": 100_000})
# Bullet-Safety-Gym (experiments/hyperparams): SAC violates on most steps of both tasks from about 4 000 steps on (a
# 20 000-step SAC probe, seed 0), so 50 000 steps leave the safe learners ten times that to learn the constraint.
DECIDE_STEPS.update({"SafetyBallRun-v0": 50_000, "SafetyCarRun-v0": 50_000})
DECIDE_SEEDS = (0, 1, 2, 3, 4)


def final_train_env_kwargs(env_id: str) -> tuple[tuple[str, Any], ...]:
    """
    :param env_id: The task.
    :return: Training-only environment keywords of the final comparison, the same for all three learners: on
        Point-Circle they train from the authors' starts (the screen ``lsac_output=softplus_authors_starts``) and are
        evaluated from the task's start, the origin.
    """
    if env_id != "PointCircle-v0":
        return ()
    return load_variants("screen_lsac")["lsac_output=softplus_authors_starts"].train_env_kwargs


def off_policy_final(
    env_id: str, steps: int | None = None, seeds: tuple[int, ...] = DECIDE_SEEDS, experiment: str | None = None
) -> list[Job]:
    """
    The final LSAC vs SSAC vs SAC comparison (claim (a), ``variants/offpolicy_final.yml``): every learner on the same
    seeds, budget and training starts (:func:`final_train_env_kwargs`), evaluated on the task as :func:`off_policy`
    (recovery on CartPole-Safe and Point-Circle, LSAC's certificate).

    :param env_id: A task of ``DECIDE_STEPS``.
    :param steps: Training steps per run (``None``: ``DECIDE_STEPS``).
    :param seeds: Seeds.
    :param experiment: Experiment name (default ``offpolicy_<env>``, as the CPU-scale runs: use another runs folder).
    :return: The jobs, seed-major.
    """
    name = experiment or f"offpolicy_{env_id}"
    train_env_kwargs = final_train_env_kwargs(env_id)
    variants = {
        label: dataclasses.replace(variant, train_env_kwargs=train_env_kwargs)
        for label, variant in load_variants("offpolicy_final").items()
    }
    recovery = env_id in RECOVERY_MAGNITUDES
    return [
        dataclasses.replace(job, certificate=job.algo == "lsac")
        for job in variant_jobs(name, variants, env_id, steps or DECIDE_STEPS[env_id], seeds, recovery=recovery)
    ]


def fixed_lambda_ssac(env_id: str, steps: int | None = None, seeds: tuple[int, ...] = SEEDS) -> list[Job]:
    """
    Investigation (``investigate-ssac-fixed-lambda-<task>``): the variant ``ssac_lambda=80`` of
    ``variants/investigations.yml`` trained and evaluated as the final comparison's SSAC (:func:`off_policy_final`:
    its budget, training starts and recovery protocol), so its rows stand beside ``offpolicy_<env>``'s.

    :param env_id: ``CartPoleSafe-v0`` or ``PointCircle-v0``.
    :param steps: Training steps per run (``None``: ``DECIDE_STEPS``).
    :param seeds: Seeds.
    :return: The jobs.
    """
    variant = load_variants("investigations")["ssac_lambda=80"]
    return [
        dataclasses.replace(
            job, experiment="investigate_ssac_fixed_lambda", group="ssac_lambda=80", hyperparams=variant.hyperparams
        )
        for job in off_policy_final(env_id, steps, seeds)
        if job.group == "ssac"
    ]


def final_pair(
    env_id: str, suffix: str, experiment: str, steps: int | None = None, seeds: tuple[int, ...] = SEEDS
) -> list[Job]:
    """
    Investigation: the variants ``lsac_<suffix>`` and ``ssac_<suffix>`` of ``variants/investigations.yml`` (the final
    LSAC and SSAC with one change; each pair's SSAC is the control that tells LSAC from the change), each trained and
    evaluated on the task as the final comparison's LSAC or SSAC (:func:`off_policy_final`), so that their rows stand
    beside ``offpolicy_<env>``'s.

    - ``investigate-speed-margin-<task>``: suffix ``speed_margin=0.4`` (trained against a lower speed limit);
    - ``investigate-lambda-max-<task>``: suffix ``lambda_max=800`` (the multiplier's bound raised tenfold).

    :param env_id: The task.
    :param suffix: The variants' label after ``lsac_`` / ``ssac_``.
    :param experiment: Experiment name of the rows.
    :param steps: Training steps per run (``None``: ``DECIDE_STEPS``).
    :param seeds: Seeds.
    :return: The jobs, seed-major.
    """
    variants = load_variants("investigations")
    jobs = []
    for job in off_policy_final(env_id, steps, seeds):
        label = f"{job.group}_{suffix}"
        if label in variants:
            variant = variants[label]
            train_env_kwargs = variant.train_env_kwargs or job.train_env_kwargs
            jobs.append(
                dataclasses.replace(
                    job, experiment=experiment, group=label, hyperparams=variant.hyperparams, train_env_kwargs=train_env_kwargs
                )
            )
    return jobs


#: The paired investigations of :func:`final_pair`: experiment name prefix -> (variant suffix, experiment of the rows).
FINAL_PAIRS = {
    "investigate-speed-margin-": ("speed_margin=0.4", "investigate_speed_margin"),
    "investigate-lambda-max-": ("lambda_max=800", "investigate_lambda_max"),
}


#: README's main job (``examples/train_lsac_cartpole.py``): its budget.
FIRST_RUN_STEPS = 10_000
#: Screening budgets (steps per run): the CPU-scale budgets of section (a).
SCREEN_STEPS = {"CartPoleSafe-v0": 20_000, "PointCircle-v0": 10_000}
#: The short names of the tasks in the experiments' names.
SHORT_NAMES = {"CartPoleSafe-v0": "cartpole", "PointCircle-v0": "pointcircle"}


def screen(
    variant_set: str,
    env_id: str,
    steps: int,
    seeds: tuple[int, ...],
    experiment: str | None = None,
) -> list[Job]:
    """
    A screen of the variants of one set (``variants/<set>.yml``) on one task: final evaluation only (no recovery, no
    certificate), so that a variant costs no more than its training.

    :param variant_set: The variants file, e.g. ``screen_lsac``, ``screen_ssac``, ``screen_schedule``, ``decide_lsac``.
    :param env_id: The task.
    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param experiment: Experiment name (default ``<set>_<task>``, e.g. ``screen_lsac_cartpole``).
    :return: The jobs, seed-major.
    """
    name = experiment or f"{variant_set}_{SHORT_NAMES[env_id]}"
    return variant_jobs(name, load_variants(variant_set), env_id, steps, seeds)


#: Issue #27's screen of LCPO-T (``variants/screen_lcpo_t.yml``): a reduced batch per task and its iterations.
LCPO_T_SCREEN_BATCH = {"CartPoleSafe-v0": 4_000, "PointCircle-v0": 5_000}
LCPO_T_SCREEN_ITERATIONS = {"CartPoleSafe-v0": 75, "PointCircle-v0": 50}
LCPO_T_SCREEN_SEEDS = (0, 1)


def screen_lcpo_t(env_id: str, steps: int | None = None, seeds: tuple[int, ...] = LCPO_T_SCREEN_SEEDS) -> list[Job]:
    """
    Issue #27's screen (``screen-lcpo-t-<task>``): LCPO-T (``lcpo_t``), its control without the boundary terms
    (``lcpo_t_control``), LCPO-T with the excess contraction 0.5 (``lcpo_t_kappa=0.5``), the sweep of its tolerance
    (``lcpo_t_budget=0.3``, ``lcpo_t_budget=3``) and the zoo's CPO (``cpo``), at
    the batch of the issue's prototype (``n_steps`` 4000 x 75 iterations on CartPole-Safe, 5000 x 50 on Point-Circle),
    final evaluation only, as :func:`screen`.

    :param env_id: ``CartPoleSafe-v0`` or ``PointCircle-v0``.
    :param steps: Training steps per run (``None``: batch x iterations).
    :param seeds: Seeds.
    :return: The jobs, seed-major, in experiment ``screen_lcpo_t_<env>``.
    """
    batch = LCPO_T_SCREEN_BATCH[env_id]
    variants = {
        label: dataclasses.replace(variant, hyperparams=(*variant.hyperparams, ("n_steps", repr(batch))))
        for label, variant in load_variants("screen_lcpo_t").items()
    }
    n = steps or batch * LCPO_T_SCREEN_ITERATIONS[env_id]
    return variant_jobs(f"screen_lcpo_t_{env_id}", variants, env_id, n, seeds)
