"""The *Tiger* POMDP (Kaelbling, Littman & Cassandra 1998), built from its parameters.

A tiger is behind the left or the right door. The agent may ``listen`` (cost 1) and hears
the tiger on the correct side with probability :data:`LISTEN_ACCURACY` = 0.85, or open a
door: the tiger's door costs 100, the other door pays 10. Opening either door resets the
problem: the tiger is placed behind a uniformly chosen door (the file's ``T: open-left
uniform``), and the observation after opening is uninformative (uniform). ``gamma = 0.95``.

States ``tiger-left`` (0), ``tiger-right`` (1); actions ``listen`` (0), ``open-left`` (1),
``open-right`` (2); observations ``obs-left`` (0, "heard the tiger on the left"),
``obs-right`` (1). The start distribution is uniform.

In the conventions of :class:`saem_repro.models.tabular.TabularModel`:

* ``P[listen] = I``; ``P[open-*, s, :] = (1/2, 1/2)``;
* ``R[listen, s, :] = -1``; ``R[open-left, tiger-left, :] = -100``,
  ``R[open-left, tiger-right, :] = +10`` and symmetrically for ``open-right``;
* ``O[listen, s', o] = 0.85`` if ``o`` names ``s'``'s side, else 0.15; ``O[open-*] = 1/2``.

The project draws a first observation ``o_0`` before the first action from
``TabularModel.initial_observation``, the average of ``O[a, s_0, :]`` over actions: for
Tiger that is a correct hint with probability ``(0.85 + 0.5 + 0.5) / 3 = 0.6167``. The
literature's optimum 19.37 is the value at the uniform belief *without* that hint; see
:mod:`saem_repro.planners.perseus` for both conventions.
"""

from __future__ import annotations

import numpy as np

from saem_repro.models.tabular import TabularModel

STATE_NAMES = ("tiger-left", "tiger-right")
ACTION_NAMES = ("listen", "open-left", "open-right")
OBSERVATION_NAMES = ("obs-left", "obs-right")

LISTEN, OPEN_LEFT, OPEN_RIGHT = 0, 1, 2
#: Probability of hearing the tiger on its own side when listening.
LISTEN_ACCURACY = 0.85
LISTEN_COST = -1.0
TIGER_PENALTY = -100.0
TREASURE_REWARD = 10.0
DISCOUNT = 0.95


def tiger(discount: float = DISCOUNT, listen_accuracy: float = LISTEN_ACCURACY) -> TabularModel:
    """Build the Tiger POMDP (arrays as in the module docstring).

    Parameters
    ----------
    discount : float
        ``gamma`` in (0, 1); 0.95 in the classic problem.
    listen_accuracy : float
        ``P(o = tiger's side | listen)``, in [0, 1].
    """
    p = float(listen_accuracy)
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"tiger: listen_accuracy {listen_accuracy!r} is not in [0, 1]")
    n_s, n_a, n_o = 2, 3, 2
    P = np.empty((n_a, n_s, n_s))
    P[LISTEN] = np.eye(n_s)
    P[OPEN_LEFT] = P[OPEN_RIGHT] = 0.5  # reset: the tiger is placed anew

    R = np.empty((n_a, n_s, n_s))
    R[LISTEN] = LISTEN_COST
    # Opening the door the tiger is behind (state index == door index) is penalised.
    for a, door in ((OPEN_LEFT, 0), (OPEN_RIGHT, 1)):
        for s in range(n_s):
            R[a, s, :] = TIGER_PENALTY if s == door else TREASURE_REWARD

    O = np.empty((n_a, n_s, n_o))
    O[LISTEN] = np.where(np.eye(n_s, n_o) == 1.0, p, 1.0 - p)
    O[OPEN_LEFT] = O[OPEN_RIGHT] = 0.5

    return TabularModel(
        P=P,
        R=R,
        start=np.full(n_s, 0.5),
        discount=discount,
        O=O,
        name="tiger",
        state_names=STATE_NAMES,
        action_names=ACTION_NAMES,
        observation_names=OBSERVATION_NAMES,
    )
