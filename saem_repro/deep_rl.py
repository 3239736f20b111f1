"""Deep-RL anchors: PPO and RecurrentPPO (Stable-Baselines3) on the package's POMDPs.

What a user would pick instead of SAEM: PPO with a memoryless MLP policy on the observation
(Stable-Baselines3 one-hot encodes a ``Discrete`` observation, so the policy is a table
``pi(u | o)`` written as a network), and RecurrentPPO (sb3-contrib) with an LSTM memory.
Both train through the package's Gymnasium environments (:func:`saem_repro.gym.from_pomdp`)
with ``gamma`` = the model's discount; episodes never terminate there, so training uses a
time limit of ``train_horizon`` steps (truncation, which PPO bootstraps from the value
function).

Scores, at the checkpoints of a learning curve on the environment-step axis:

* PPO: the policy read out per observation (:func:`read_out_policy`: the action
  probabilities of every observation's one-hot, shape (n_observations, n_actions)) and
  evaluated **exactly** with the memoryless evaluator
  (:func:`saem_repro.evaluation.memoryless_value.make_value_function`), comparable with the
  memoryless optimum; also the exact value of its greedy (arg-max) table.
* RecurrentPPO: the discounted return ``sum_{t<=H} gamma^t r_t`` of ``eval_episodes``
  simulated episodes (:func:`saem_repro.evaluation.simulate.simulate_agent_returns`,
  stochastic actions, LSTM state carried), with its 95 % interval; the truncation bias is at
  most ``gamma^(H+1) r_max / (1 - gamma)`` (H = 200, gamma = 0.95: below 7e-4).

Determinism: one torch thread (``torch.set_num_threads(1)``), ``device="cpu"``, the library's
``seed`` (Python, NumPy and torch generators and the environments), and the evaluation's
torch draws in a forked generator seeded from (seed, checkpoint) so that evaluating does not
perturb training. On one machine and one torch build a (config, seed) then reproduces its
tables bit for bit (tested); across torch versions, CPUs (vector instruction sets) or thread
counts, floating-point reductions may differ, so only the statistics are comparable there.

Stable-Baselines3, sb3-contrib and torch are the optional extra ``deep``
(``pip install -e ".[deep]"``); :func:`require_sb3` raises one line naming it when absent.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from saem_repro.errors import ArgumentError
from saem_repro.evaluation.memoryless_value import make_value_function
from saem_repro.evaluation.simulate import mean_interval, simulate_agent_returns
from saem_repro.models.tabular import TabularModel

__all__ = [
    "ALGOS",
    "PARAMS",
    "MissingExtraError",
    "require_sb3",
    "read_out_policy",
    "ppo_action_probabilities",
    "lstm_actor",
    "train_curve",
]

#: Algorithm name -> (library class path, policy).
ALGOS = {
    "ppo": ("stable_baselines3:PPO", "MlpPolicy"),
    "recurrent_ppo": ("sb3_contrib:RecurrentPPO", "MlpLstmPolicy"),
}
#: Hyper-parameters a setting may give (the rest stay the library's defaults); ``n_envs`` is
#: the number of environments stepped together (one rollout = n_envs * n_steps steps).
PARAMS = (
    "n_envs",
    "learning_rate",
    "n_steps",
    "batch_size",
    "n_epochs",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "net_arch",
    "lstm_hidden_size",
)
EXTRA_HINT = 'the deep-RL anchors need the optional extra: pip install -e ".[deep]"'


class MissingExtraError(ArgumentError, ImportError):
    """Stable-Baselines3, sb3-contrib or torch is not installed."""


def require_sb3():
    """Import and return ``(torch, PPO, RecurrentPPO)``; one-line :class:`MissingExtraError` if absent."""
    try:
        import torch
        from sb3_contrib import RecurrentPPO
        from stable_baselines3 import PPO
    except ImportError as exc:
        raise MissingExtraError(f"{EXTRA_HINT} ({exc.name or exc} is missing)") from None
    return torch, PPO, RecurrentPPO


def read_out_policy(action_probabilities, n_inputs: int) -> np.ndarray:
    """The memoryless policy table of an agent: row ``o`` = its action probabilities for
    observation ``o``.

    Parameters
    ----------
    action_probabilities : callable
        ``observations (n,) int64 -> probabilities (n, A)``.
    n_inputs : int
        Number of observations O.

    Returns
    -------
    numpy.ndarray, shape (O, A)
        ``pi[o, u] = action_probabilities([o])[0, u]``, float64, each row renormalised
        (float32 networks sum to 1 within ~1e-7).
    """
    probs = np.asarray(action_probabilities(np.arange(int(n_inputs), dtype=np.int64)), dtype=np.float64)
    if probs.ndim != 2 or probs.shape[0] != n_inputs:
        raise ValueError(f"action_probabilities: expected shape ({n_inputs}, A), got {probs.shape}")
    if not np.all(np.isfinite(probs)) or probs.min() < 0:
        raise ValueError("action_probabilities: entries must be finite and >= 0")
    total = probs.sum(axis=1, keepdims=True)
    if np.any(np.abs(total - 1) > 1e-4):
        raise ValueError(f"action_probabilities: rows must sum to 1, got {total.ravel().tolist()}")
    return probs / total


def ppo_action_probabilities(agent):
    """``observations (n,) -> (n, A)``: the action distribution of a Stable-Baselines3
    actor-critic without memory (its policy one-hot encodes a Discrete observation)."""
    torch, _, _ = require_sb3()

    def probs(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            tensor, _ = agent.policy.obs_to_tensor(np.asarray(obs))
            return agent.policy.get_distribution(tensor).distribution.probs.cpu().numpy()

    return probs


def lstm_actor(agent):
    """``act(o, first) -> u`` for :func:`simulate_agent_returns`: the recurrent policy's
    stochastic actions, its LSTM state carried between calls and reset where ``first``."""
    state = None

    def act(obs: np.ndarray, first: np.ndarray) -> np.ndarray:
        nonlocal state
        actions, state = agent.predict(obs, state=state, episode_start=first, deterministic=False)
        return actions

    return act


def _check_params(params: Mapping) -> dict:
    unknown = sorted(set(params) - set(PARAMS))
    if unknown:
        raise ArgumentError(f"params: unknown hyper-parameter {unknown[0]!r} (known: {', '.join(PARAMS)})")
    return dict(params)


def _make_agent(algo: str, model: TabularModel, params: Mapping, seed: int, train_horizon: int):
    """The library's agent on ``n_envs`` copies of the environment, seeded with ``seed``."""
    from gymnasium.wrappers import TimeLimit
    from stable_baselines3.common.env_util import make_vec_env

    from saem_repro.gym import from_pomdp

    torch, PPO, RecurrentPPO = require_sb3()
    torch.set_num_threads(1)
    kwargs = _check_params(params)
    n_envs = int(kwargs.pop("n_envs", 1))
    policy_kwargs = {k: kwargs.pop(k) for k in ("net_arch", "lstm_hidden_size") if k in kwargs}
    if "lstm_hidden_size" in policy_kwargs and algo != "recurrent_ppo":
        raise ArgumentError(f"params: lstm_hidden_size applies to recurrent_ppo only, not {algo!r}")
    env = make_vec_env(lambda: TimeLimit(from_pomdp(model), int(train_horizon)), n_envs=n_envs, seed=seed)
    cls = {"ppo": PPO, "recurrent_ppo": RecurrentPPO}[algo]
    return cls(
        ALGOS[algo][1],
        env,
        gamma=model.discount,
        seed=seed,
        device="cpu",
        policy_kwargs=policy_kwargs or None,
        **kwargs,
    )


