"""
LSAC's decrease condition on hand-built episodes with an exact Lyapunov function: what its terms sum to (the
identities of ``docs/lsac.md``, "Feasibility"), for each candidate, ``alpha3`` and ``decrease_rows``; the
infeasibility diagnostic; the options taken from the authors' code (target actor, linear head, warm-up, rates).

The costs follow this package's indexing: ``c_t`` is the cost of the state reached by step ``t`` (``c(s_{t+1})``),
``e'_t = [c_t > eta]`` and ``e_t = e'_{t-1}`` (``e_0`` from reset's cost).
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure

from sb3_lyapunov import LSAC
from sb3_lyapunov.common.cost import CostInfoWrapper
from sb3_lyapunov.common.edge import episode_edge_mask
from sb3_lyapunov.common.lagrange import BoundedLagrangeMultiplier
from sb3_lyapunov.common.replay_buffers import CostReplayBufferSamples
from sb3_lyapunov.common.utils import polyak_update_foreach
from sb3_lyapunov.lsac import lsac as lsac_module

GAMMA = 0.99


class TableLyapunov(th.nn.Module):
    """An exact Lyapunov critic on a hand-built episode: ``L_c(s_t, a) = table[t]``, whatever the action."""

    def __init__(self, table: np.ndarray) -> None:
        super().__init__()
        self.table = th.tensor(table, dtype=th.float32)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.table[obs[:, 0].round().long()].reshape(-1, 1)


def state_costs_to_episode(state_costs: list[float], eta: float = 0.0) -> dict[str, np.ndarray]:
    """
    An episode ``s_0 ... s_T`` from the costs of its states.

    :return: Per step ``t = 0 .. T-1``: ``c_t = c(s_{t+1})``, ``e_t``, ``e'_t``; and ``state_costs``.
    """
    u = np.asarray(state_costs, dtype=np.float64)
    return {"costs": u[1:], "in_edge": (u[:-1] > eta).astype(float), "next_in_edge": (u[1:] > eta).astype(float), "u": u}


def value_table(costs: np.ndarray, gamma: float = GAMMA) -> np.ndarray:
    """``L(s_t, a_t) = sum_k gamma^k c_{t+k}`` (the ``"value"`` candidate, exact; the episode terminates at ``T``)."""
    table = np.zeros(len(costs) + 1)
    for t in reversed(range(len(costs))):
        table[t] = costs[t] + gamma * table[t + 1]
    return table


def cost_table(costs: np.ndarray) -> np.ndarray:
    """``L(s_t, a_t) = c_t`` (the ``"cost"`` candidate, exact), ``L(s_T) = 0``."""
    return np.append(costs, 0.0)


def batch(episode: dict[str, np.ndarray], rows: np.ndarray) -> CostReplayBufferSamples:
    def col(values: np.ndarray) -> th.Tensor:
        return th.tensor(values[rows], dtype=th.float32).reshape(-1, 1)

    steps = np.arange(len(episode["costs"]), dtype=np.float32)
    obs = th.tensor(steps[rows]).reshape(-1, 1).repeat(1, 4)
    return CostReplayBufferSamples(
        observations=obs,
        actions=th.zeros(len(rows), 1),
        next_observations=obs + 1,
        dones=th.zeros(len(rows), 1),
        rewards=th.zeros(len(rows), 1),
        costs=col(episode["costs"]),
        in_edge=col(episode["in_edge"]),
        next_in_edge=col(episode["next_in_edge"]),
    )


@pytest.fixture(scope="module")
def model() -> LSAC:
    return LSAC("MlpPolicy", "CartPoleSafe-v0", policy_kwargs={"net_arch": [8]}, learning_starts=10, seed=0)


def delta(model: LSAC, episode: dict[str, np.ndarray], table: np.ndarray, rows: np.ndarray, **settings) -> float:
    """``Delta L`` of LSAC's own code on these rows of the episode, with the exact table as its Lyapunov critic."""
    saved = {key: getattr(model, key) for key in ("lyapunov", "alpha3", "decrease_rows")}
    try:
        model.lyapunov = TableLyapunov(table)  # type: ignore[assignment]
        for key, value in settings.items():
            setattr(model, key, value)
        edge = batch(episode, rows)
        return float(model.lyapunov_delta(edge, th.zeros(len(rows), 1)))
    finally:
        for key, value in saved.items():
            setattr(model, key, value)


