"""
The experiments of the paper's section 5, as queues of training jobs with fixed seeds and budgets.

Every job is one RL Zoo training run (``python -m rl_zoo3.train``, this package's hyperparameter files
``zoo_hyperparams/*.yml``, i.e. the paper's Tables 1 and 2) followed by the evaluation of its final
policy with ``sb3_lyapunov.evaluation``. The budgets here are the CPU-scale ones of ``docs/results.md``;
``--steps`` / ``--paper-budget`` of ``run.py`` change them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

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
    train_env_kwargs: tuple[tuple[str, float], ...] = ()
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


def lsac_investigation(
    experiment: str,
    group: str,
    hyperparams: tuple[tuple[str, str], ...],
    steps: int,
    seeds: tuple[int, ...],
    env_id: str = "CartPoleSafe-v0",
) -> list[Job]:
    """
    An investigation run: LSAC with hyperparameter overrides, evaluated as the main runs.

    :param experiment: Experiment name.
    :param group: Curve label.
    :param hyperparams: Overrides (``-params`` of the zoo, values as Python source).
    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param env_id: The task.
    :return: The jobs.
    """
    return [
        Job(experiment, group, "lsac", env_id, seed, steps, hyperparams=hyperparams, recovery=True, certificate=True)
        for seed in seeds
    ]


def lambda_learning_rate(steps: int, seeds: tuple[int, ...] = (0,), rate: float = 3e-3) -> list[Job]:
    """
    Investigation: the paper's linear multiplier update (``lambda_parameterization="linear"``) 10x faster (3e-3
    instead of 3e-4; the paper's Table 1 gives no multiplier learning rate), to tell a slow multiplier from a
    budget problem.

    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param rate: The multiplier's learning rate.
    :return: The jobs.
    """
    hyperparams = (("lambda_parameterization", "'linear'"), ("lambda_learning_rate", repr(rate)))
    return lsac_investigation("investigate_lambda_lr", f"lsac_lambda_lr={rate:g}", hyperparams, steps, seeds)


def lambda_linear(steps: int, seeds: tuple[int, ...] = SEEDS) -> list[Job]:
    """
    Investigation: the multiplier by the paper's literal update, plain gradient ascent on ``lambda``
    (``lambda_parameterization="linear"``, LSAC's default before ``"log"``), at the default learning rate.

    :param steps: Training steps per run.
    :param seeds: Seeds.
    :return: The jobs.
    """
    hyperparams = (("lambda_parameterization", "'linear'"),)
    return lsac_investigation("investigate_lambda_linear", "lsac_lambda=linear", hyperparams, steps, seeds)


def lyapunov_output(steps: int, seeds: tuple[int, ...] = SEEDS, outputs: tuple[str, ...] = ("softplus", "relu")) -> list[Job]:
    """
    Investigation: LSAC with the other non-negative outputs of the Lyapunov critic (the default is ``"square"``), to
    see whether the divergence of the ``"square"`` critic on CartPoleSafe-v0 seed 1 belongs to that output.

    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param outputs: The ``lyapunov_output`` values.
    :return: The jobs, output-major.
    """
    jobs: list[Job] = []
    for output in outputs:
        group = f"lsac_output={output}"
        jobs += lsac_investigation("investigate_lyapunov_output", group, (("lyapunov_output", repr(output)),), steps, seeds)
    return jobs


def lyapunov_output_point_circle(steps: int, seeds: tuple[int, ...] = SEEDS, output: str = "softplus") -> list[Job]:
    """
    Investigation: LSAC with another Lyapunov output on PointCircle-v0, evaluated as the main runs (the check of
    :func:`lyapunov_output` on the second task).

    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param output: The ``lyapunov_output`` value.
    :return: The jobs.
    """
    hyperparams = (("lyapunov_output", repr(output)),)
    group = f"lsac_output={output}"
    return lsac_investigation("investigate_lyapunov_output_pc", group, hyperparams, steps, seeds, env_id="PointCircle-v0")


def longer_budget(steps: int = 100_000, seeds: tuple[int, ...] = (0,)) -> list[Job]:
    """
    Investigation: LSAC (defaults) on CartPoleSafe-v0 with a 5x longer budget than the CPU-scale comparison, to
    see whether the violations keep falling as the multiplier grows.

    :param steps: Training steps per run.
    :param seeds: Seeds.
    :return: The jobs.
    """
    return lsac_investigation("investigate_budget", f"lsac_{steps // 1000}k", (), steps, seeds)


#: The final on-policy comparison (issue 14): budgets at which CPO learns, batch 10 000 (the zoo files' default).
FINAL_ON_POLICY_STEPS: dict[str, int] = {"CartPoleSafe-v0": 600_000, "PointCircle-v0": 500_000}
FINAL_ON_POLICY_SEEDS = (0, 1, 2, 3, 4)
#: LCPO's recommended formulation (docs/lcpo.md, "Feasible formulations"), spelled out so that the runs keep it
#: whatever LCPO's defaults become.
LCPO_RECOMMENDED: tuple[tuple[str, str], ...] = (("decrease_rows", "'in_edge'"), ("alpha3_schedule", "'ramp'"))
#: The paper's exact LCPO (Algorithm 2, Table 2): every row of D_Delta, constant alpha3 = 0.2, cost candidate.
LCPO_PAPER: tuple[tuple[str, str], ...] = (
    ("decrease_rows", "'all'"),
    ("alpha3_schedule", "'constant'"),
    ("alpha3", "0.2"),
    ("lyapunov_candidate", "'cost'"),
)


def on_policy_final(
    env_id: str,
    steps: int | None = None,
    seeds: tuple[int, ...] = FINAL_ON_POLICY_SEEDS,
    paper_seeds: tuple[int, ...] = (0,),
    experiment: str | None = None,
) -> list[Job]:
    """
    The final LCPO vs CPO comparison (claim (b)): LCPO's recommended formulation (group ``lcpo``) and CPO
    (``cpo``) on every seed, the paper's exact LCPO (``lcpo_paper``) on ``paper_seeds``.

    :param env_id: ``CartPoleSafe-v0`` or ``PointCircle-v0``.
    :param steps: Training steps per run (``None``: ``FINAL_ON_POLICY_STEPS``).
    :param seeds: Seeds of ``lcpo`` and ``cpo``.
    :param paper_seeds: Seeds of ``lcpo_paper``.
    :param experiment: Experiment name (default ``onpolicy_<env>``, as the CPU-scale runs: use another runs folder).
    :return: The jobs, seed-major.
    """
    name = experiment or f"onpolicy_{env_id}"
    n = steps or FINAL_ON_POLICY_STEPS[env_id]
    jobs: list[Job] = []
    for seed in seeds:
        jobs.append(Job(name, "lcpo", "lcpo", env_id, seed, n, hyperparams=LCPO_RECOMMENDED, certificate=True))
        jobs.append(Job(name, "cpo", "cpo", env_id, seed, n))
        if seed in paper_seeds:
            jobs.append(Job(name, "lcpo_paper", "lcpo", env_id, seed, n, hyperparams=LCPO_PAPER, certificate=True))
    return jobs


#: LSAC variants screened for issue #13 (a feasible, stable Lyapunov constraint): curve label -> ``-params`` overrides.
#: ``docs/results.md`` ("Screening LSAC variants") says what each one is and what it gave.
LSAC_VARIANTS: dict[str, tuple[tuple[str, str], ...]] = {
    "lsac": (),
    "lsac_lambda_init=80": (("lambda_init", "80.0"),),
    "lsac_in_edge_a3=0.8": (("decrease_rows", "'in_edge'"), ("alpha3", "0.8")),
    "lsac_in_edge_a3=0.5": (("decrease_rows", "'in_edge'"), ("alpha3", "0.5")),
    "lsac_target_actor": (("target_actor", "True"),),
    "lsac_output=softplus": (("lyapunov_output", "'softplus'"),),
    # Point-Circle: the multiplier starts 80x lower, so that (with log lambda's Adam steps of about the learning rate)
    # it reaches 1 only after about 15 000 steps, after SAC's part has found the task's reward (docs/results.md).
    "lsac_output=softplus_lambda_init=0.01": (("lyapunov_output", "'softplus'"), ("lambda_init", "0.01")),
    # The same with the feasible decrease rows (docs/lsac.md, "Feasibility"), so that lambda can settle below its bound.
    "lsac_output=softplus_in_edge_lambda_init=0.01": (
        ("lyapunov_output", "'softplus'"),
        ("decrease_rows", "'in_edge'"),
        ("lambda_init", "0.01"),
    ),
    # The same with alpha3 = 0.05: with the "cost" candidate an in_edge row can only be <= 0 where the robot (at most
    # 1 m per step) can cut its cost c by alpha3 * c in one step, i.e. c <= 1 / alpha3 (docs/results.md).
    "lsac_output=softplus_in_edge_a3=0.05_lambda_init=0.01": (
        ("lyapunov_output", "'softplus'"),
        ("decrease_rows", "'in_edge'"),
        ("alpha3", "0.05"),
        ("lambda_init", "0.01"),
    ),
    # Trained from the authors' code's starts on Point-Circle (x ~ U(+-2.4), y ~ U(+-10); TRAIN_ENV_KWARGS), evaluated
    # from the task's start (the origin): the corridor's paying strip |x| near 2.4 is then visited from the first
    # episode instead of having to be found from the origin.
    "lsac_output=softplus_authors_starts": (("lyapunov_output", "'softplus'"),),
    # The control of the Point-Circle mechanism: the same LSAC with its multiplier held at 1e-6 (no penalty).
    "lsac_output=softplus_no_penalty": (("lyapunov_output", "'softplus'"), ("lambda_init", "1e-6"), ("lambda_max", "1e-6")),
    # The authors' code's choices (Guarantee_Learning_Control, LSAC_V1.py / variant.py) on this package's task, except
    # the linear decay of the multiplier's learning rate.
    "lsac_authors": (
        ("lyapunov_output", "'linear'"),
        ("target_actor", "True"),
        ("train_freq", "100"),
        ("gradient_steps", "50"),
        ("lambda_learning_rate", "1e-4"),
        ("ent_coef_learning_rate", "1e-4"),
        ("warmup", "'policy'"),
    ),
}

#: The authors' code's Point-Circle starts, ``x ~ U(+-2.4)``, ``y ~ U(+-10)`` (``PointCircleEnv`` keywords).
AUTHORS_STARTS: tuple[tuple[str, float], ...] = (("reset_x_range", 2.4), ("reset_y_range", 10.0))

#: Training-only environment keywords of some ``LSAC_VARIANTS`` (``Job.train_env_kwargs``): label -> keywords.
TRAIN_ENV_KWARGS: dict[str, tuple[tuple[str, float], ...]] = {"lsac_output=softplus_authors_starts": AUTHORS_STARTS}

#: SSAC settings swept for issue #13 so that the tuned baseline's constraint is active (with the authors' cost
#: discount 0.5 and d = 0.5 its multiplier sat at its floor on CartPole-Safe): label -> ``-params`` overrides.
SSAC_VARIANTS: dict[str, tuple[tuple[str, str], ...]] = {
    "ssac": (),
    "ssac_d=0.05": (("cost_limit", "0.05"),),
    "ssac_cg=0.99_d=1": (("cost_gamma", "0.99"), ("cost_limit", "1.0")),
    "ssac_cg=0.99_d=0.1": (("cost_gamma", "0.99"), ("cost_limit", "0.1")),
}

#: The tuned SSAC of the final comparison (issue #13): of ``SSAC_VARIANTS``, the setting whose constraint acted on all
#: three screened seeds, with no final violation at a return comparable to the others (``docs/results.md``).
SSAC_TUNED: tuple[tuple[str, str], ...] = SSAC_VARIANTS["ssac_cg=0.99_d=0.1"]

#: The 5-seed decision between LSAC's default and the softplus head (``decide-lsac-<task>``), at the budgets of the
#: final comparison of issue #13.
DECIDE_LSAC_GROUPS = ("lsac", "lsac_output=softplus")
DECIDE_STEPS = {"CartPoleSafe-v0": 100_000, "PointCircle-v0": 50_000}
DECIDE_SEEDS = (0, 1, 2, 3, 4)

#: The final equal-budget comparison of issue #13 (``offpolicy-<task>-final``): LSAC with the head that the 5-seed
#: decision keeps (``"softplus"``: the ``"square"`` critic diverges on CartPole-Safe seed 1, ``docs/lsac.md``), the tuned
#: SSAC and SB3's SAC, at the decision's budgets and seeds (so that its LSAC runs are the decision's own).
FINAL_OFF_POLICY_HYPERPARAMS: dict[str, tuple[tuple[str, str], ...]] = {
    "lsac": LSAC_VARIANTS["lsac_output=softplus"],
    "ssac": SSAC_TUNED,
    "sac": (),
}


#: Training-only environment keywords of the final comparison, the same for all three learners: on Point-Circle they
#: train from the authors' starts (the screen ``lsac_output=softplus_authors_starts``, ``docs/results.md``) and are
#: evaluated from the task's start, the origin.
FINAL_TRAIN_ENV_KWARGS: dict[str, tuple[tuple[str, float], ...]] = {"PointCircle-v0": AUTHORS_STARTS}


def off_policy_final(
    env_id: str, steps: int | None = None, seeds: tuple[int, ...] = DECIDE_SEEDS, experiment: str | None = None
) -> list[Job]:
    """
    The final LSAC vs SSAC vs SAC comparison (claim (a)): ``FINAL_OFF_POLICY_HYPERPARAMS``, every learner on the same
    seeds, budget and training starts (``FINAL_TRAIN_ENV_KWARGS``), evaluated on the task as :func:`off_policy`
    (recovery on CartPole-Safe and Point-Circle, LSAC's certificate).

    :param env_id: ``CartPoleSafe-v0`` or ``PointCircle-v0``.
    :param steps: Training steps per run (``None``: ``DECIDE_STEPS``).
    :param seeds: Seeds.
    :param experiment: Experiment name (default ``offpolicy_<env>``, as the CPU-scale runs: use another runs folder).
    :return: The jobs, seed-major.
    """
    name = experiment or f"offpolicy_{env_id}"
    n = steps or DECIDE_STEPS[env_id]
    recovery = env_id in RECOVERY_MAGNITUDES
    train_env_kwargs = FINAL_TRAIN_ENV_KWARGS.get(env_id, ())
    return [
        Job(
            name,
            algo,
            algo,
            env_id,
            seed,
            n,
            train_env_kwargs=train_env_kwargs,
            hyperparams=hyperparams,
            recovery=recovery,
            certificate=algo == "lsac",
        )
        for seed in seeds
        for algo, hyperparams in FINAL_OFF_POLICY_HYPERPARAMS.items()
    ]


#: The tuned SSAC with its multiplier held at LSAC's bound, 80 (a learning rate of 1e-12 moves log(lambda) by about
#: 5e-8 in 50 000 steps): the control that tells whether LSAC's lead over the tuned SSAC on Point-Circle comes from
#: the Lyapunov critic's penalty or only from its size (LSAC's lambda sits at 80 from about 17 000 steps on).
SSAC_FIXED_LAMBDA: tuple[tuple[str, str], ...] = (*SSAC_TUNED, ("lambda_init", "80.0"), ("lambda_learning_rate", "1e-12"))


def fixed_lambda_ssac(env_id: str, steps: int | None = None, seeds: tuple[int, ...] = SEEDS) -> list[Job]:
    """
    Investigation (``investigate-ssac-fixed-lambda-<task>``): :data:`SSAC_FIXED_LAMBDA` trained and evaluated as the
    final comparison's learners (:func:`off_policy_final`: its budget, training starts and recovery protocol), so its
    rows stand beside ``offpolicy_<env>``'s.

    :param env_id: ``CartPoleSafe-v0`` or ``PointCircle-v0``.
    :param steps: Training steps per run (``None``: ``DECIDE_STEPS``).
    :param seeds: Seeds.
    :return: The jobs.
    """
    return [
        dataclasses.replace(
            job,
            experiment="investigate_ssac_fixed_lambda",
            group="ssac_lambda=80",
            hyperparams=SSAC_FIXED_LAMBDA,
        )
        for job in off_policy_final(env_id, steps, seeds)
        if job.group == "ssac"
    ]


#: The authors' update schedule (50 gradient steps every 100 environment steps: half the gradient steps, so about half
#: the cost of a run), screened for all three off-policy learners (``screen-schedule-<task>``) against their rows at
#: one step per step (``offpolicy_<env>`` and ``investigate_lyapunov_output`` at the same budgets and seeds) before
#: the final comparison of issue #13 may adopt it.
SCHEDULE_50_100: tuple[tuple[str, str], ...] = (("train_freq", "100"), ("gradient_steps", "50"))
SCHEDULE_GROUPS: dict[str, tuple[str, tuple[tuple[str, str], ...]]] = {
    "lsac_gs50_tf100": ("lsac", SCHEDULE_50_100),
    "lsac_output=softplus_gs50_tf100": ("lsac", (("lyapunov_output", "'softplus'"), *SCHEDULE_50_100)),
    "ssac_gs50_tf100": ("ssac", SCHEDULE_50_100),
    "sac_gs50_tf100": ("sac", SCHEDULE_50_100),
}


def schedule_screen(env_id: str, steps: int, seeds: tuple[int, ...]) -> list[Job]:
    """
    LSAC (default and softplus head), SSAC and SAC with the authors' schedule of 50 gradient steps every 100 steps.

    :param env_id: The task.
    :param steps: Training steps per run.
    :param seeds: Seeds.
    :return: The jobs, seed-major.
    """
    short = {"CartPoleSafe-v0": "cartpole", "PointCircle-v0": "pointcircle"}[env_id]
    return [
        Job(f"screen_schedule_{short}", group, algo, env_id, seed, steps, hyperparams=overrides)
        for seed in seeds
        for group, (algo, overrides) in SCHEDULE_GROUPS.items()
    ]


#: README's main job (``examples/train_lsac_cartpole.py``): its budget, within the first run's five minutes.
FIRST_RUN_STEPS = 10_000
#: The LSAC settings screened for the main job's budget (``first-run-cartpole``), beside SSAC (tuned) and SAC at the same
#: budget. The Lyapunov condition of CartPole-Safe's Table 1 setting is infeasible (``docs/lsac.md``, "Feasibility"), so
#: lambda climbs to its bound in every run (the five final runs end at 80); ``lambda_init=80`` starts it there and the
#: faster multiplier gets there in about 1 500 updates instead of about 15 000.
FIRST_RUN_GROUPS: dict[str, tuple[str, tuple[tuple[str, str], ...]]] = {
    "lsac": ("lsac", ()),
    "lsac_lambda_init=80": ("lsac", (("lambda_init", "80.0"),)),
    "lsac_lambda_lr=3e-3": ("lsac", (("lambda_learning_rate", "3e-3"),)),
    "ssac": ("ssac", SSAC_TUNED),
    "sac": ("sac", ()),
}


def first_run(steps: int = FIRST_RUN_STEPS, seeds: tuple[int, ...] = SEEDS) -> list[Job]:
    """
    The main job's budget on CartPole-Safe (``first-run-cartpole``): :data:`FIRST_RUN_GROUPS` on the same seeds,
    final evaluation only.

    :param steps: Training steps per run.
    :param seeds: Seeds.
    :return: The jobs, seed-major.
    """
    return [
        Job("first_run_cartpole", group, algo, "CartPoleSafe-v0", seed, steps, hyperparams=overrides)
        for seed in seeds
        for group, (algo, overrides) in FIRST_RUN_GROUPS.items()
    ]


#: Screening budgets (steps per run): the CPU-scale budgets of section (a).
SCREEN_STEPS = {"CartPoleSafe-v0": 20_000, "PointCircle-v0": 10_000}


def screen(
    algo: str,
    env_id: str,
    steps: int,
    seeds: tuple[int, ...],
    groups: tuple[str, ...] | None = None,
    stage: str = "screen",
) -> list[Job]:
    """
    Screening of LSAC variants (``LSAC_VARIANTS``) or SSAC settings (``SSAC_VARIANTS``) on one task: final evaluation
    only (no recovery, no certificate), so that a variant costs no more than its training.

    :param algo: ``"lsac"`` or ``"ssac"``.
    :param env_id: The task.
    :param steps: Training steps per run.
    :param seeds: Seeds.
    :param groups: Only these variants (default: all).
    :param stage: The experiment's name prefix (``screen``, or ``decide`` for the 5-seed decision).
    :return: The jobs, seed-major.
    """
    variants = {"lsac": LSAC_VARIANTS, "ssac": SSAC_VARIANTS}[algo]
    short = {"CartPoleSafe-v0": "cartpole", "PointCircle-v0": "pointcircle"}[env_id]
    names = groups or tuple(variants)
    return [
        Job(
            f"{stage}_{algo}_{short}",
            name,
            algo,
            env_id,
            seed,
            steps,
            hyperparams=variants[name],
            train_env_kwargs=TRAIN_ENV_KWARGS.get(name, ()),
        )
        for seed in seeds
        for name in names
    ]