def _score(algo, agent, model, value, seed, k, eval_episodes, eval_horizon) -> dict:
    """The checkpoint's scores (module docstring); torch draws forked, seeded (seed, k)."""
    torch, _, _ = require_sb3()
    if algo == "ppo":
        pi = read_out_policy(ppo_action_probabilities(agent), model.n_policy_inputs)
        greedy = np.eye(model.n_actions)[pi.argmax(axis=1)]
        return {"value": value(pi), "interval": 0.0, "greedy_value": value(greedy), "estimate": "exact"}
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(np.random.SeedSequence([seed, k]).generate_state(1)[0]))
        rng = np.random.default_rng([seed, k, 1])
        ret = simulate_agent_returns(model, lstm_actor(agent), eval_episodes, eval_horizon, rng)
    mean, half = mean_interval(ret)
    return {"value": mean, "interval": half, "greedy_value": np.nan, "estimate": "simulated"}


def train_curve(
    model: TabularModel,
    algo: str,
    params: Mapping,
    seed: int,
    checkpoints: Sequence[int],
    *,
    train_horizon: int = 200,
    eval_episodes: int = 1000,
    eval_horizon: int = 300,
) -> pd.DataFrame:
    """Train one agent and score it at every checkpoint (environment steps).

    Training stops at the first whole rollout at or past each checkpoint (one rollout =
    ``n_envs * n_steps`` steps), so ``steps`` is the number actually taken; ``wall_s`` and
    ``cpu_s`` are the cumulative training times (process CPU time: comparable on a loaded
    machine), scoring excluded.

    Returns
    -------
    pandas.DataFrame
        One row per checkpoint: ``checkpoint, steps, value, interval, greedy_value,
        estimate, wall_s, cpu_s`` (``interval``: half-width of the 95 % interval of a
        simulated value, 0 for an exact one).
    """
    if algo not in ALGOS:
        raise ArgumentError(f"algo: expected one of {sorted(ALGOS)}, got {algo!r}")
    targets = sorted({int(c) for c in checkpoints})
    if not targets or targets[0] < 1:
        raise ArgumentError(f"checkpoints: expected positive step counts, got {list(checkpoints)}")
    agent = _make_agent(algo, model, params, seed, train_horizon)
    value = make_value_function(model)
    rows, wall, cpu = [], 0.0, 0.0
    for k, target in enumerate(targets):
        if agent.num_timesteps < target:
            w0, c0 = time.perf_counter(), time.process_time()
            agent.learn(target - agent.num_timesteps, reset_num_timesteps=k == 0)
            wall += time.perf_counter() - w0
            cpu += time.process_time() - c0
        score = _score(algo, agent, model, value, seed, k, eval_episodes, eval_horizon)
        rows.append(
            {"checkpoint": target, "steps": int(agent.num_timesteps), **score, "wall_s": wall, "cpu_s": cpu}
        )
    return pd.DataFrame(rows)