def d_delta_rows(episode: dict[str, np.ndarray]) -> np.ndarray:
    return np.flatnonzero(episode_edge_mask(episode["in_edge"] > 0.5, episode["next_in_edge"] > 0.5))


# An episode that starts outside Delta, enters it twice and ends inside the inner set.
OUTSIDE_START = [0.0, 0.0, 0.3, 0.5, 0.2, 0.0, 0.0, 0.4, 0.1, 0.0, 0.0]
# An episode that starts in Delta and leaves it.
INSIDE_START = [0.6, 0.4, 0.2, 0.1, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("state_costs", [OUTSIDE_START, INSIDE_START])
@pytest.mark.parametrize("candidate", ["value", "cost"])
@pytest.mark.parametrize("alpha3", [0.2, 0.8, 1.0])
def test_all_rows_telescope_to_the_episode_identity(model, state_costs, candidate, alpha3):
    """Over an episode's part of D_Delta: sum of rows = L(s_{N+1}) e_{N+1} - L(s_0) e_0 + alpha3 * sum_t c_t e_t."""
    episode = state_costs_to_episode(state_costs)
    table = value_table(episode["costs"]) if candidate == "value" else cost_table(episode["costs"])
    rows = d_delta_rows(episode)
    total = delta(model, episode, table, rows, alpha3=alpha3, decrease_rows="all") * len(rows)
    n = rows[-1]  # the last tuple of D_Delta: it leaves Delta for the last time, so e_{N+1} = 0
    assert episode["next_in_edge"][n] == 0.0
    expected = -table[0] * episode["in_edge"][0] + alpha3 * np.sum(episode["costs"][rows] * episode["in_edge"][rows])
    assert total == pytest.approx(expected, rel=1e-5, abs=1e-6)
    if episode["in_edge"][0] == 0.0:
        # Infeasible: an episode that starts outside Delta and enters it always sums to a positive number.
        assert total > 0.0


def test_all_rows_are_infeasible_for_any_policy_that_enters_delta_from_outside(model):
    """
    Whatever the policy does in Delta (leave at once or stay long), an outside start gives Delta L >= 0: 0 only
    for a one-step visit (the leaving row's c_t is the cost of the state outside), never the strict decrease.
    """
    for stay in (1, 3, 30):
        state_costs = [0.0, 0.0] + [0.5 * 0.5**k for k in range(stay)] + [0.0, 0.0]
        episode = state_costs_to_episode(state_costs)
        for candidate, table in (("value", value_table(episode["costs"])), ("cost", cost_table(episode["costs"]))):
            for alpha3 in (0.05, 0.5, 1.0):
                value = delta(model, episode, table, d_delta_rows(episode), alpha3=alpha3, decrease_rows="all")
                if stay == 1:
                    assert value == pytest.approx(0.0, abs=1e-7)
                else:
                    assert value > 0.0, (stay, candidate, alpha3)


def test_value_candidate_edge_to_edge_rows_are_one_minus_gamma_times_l_next(model):
    """A fitted "value" L_c gives Delta L = (1 - gamma) L(s') - (1 - alpha3) c on every edge-to-edge row."""
    episode = state_costs_to_episode([0.0, 0.4, 0.5, 0.6, 0.7, 0.8, 0.0])
    table = value_table(episode["costs"])
    rows = np.flatnonzero((episode["in_edge"] == 1) & (episode["next_in_edge"] == 1))
    assert len(rows) == 4
    for alpha3 in (1.0, 0.5):
        for row in rows:
            value = delta(model, episode, table, np.array([row]), alpha3=alpha3, decrease_rows="all")
            expected = (1 - GAMMA) * table[row + 1] - (1 - alpha3) * episode["costs"][row]
            assert value == pytest.approx(expected, rel=1e-5, abs=1e-7)
            if alpha3 == 1.0:
                assert value >= 0.0  # never a decrease at alpha3 = 1 (Table 1's CartPole, HalfCheetah, Ant)


def test_cost_candidate_rows_compare_successive_costs(model):
    """A fitted "cost" L_c gives Delta L = c_{t+1} e' - (1 - alpha3) c_t e: a real decrease test for alpha3 < 1."""
    episode = state_costs_to_episode([0.0, 0.4, 0.3, 0.05, 0.0])
    table = cost_table(episode["costs"])
    for row in (1, 2):  # edge-to-edge rows
        value = delta(model, episode, table, np.array([row]), alpha3=0.8, decrease_rows="all")
        expected = episode["costs"][row + 1] * episode["next_in_edge"][row] - 0.2 * episode["costs"][row]
        assert value == pytest.approx(expected, rel=1e-5, abs=1e-7)
    assert delta(model, episode, table, np.array([1]), alpha3=0.8) < 0.0  # c: 0.3 then 0.05, falling fast enough
    slow = state_costs_to_episode([0.0, 0.4, 0.35, 0.3, 0.0])
    assert delta(model, slow, cost_table(slow["costs"]), np.array([1]), alpha3=0.8) > 0.0  # 0.35 then 0.3: too slow


def stay_segment_sum(model: LSAC, state_costs: list[float], candidate: str, alpha3: float) -> float:
    episode = state_costs_to_episode(state_costs)
    table = value_table(episode["costs"]) if candidate == "value" else cost_table(episode["costs"])
    rows = d_delta_rows(episode)
    in_edge_rows = int(episode["in_edge"][rows].sum())
    value = delta(model, episode, table, rows, alpha3=alpha3, decrease_rows="in_edge")
    total = value * in_edge_rows
    # Per stay in Delta entered at s_a and left after it: -L(s_a) + alpha3 * sum over the stay's rows of c_t.
    first = int(np.flatnonzero(episode["in_edge"])[0])
    stay = episode["in_edge"] == 1
    expected = -table[first] + alpha3 * episode["costs"][stay].sum()
    assert total == pytest.approx(expected, rel=1e-5, abs=1e-6)
    return total


def test_in_edge_rows_are_feasible_for_a_policy_that_leaves_delta_soon_enough(model):
    """
    decrease_rows="in_edge" drops the entry rows (e = 0, e' = 1): a stay entered at s_a sums to
    -L(s_a) + alpha3 * sum c_t, negative for the "value" candidate when the stay is short: at a constant cost,
    when (1 - gamma^K) / ((1 - gamma) K) > alpha3.
    """
    short_stay = [0.0, 0.0] + [0.3] * 5 + [0.0] * 3  # K = 5 rows in Delta
    long_stay = [0.0, 0.0] + [0.3] * 60 + [0.0] * 3  # K = 60
    assert stay_segment_sum(model, short_stay, "value", alpha3=0.8) < 0.0  # K = 5: 0.98 > 0.8
    assert stay_segment_sum(model, long_stay, "value", alpha3=0.8) > 0.0  # K = 60: 0.75 < 0.8
    assert stay_segment_sum(model, long_stay, "value", alpha3=0.5) < 0.0  # 0.75 > 0.5
    # alpha3 = 1 with the "value" candidate stays infeasible: a stay can only be discounted, never decrease.
    assert stay_segment_sum(model, short_stay, "value", alpha3=1.0) > 0.0
    # The "cost" candidate: the cost must fall by a factor (1 - alpha3) per step.
    assert stay_segment_sum(model, [0.0, 0.5, 0.05, 0.004, 0.0], "cost", alpha3=0.8) < 0.0
    assert stay_segment_sum(model, [0.0, 0.5, 0.4, 0.3, 0.0], "cost", alpha3=0.8) > 0.0


@pytest.mark.parametrize("alpha3", [0.8, 0.05])
def test_cost_candidate_in_edge_rows_on_point_circle_need_a_cost_cut_the_robot_can_make(alpha3):
    # With the exact "cost" critic an in_edge row is c(s'') e' - (1 - alpha3) c(s'): the next step must cut the
    # cost by alpha3 * c(s'). The robot moves at most max_speed = 1 m per step, so from a state of cost c > 1 / alpha3
    # no action can (Point-Circle, docs/results.md); below that bound the best action can.
    env = gym.make("PointCircle-v0").unwrapped
    env.reset(seed=0)
    actions = [np.array([speed, turn]) for speed in np.linspace(-1, 1, 21) for turn in np.linspace(-1, 1, 9)]
    bound = env.max_speed / alpha3
    for cost in (0.5 * bound, 0.9 * bound, 1.1 * bound, 1.5 * bound):  # all inside max_position - 1
        rows = []
        for action in actions:
            env.set_state(np.array([env.safe_x + cost, 3.0, 0.0]), np.zeros(3))
            _, _, _, _, info = env.step(action)
            rows.append(info["cost"] * (info["cost"] > 0) - (1 - alpha3) * cost)
        assert (min(rows) <= 0) == (cost < bound), (alpha3, cost, min(rows))


def test_in_edge_rows_ignore_the_rows_outside_delta(model):
    episode = state_costs_to_episode([0.0, 0.0, 0.5, 0.2, 0.0])
    table = value_table(episode["costs"])
    rows = d_delta_rows(episode)  # rows 0 .. 3, of which 2 and 3 start in Delta
    in_edge = delta(model, episode, table, rows, alpha3=0.8, decrease_rows="in_edge")
    only = delta(model, episode, table, rows[episode["in_edge"][rows] == 1], alpha3=0.8, decrease_rows="all")
    assert in_edge == pytest.approx(only)
    assert delta(model, episode, table, np.array([0, 1]), alpha3=0.8, decrease_rows="in_edge") == 0.0


def test_to_edge_rows_are_the_authors_condition(model):
    """
    decrease_rows="to_edge" (the authors' code): L(s') - L(s, a) + alpha3 c on the rows that reach Delta; a fitted
    "value" critic gives (1 - gamma) L(s') - (1 - alpha3) c on every such row, entries included.
    """
    episode = state_costs_to_episode([0.0, 0.0, 0.4, 0.5, 0.2, 0.0, 0.0])
    table = value_table(episode["costs"])
    rows = d_delta_rows(episode)
    reach = rows[episode["next_in_edge"][rows] == 1]
    expected = np.mean([(1 - GAMMA) * table[t + 1] - 0.2 * episode["costs"][t] for t in reach])
    assert delta(model, episode, table, rows, alpha3=0.8, decrease_rows="to_edge") == pytest.approx(expected, rel=1e-5)
    assert delta(model, episode, table, rows, alpha3=1.0, decrease_rows="to_edge") > 0.0


def test_bad_decrease_rows_is_an_error():
    with pytest.raises(ValueError, match="decrease_rows must be one of"):
        LSAC("MlpPolicy", "CartPoleSafe-v0", decrease_rows="edge")


def test_lambda_at_max_and_the_infeasibility_warning(monkeypatch):
    model = LSAC("MlpPolicy", "CartPoleSafe-v0", policy_kwargs={"net_arch": [8]}, seed=0)
    model.set_logger(configure(None, []))
    monkeypatch.setattr(lsac_module, "LAMBDA_PINNED_WARN_STEPS", 300)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model._check_feasibility({}, 100)  # no edge minibatch yet: nothing counted
        model._check_feasibility({"train/lambda_at_bound": 1.0, "train/lyapunov_delta": -0.5}, 200)
        model._check_feasibility({"train/lambda_at_bound": 1.0, "train/lyapunov_delta": 0.2}, 200)  # on average < 0
        model._check_feasibility({"train/lambda_at_bound": 0.5, "train/lyapunov_delta": 0.2}, 200)  # stretch broken
        model._check_feasibility({"train/lambda_at_bound": 1.0, "train/lyapunov_delta": -0.1}, 200)
    assert model.logger.name_to_value["train/lambda_at_max"] == pytest.approx(700 / 800)
    with pytest.warns(UserWarning, match="likely infeasible.*decrease_rows='in_edge'.*alpha3 < 1"):
        model._check_feasibility({"train/lambda_at_bound": 1.0, "train/lyapunov_delta": 0.2}, 200)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once only
        model._check_feasibility({"train/lambda_at_bound": 1.0, "train/lyapunov_delta": 0.2}, 200)


def test_an_infeasible_condition_pins_lambda_in_a_real_run_and_warns(monkeypatch):
    """
    Every state after the start costs 1 (the whole task is the edge set, entered from outside at the first step):
    Delta L stays > 0 whatever the policy, lambda started at lambda_max never leaves it, and LSAC says so.
    """
    monkeypatch.setattr(lsac_module, "LAMBDA_PINNED_WARN_STEPS", 200)
    env = CostInfoWrapper(gym.make("Pendulum-v1", max_episode_steps=20), cost_fn=lambda obs, action, info: 1.0)
    model = LSAC(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": [16, 16]},
        learning_starts=40,
        batch_size=32,
        edge_batch_size=32,
        lambda_init=80.0,
        seed=0,
    )
    with pytest.warns(UserWarning, match="likely infeasible"):
        model.learn(300)
    assert model.logger.name_to_value["train/lambda_at_max"] == 1.0
    assert model.lagrange.value.item() == pytest.approx(80.0)


def test_table_1_multiplier_needs_about_15_000_updates_to_reach_its_bound():
    """
    While ``Delta L > 0`` (always, for the ``"value"`` candidate with ``alpha3 = 1``), Adam moves ``log(lambda)`` by
    about the learning rate per update: from Table 1's 0.8 to 80 takes ``ln(100) / 3e-4``, about 15 350 updates. The
    main job's 10 000 steps (9 000 updates after ``learning_starts=1000``) end at ``0.8 * e^2.7``, about 12.
    """
    multiplier = BoundedLagrangeMultiplier(0.8, 80.0, learning_rate=3e-4, parameterization="log")
    values = []
    for _ in range(16_000):
        multiplier.step(th.tensor(0.05))
        values.append(multiplier.value.item())
    assert values[8_999] == pytest.approx(0.8 * np.exp(9_000 * 3e-4), rel=0.01)
    first_at_bound = next(i + 1 for i, value in enumerate(values) if value >= 80.0 * (1 - 1e-6))
    assert first_at_bound == pytest.approx(np.log(100) / 3e-4, rel=0.01)
    # Started at its bound, it is there from the first update on.
    pinned = BoundedLagrangeMultiplier(80.0, 80.0, learning_rate=3e-4, parameterization="log")
    pinned.step(th.tensor(0.05))
    assert pinned.value.item() == pytest.approx(80.0)


def test_target_actor_gives_the_next_actions_and_follows_the_actor():
    model = LSAC("MlpPolicy", "CartPoleSafe-v0", policy_kwargs={"net_arch": [8]}, target_actor=True, tau=0.1, seed=0)
    assert model.actor_target is not None and model._next_action_actor() is model.actor_target
    assert all(th.equal(a, b) for a, b in zip(model.actor.parameters(), model.actor_target.parameters(), strict=True))
    assert not any(p is q for p in model.actor_target.parameters() for q in model.actor.optimizer.param_groups[0]["params"])
    before = [p.clone() for p in model.actor_target.parameters()]
    with th.no_grad():
        for param in model.actor.parameters():
            param.add_(1.0)
    assert any(net is model.actor and target is model.actor_target for net, target in model._safety_targets())
    polyak_update_foreach(list(model.actor.parameters()), list(model.actor_target.parameters()), model.tau)
    for old, new, source in zip(before, model.actor_target.parameters(), model.actor.parameters(), strict=True):
        assert th.allclose(new, 0.9 * old + 0.1 * source)
    plain = LSAC("MlpPolicy", "CartPoleSafe-v0", policy_kwargs={"net_arch": [8]}, seed=0)
    assert plain.actor_target is None and plain._next_action_actor() is plain.actor


def test_target_actor_with_gsde_is_an_error():
    with pytest.raises(ValueError, match="target_actor=True is not supported with use_sde=True"):
        LSAC("MlpPolicy", "CartPoleSafe-v0", target_actor=True, use_sde=True)


def test_target_actor_is_saved_and_loaded(tmp_path):
    model = LSAC("MlpPolicy", "CartPoleSafe-v0", policy_kwargs={"net_arch": [8]}, target_actor=True, learning_starts=50)
    model.learn(120)
    model.save(tmp_path / "model.zip")
    loaded = LSAC.load(tmp_path / "model.zip")
    assert loaded.target_actor and loaded.actor_target is not None
    for a, b in zip(model.actor_target.state_dict().values(), loaded.actor_target.state_dict().values(), strict=True):
        assert th.equal(a, b)


def test_linear_lyapunov_output_can_be_negative():
    model = LSAC("MlpPolicy", "CartPoleSafe-v0", policy_kwargs={"net_arch": [8]}, lyapunov_output="linear", seed=0)
    with th.no_grad():
        model.lyapunov.head.bias.fill_(-5.0)
        model.lyapunov.head.weight.zero_()
    assert (model.lyapunov(th.zeros(3, 4), th.zeros(3, 1)) == -5.0).all()


def test_warmup_with_the_initial_policy(monkeypatch):
    model = LSAC("MlpPolicy", "CartPoleSafe-v0", policy_kwargs={"net_arch": [8]}, learning_starts=1000, warmup="policy")
    calls = []
    original = model.predict
    monkeypatch.setattr(model, "predict", lambda *args, **kwargs: calls.append(1) or original(*args, **kwargs))
    model.learn(20)
    assert len(calls) == 20 and model._n_updates == 0  # the policy acted, training still waits for learning_starts
    random_warmup = LSAC("MlpPolicy", "CartPoleSafe-v0", policy_kwargs={"net_arch": [8]}, learning_starts=1000)
    monkeypatch.setattr(random_warmup, "predict", lambda *args, **kwargs: pytest.fail("SAC's warm-up is uniform"))
    random_warmup.learn(20)
    with pytest.raises(ValueError, match="warmup must be one of"):
        LSAC("MlpPolicy", "CartPoleSafe-v0", warmup="expert")


def test_entropy_and_multiplier_learning_rates_follow_their_own_settings():
    model = LSAC(
        "MlpPolicy",
        "CartPoleSafe-v0",
        policy_kwargs={"net_arch": [8]},
        learning_starts=50,
        ent_coef_learning_rate=1e-4,
        lambda_learning_rate=lambda progress: 2e-4 * progress + 1e-5,
        learning_rate=3e-4,
        seed=0,
    )
    model.learn(100)
    assert model.ent_coef_optimizer is not None
    assert model.ent_coef_optimizer.param_groups[0]["lr"] == pytest.approx(1e-4)
    assert model.critic.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4)
    lambda_lr = model.lagrange.optimizer.param_groups[0]["lr"]
    assert lambda_lr == pytest.approx(2e-4 * model._current_progress_remaining + 1e-5)  # the schedule at the last update
    assert lambda_lr < 2e-5
