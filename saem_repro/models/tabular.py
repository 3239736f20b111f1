"""One immutable tabular model type for MDPs and POMDPs.

Conventions (used everywhere in the package):

* ``P[a, s, s2]`` -- probability of moving to ``s2`` when action ``a`` is taken in ``s``.
* ``R[a, s, s2]`` -- reward received on that transition (expected over the observation
  when a ``.pomdp`` file makes rewards depend on it).
* ``O[a, s2, o]`` -- probability of observing ``o`` on *arrival* in ``s2`` after ``a``
  (``None`` for a fully observable MDP).
* ``start[s]`` -- distribution of the first state ``x_0``.
* The first observation ``o_0`` has no preceding action; it is drawn from
  :attr:`TabularModel.initial_observation`, the average of ``O[a, s0, :]`` over actions
  (identical to ``O[a, s0, :]`` whenever, as in Hallway, observations do not depend on
  the action).
* ``r[s, a] = sum_s2 P[a, s, s2] R[a, s, s2]`` is the expected immediate reward.

Construction validates everything once; errors name the offending array and row.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from saem_repro.errors import DiscountError, ModelError
from saem_repro.models.arrays import axis_length, reject_first

__all__ = ["TabularModel", "ModelError", "ROW_SUM_ATOL", "MAX_ABS_REWARD", "check_rewards"]

#: Rows of stochastic matrices must sum to one within this absolute tolerance. The
#: canonical ``.pomdp`` files print probabilities with six decimals, so their rows are
#: off by up to a few 1e-6; 1e-5 accepts them and still rejects any real mistake.
ROW_SUM_ATOL = 1e-5


#: Largest reward magnitude accepted. Values sum rewards over ~1/(1 - gamma) steps and the
#: reward scaling takes differences of rewards; below 1e100 neither can overflow float64
#: for any discount a float can tell from 1, while larger numbers are a mistake in a file.
MAX_ABS_REWARD = 1e100


def require_discounted(model: TabularModel, method: str) -> None:
    """Raise :class:`DiscountError` unless ``model.discount < 1``.

    Reading a model accepts ``gamma`` in [0, 1] (as pomdp-solve does); whether a method
    applies is checked where the method starts, with this one-line message.
    """
    if model.discount >= 1.0:
        raise DiscountError(
            f"discount {model.discount!r}: {method} needs gamma < 1 (model {model.name!r} is undiscounted); "
            "use the finite-horizon variant instead (saem-repro run --variant finite --horizon H)"
        )


def _as_float_array(name: str, x, ndim: int) -> np.ndarray:
    arr = np.array(x, dtype=np.float64, copy=True)
    if arr.ndim != ndim:
        raise ModelError(f"{name}: expected a {ndim}-d array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        idx = [int(i) for i in np.argwhere(~np.isfinite(arr))[0]]
        raise ModelError(f"{name}{idx}: value is not finite")
    return arr


def _check_magnitude(name: str, arr: np.ndarray) -> None:
    big = np.argwhere(np.abs(arr) > MAX_ABS_REWARD)
    if big.size:
        idx = [int(i) for i in big[0]]
        raise ModelError(f"{name}{idx} = {float(arr[tuple(idx)])!r}: magnitude above {MAX_ABS_REWARD:g}")


def _check_stochastic(name: str, arr: np.ndarray, index_names: str) -> None:
    """Entries in [0, 1] and last axis summing to 1; error names the first bad row."""
    reject_first(
        (arr < 0.0) | (arr > 1.0),
        lambda idx: ModelError(f"{name}[{idx}] = {arr[idx]!r} is not a probability in [0, 1]"),
    )
    sums = arr.sum(axis=-1)
    reject_first(
        np.abs(sums - 1.0) > ROW_SUM_ATOL,
        lambda idx: ModelError(
            f"{name} row {index_names}={idx if len(idx) > 1 else idx[0]} sums to "
            f"{sums[idx]:.8g}, not 1 (tolerance {ROW_SUM_ATOL:g})"
        ),
    )


def _names(kind: str, given, n: int) -> tuple[str, ...]:
    if given is None:
        return tuple(str(i) for i in range(n))
    names = tuple(str(x) for x in given)
    if len(names) != n:
        raise ModelError(f"{kind}_names: expected {n} names, got {len(names)}")
    if len(set(names)) != n:
        raise ModelError(f"{kind}_names: names are not unique")
    return names


@dataclass(frozen=True, eq=False)
class TabularModel:
    """A finite MDP (``O is None``) or POMDP with arrays in the conventions above.

    Arrays are copied to float64 and made read-only, so a model can be shared freely
    between the sampler, the evaluator and the workflow without defensive copies.
    """

    P: np.ndarray
    R: np.ndarray
    start: np.ndarray
    discount: float
    O: np.ndarray | None = None
    name: str = "model"
    state_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None
    observation_names: tuple[str, ...] | None = None
    r: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        P = _as_float_array("P", self.P, 3)
        n_actions, n_states, n_states2 = P.shape
        if n_states != n_states2:
            raise ModelError(f"P: expected shape (A, S, S), got {P.shape}")
        if n_actions == 0 or n_states == 0:
            raise ModelError(f"P: empty shape {P.shape}")
        _check_stochastic("P", P, "(a, s)")

        R = _as_float_array("R", self.R, 3)
        if R.shape != P.shape:
            raise ModelError(f"R: expected shape {P.shape} like P, got {R.shape}")
        _check_magnitude("R", R)

        start = _as_float_array("start", self.start, 1)
        if start.shape != (n_states,):
            raise ModelError(f"start: expected shape ({n_states},), got {start.shape}")
        _check_stochastic("start", start, "")

        discount = float(self.discount)
        # [0, 1] as in pomdp-solve: gamma = 1 is a valid (undiscounted) model; methods that
        # need gamma < 1 (infinite-horizon SAEM, the discounted evaluators) check it.
        if not 0.0 <= discount <= 1.0:
            raise ModelError(f"discount: {discount!r} is not in [0, 1]")

        O = None
        n_obs = 0
        if self.O is not None:
            O = _as_float_array("O", self.O, 3)
            if O.shape[:2] != (n_actions, n_states) or O.shape[2] == 0:
                raise ModelError(f"O: expected shape ({n_actions}, {n_states}, n_obs), got {O.shape}")
            _check_stochastic("O", O, "(a, s')")
            n_obs = O.shape[2]

        r = np.einsum("ast,ast->sa", P, R)
        for arr in (P, R, start, r) + ((O,) if O is not None else ()):
            arr.setflags(write=False)
        set_ = object.__setattr__
        set_(self, "P", P)
        set_(self, "R", R)
        set_(self, "start", start)
        set_(self, "discount", discount)
        set_(self, "O", O)
        set_(self, "r", r)
        set_(self, "state_names", _names("state", self.state_names, n_states))
        set_(self, "action_names", _names("action", self.action_names, n_actions))
        if O is not None:
            set_(self, "observation_names", _names("observation", self.observation_names, n_obs))
        elif self.observation_names is not None:
            raise ModelError("observation_names given for a model without O")

    # -- sizes -------------------------------------------------------------------------
    n_states = axis_length("P", 1, "Number of states (axis 1 of ``P[a, s, s']``).")
    n_actions = axis_length("P", 0, "Number of actions (axis 0 of ``P[a, s, s']``).")

    @property
    def n_observations(self) -> int:
        """Number of observations; for an MDP the state itself is observed."""
        return self.O.shape[2] if self.O is not None else self.n_states

    @property
    def is_pomdp(self) -> bool:
        return self.O is not None

    @property
    def n_policy_inputs(self) -> int:
        """Rows of a policy table: observations for a POMDP, states for an MDP."""
        return self.n_observations

    # -- derived distributions -----------------------------------------------------------
    @property
    def initial_observation(self) -> np.ndarray:
        """``Z0[s, o]``: distribution of the first observation given the start state.

        There is no action before ``x_0``; we average ``O[a, s, :]`` over actions. For an
        MDP this is the identity (the state is observed).
        """
        if self.O is None:
            return np.eye(self.n_states)
        return self.O.mean(axis=0)

    @property
    def reward_range(self) -> tuple[float, float]:
        """Smallest and largest reward on any possible transition."""
        possible = self.P > 0
        vals = self.R[possible]
        return float(vals.min()), float(vals.max())

    def reward_scaling(self) -> tuple[float, float]:
        """``(offset, scale)`` mapping rewards into [0, 1]: ``r01 = (r - offset) / scale``.

        The likelihood interpretation (eq. 5) needs ``p(R=1 | x, u) = r in [0, 1]``. An
        affine map changes every policy's value by the same affine map
        ``V = scale * V01 + offset / (1 - gamma)``, so the optimisation problem is
        unchanged; :func:`unscale_value` converts back to original units. When all rewards
        are already in [0, 1] (Hallway) the map is the identity; when the smallest reward is
        0 (chain) only the scale is applied.
        """
        lo, hi = self.reward_range
        if lo >= 0.0 and hi <= 1.0:
            return 0.0, 1.0
        offset = min(lo, 0.0)
        scale = hi - offset
        if scale <= 0.0:
            scale = 1.0
        return offset, scale

    def scaled_rewards(self) -> np.ndarray:
        """``R`` mapped into [0, 1] with :meth:`reward_scaling` (a new writable array)."""
        offset, scale = self.reward_scaling()
        return np.clip((self.R - offset) / scale, 0.0, 1.0)

    def unscale_value(self, value01: float | np.ndarray) -> float | np.ndarray:
        """Convert a value computed with scaled rewards back to original reward units.

        Needs ``discount < 1`` (the offset term is ``offset / (1 - gamma)``).
        """
        if self.discount >= 1.0:
            raise ModelError(
                f"discount {self.discount!r}: the discounted value needs gamma < 1 (undiscounted model)"
            )
        offset, scale = self.reward_scaling()
        return scale * value01 + offset / (1.0 - self.discount)

    def with_discount(self, discount: float) -> TabularModel:
        """The same model with another discount factor."""
        return TabularModel(
            P=self.P,
            R=self.R,
            start=self.start,
            discount=discount,
            O=self.O,
            name=self.name,
            state_names=self.state_names,
            action_names=self.action_names,
            observation_names=self.observation_names,
        )

    def uniform_policy(self) -> np.ndarray:
        """The uniformly random policy table, shape (n_policy_inputs, n_actions)."""
        return np.full((self.n_policy_inputs, self.n_actions), 1.0 / self.n_actions)

    def __repr__(self) -> str:
        kind = "POMDP" if self.is_pomdp else "MDP"
        obs = f", {self.n_observations} observations" if self.is_pomdp else ""
        return (
            f"TabularModel({self.name!r}: {kind}, {self.n_states} states, "
            f"{self.n_actions} actions{obs}, discount={self.discount})"
        )


def check_rewards(model: TabularModel, rewards) -> np.ndarray:
    """``rewards`` checked as a replacement for ``model.R`` (``model.R`` itself if ``None``).

    Parameters
    ----------
    model : TabularModel
    rewards : array_like, shape (A, S, S), optional
        ``rewards[a, s, s2]``, e.g. ``model.scaled_rewards()``.

    Returns
    -------
    numpy.ndarray, shape (A, S, S)
    """
    if rewards is None:
        return model.R
    arr = np.asarray(rewards, dtype=np.float64)
    if arr.shape != model.R.shape:
        raise ModelError(f"rewards: expected shape {model.R.shape} like model.R, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError("rewards: contains non-finite values")
    return arr
