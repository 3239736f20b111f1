"""The *Hallway* POMDP (Littman, Cassandra & Kaelbling 1995), generated from its map.

This module rebuilds the benchmark that circulates as ``Hallway.pomdp`` from a map string
and a handful of named noise parameters; no table of the file's numbers is embedded and the
file is never read here (``tests/test_hallway.py`` compares the two entry by entry).

Map
---
::

    ...........      row 0: the hallway, cells c0 .. c10 (columns 0 .. 10)
    ##.#.#.#G##      row 1: dead-end rooms c11, c12, c13 below columns 2, 4, 6,
                            and the goal c14 (``G``) below column 8

``.`` is a free cell, ``G`` the goal cell, ``#`` (and everything outside the grid) is wall.
Cells are numbered in row-major reading order of the free cells, which gives the 15 cells
above. Row 0 is drawn on top; "north" is up.

States (60)
-----------
``s = 4 * cell + heading`` with headings ``0 = N, 1 = E, 2 = S, 3 = W`` (clockwise), named
``"c<cell>-<heading>"`` (e.g. ``"c3-E"``). The goal states are ``c14-N .. c14-W`` = 56 .. 59.
:func:`state_cell_heading` returns the map row, column and heading of a state.

Actions (5)
-----------
Every action is a distribution over *manoeuvres* ``(move, turn)``: ``move`` is the direction
of a one-cell step relative to the current heading (``0`` ahead, ``+1`` right, ``2`` behind,
``-1`` left, or ``None`` for no step) and ``turn`` the change of heading (``+1`` = 90 degrees
clockwise). A manoeuvre whose step would enter a wall does nothing at all -- the state,
including the heading, is unchanged (the file never turns a blocked robot).

====  ===============  =================================================================
  a    name             manoeuvre distribution (parameter ``ACTION_MANOEUVRES``)
====  ===============  =================================================================
  0    ``stay``         no step, no turn: 1
  1    ``forward``      step ahead keeping the heading 0.8; step left ending facing left
                        0.05; step right ending facing right 0.05; step back ending facing
                        back 0.025; step back keeping the heading 0.025; nothing 0.05
  2    ``turn-right``   turn +1: 0.7; no turn, turn 2, turn -1: 0.1 each
  3    ``turn-around``  turn 2: 0.6; turn +1, turn -1: 0.15 each; no turn 0.1
  4    ``turn-left``    turn -1: 0.7; no turn, turn +1, turn 2: 0.1 each
====  ===============  =================================================================

The sideways and backward slips of ``forward`` read as "turn, then step ahead" (left, right,
around), plus one "step back without turning"; this is what makes the file's forward rows
such as ``0.8 / 0.15 / 0.025 / 0.025`` (c1 facing E: ahead, blocked slips + nothing, the two
halves of the backward step). Turns never collide with anything.

Goal and reset: from a goal state every action moves to the start distribution, which is
uniform over the 56 non-goal states. Reward is 1 on every transition *into* a goal state
and 0 otherwise; ``gamma = 0.95``.

Observations (21)
-----------------
Observations depend only on the state arrived in, not on the action.

* ``0 .. 15`` -- wall readings. Four independent sensors look ahead (F), right (R), behind
  (B) and left (L); observation ``8 F + 4 R + 2 B + 1 L`` where each letter is 1 if that
  sensor reports a wall. A wall is reported as a wall with probability ``P_WALL_SEEN = 0.9``
  and an opening as an opening with probability ``P_OPEN_SEEN = 0.95``, so e.g. c0 facing N
  (walls ahead, behind, left; opening right) reads ``F-BL`` = 11 with probability
  ``0.9**3 * 0.95 = 0.69255``. Named ``"walls_FRBL"`` (a valid .pomdp identifier) with ``-`` for a reported opening.
* ``16 .. 19`` -- landmarks: standing in a cell whose southern neighbour is free (the
  doorways of c11, c12, c13 and of the goal, i.e. hallway cells c2, c4, c6, c8) and facing
  south (``LANDMARK_HEADING``), the agent sees that doorway's own landmark with probability
  1, numbered left to right. Named ``"landmark-c<cell>"``. Looking out of a room into the
  hallway gives an ordinary wall reading.
* ``20`` -- ``"goal"``, seen with probability 1 in every goal state and nowhere else.

Known differences from the file (all printing artefacts, not model structure; see the test)
---------------------------------------------------------------------------------------
The file prints probabilities *truncated* to six decimals (``0.731025 -> 0.731024``) and then
makes each row sum to one by putting the rounding remainder into a single entry: the first
entry of the start distribution and of the goal-reset rows (``0.017865`` instead of
``1/56 = 0.0178571``) and the all-walls entry ``15`` of each wall-reading row (e.g.
``0.036464`` instead of ``0.9**3 * 0.05 = 0.03645``). This module builds the exact values.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from saem_repro.models.tabular import TabularModel

#: The map, one string per row (see the module docstring).
HALLWAY_MAP = "\n".join(
    (
        "...........",
        "##.#.#.#G##",
    )
)

FREE, GOAL, WALL = ".", "G", "#"

#: Headings in index order (clockwise from north) and their (row, column) step.
HEADINGS = ("N", "E", "S", "W")
HEADING_STEP = ((-1, 0), (0, 1), (1, 0), (0, -1))
N_HEADINGS = len(HEADINGS)

ACTION_NAMES = ("stay", "forward", "turn-right", "turn-around", "turn-left")

#: ``ACTION_MANOEUVRES[a]`` maps a manoeuvre ``(move, turn)`` to its probability. ``move`` is
#: the step direction relative to the heading (``None`` = no step), ``turn`` the heading
#: change in quarter turns clockwise. A manoeuvre whose step is blocked leaves the state
#: unchanged.
ACTION_MANOEUVRES: tuple[Mapping[tuple[int | None, int], float], ...] = (
    {(None, 0): 1.0},
    {
        (0, 0): 0.8,  # step ahead
        (-1, -1): 0.05,  # slip: turn left, then step
        (1, 1): 0.05,  # slip: turn right, then step
        (2, 2): 0.025,  # slip: turn around, then step
        (2, 0): 0.025,  # slip: step back without turning
        (None, 0): 0.05,
    },  # nothing happens
    {(None, 1): 0.7, (None, 0): 0.1, (None, 2): 0.1, (None, -1): 0.1},
    {(None, 2): 0.6, (None, 1): 0.15, (None, -1): 0.15, (None, 0): 0.1},
    {(None, -1): 0.7, (None, 0): 0.1, (None, 1): 0.1, (None, 2): 0.1},
)

#: Probability that a wall sensor reports a wall that is there.
P_WALL_SEEN = 0.9
#: Probability that a wall sensor reports an opening that is there.
P_OPEN_SEEN = 0.95
#: Sensors in bit order (most significant first), as directions relative to the heading.
SENSOR_DIRECTIONS = (0, 1, 2, -1)  # F, R, B, L
SENSOR_LETTERS = "FRBL"
N_WALL_OBSERVATIONS = 2 ** len(SENSOR_DIRECTIONS)
#: Facing this heading towards a free neighbour in the row below shows a landmark.
LANDMARK_HEADING = HEADINGS.index("S")

DISCOUNT = 0.95
GOAL_REWARD = 1.0


def _parse_map(text: str) -> tuple[np.ndarray, list[tuple[int, int]], int]:
    """Grid of characters, free cells in row-major order, and the goal cell's index."""
    rows = text.split("\n")
    width = max(len(r) for r in rows)
    grid = np.array([list(r.ljust(width, WALL)) for r in rows])
    bad = set(grid.ravel()) - {FREE, GOAL, WALL}
    if bad:
        raise ValueError(f"HALLWAY_MAP: unknown map characters {sorted(bad)!r}")
    cells = [(int(r), int(c)) for r, c in zip(*np.nonzero(grid != WALL))]
    goals = [i for i, (r, c) in enumerate(cells) if grid[r, c] == GOAL]
    if len(goals) != 1:
        raise ValueError(f"HALLWAY_MAP: expected exactly one goal cell {GOAL!r}, found {len(goals)}")
    return grid, cells, goals[0]


_GRID, CELLS, GOAL_CELL_INDEX = _parse_map(HALLWAY_MAP)
N_CELLS = len(CELLS)
N_STATES = N_CELLS * N_HEADINGS
#: (row, column) of the goal cell on the map.
GOAL_CELL = CELLS[GOAL_CELL_INDEX]
GOAL_STATES = tuple(GOAL_CELL_INDEX * N_HEADINGS + h for h in range(N_HEADINGS))
#: Per state: map row, map column, heading index (arrays for plotting).
STATE_ROW = np.repeat([r for r, _ in CELLS], N_HEADINGS)
STATE_COL = np.repeat([c for _, c in CELLS], N_HEADINGS)
STATE_HEADING = np.tile(np.arange(N_HEADINGS), N_CELLS)
for _arr in (STATE_ROW, STATE_COL, STATE_HEADING):
    _arr.setflags(write=False)


def state_index(cell: int, heading: int | str) -> int:
    """State number of ``cell`` (0..14) with ``heading`` (index or one of ``N E S W``)."""
    h = HEADINGS.index(heading) if isinstance(heading, str) else int(heading)
    if not (0 <= cell < N_CELLS and 0 <= h < N_HEADINGS):
        raise ValueError(f"state_index: no state for cell={cell!r}, heading={heading!r}")
    return cell * N_HEADINGS + h


def state_cell_heading(s: int) -> tuple[int, int, int]:
    """``(row, col, heading)`` of state ``s`` on :data:`HALLWAY_MAP` (heading 0=N .. 3=W)."""
    if not 0 <= s < N_STATES:
        raise ValueError(f"state_cell_heading: state {s!r} is not in 0..{N_STATES - 1}")
    r, c = CELLS[s // N_HEADINGS]
    return r, c, s % N_HEADINGS


def _neighbour(cell: int, direction: int) -> int | None:
    """Free cell one step from ``cell`` in absolute ``direction``, or None for a wall."""
    r, c = CELLS[cell]
    dr, dc = HEADING_STEP[direction % N_HEADINGS]
    r2, c2 = r + dr, c + dc
    if 0 <= r2 < _GRID.shape[0] and 0 <= c2 < _GRID.shape[1] and _GRID[r2, c2] != WALL:
        return CELLS.index((r2, c2))
    return None


def _landmark_states() -> list[int]:
    """States that see a landmark, left to right: facing south into a free cell below."""
    out = []
    for cell in range(N_CELLS):
        below = _neighbour(cell, LANDMARK_HEADING)
        if below is not None:
            out.append(state_index(cell, LANDMARK_HEADING))
    return sorted(out, key=lambda s: (STATE_COL[s], STATE_ROW[s]))


LANDMARK_STATES = tuple(_landmark_states())
N_OBSERVATIONS = N_WALL_OBSERVATIONS + len(LANDMARK_STATES) + 1
GOAL_OBSERVATION = N_OBSERVATIONS - 1


def observation_names() -> tuple[str, ...]:
    walls = tuple(
        "walls_" + "".join(SENSOR_LETTERS[i] if (o >> (3 - i)) & 1 else "-" for i in range(4))
        for o in range(N_WALL_OBSERVATIONS)
    )
    marks = tuple(f"landmark-c{s // N_HEADINGS}" for s in LANDMARK_STATES)
    return walls + marks + ("goal",)


def _wall_reading_distribution(cell: int, heading: int) -> np.ndarray:
    """``P(o | s)`` over the 16 wall readings: independent, noisy F/R/B/L sensors."""
    dist = np.ones(N_WALL_OBSERVATIONS)
    for bit, rel in enumerate(SENSOR_DIRECTIONS):
        wall = _neighbour(cell, heading + rel) is None
        p_says_wall = P_WALL_SEEN if wall else 1.0 - P_OPEN_SEEN
        says_wall = (np.arange(N_WALL_OBSERVATIONS) >> (3 - bit)) & 1
        dist *= np.where(says_wall == 1, p_says_wall, 1.0 - p_says_wall)
    return dist


def hallway(discount: float = DISCOUNT) -> TabularModel:
    """Build the Hallway POMDP from :data:`HALLWAY_MAP` and the noise parameters above.

    ``P[a, s, s2] = sum_m ACTION_MANOEUVRES[a][m] * [outcome(s, m) = s2]`` for non-goal
    ``s``; ``P[a, g, :] = start`` for goal states ``g``; ``R[a, s, s2] = 1`` iff ``s2`` is a
    goal state; ``O[a, s2, o]`` as in the module docstring for every ``a``.
    """
    S, A, Ob = N_STATES, len(ACTION_NAMES), N_OBSERVATIONS
    goal = np.zeros(S, dtype=bool)
    goal[list(GOAL_STATES)] = True
    start = np.where(goal, 0.0, 1.0 / np.count_nonzero(~goal))

    P = np.zeros((A, S, S))
    for a, manoeuvres in enumerate(ACTION_MANOEUVRES):
        for s in range(S):
            if goal[s]:
                P[a, s] = start
                continue
            cell, h = divmod(s, N_HEADINGS)
            for (move, turn), p in manoeuvres.items():
                if move is None:
                    s2 = state_index(cell, (h + turn) % N_HEADINGS)
                else:
                    nxt = _neighbour(cell, h + move)
                    # A blocked step cancels the whole manoeuvre, turn included.
                    s2 = s if nxt is None else state_index(nxt, (h + turn) % N_HEADINGS)
                P[a, s, s2] += p

    R = np.zeros((A, S, S))
    R[:, :, goal] = GOAL_REWARD

    obs = np.zeros((S, Ob))
    for s in range(S):
        cell, h = divmod(s, N_HEADINGS)
        if goal[s]:
            obs[s, GOAL_OBSERVATION] = 1.0
        elif s in LANDMARK_STATES:
            obs[s, N_WALL_OBSERVATIONS + LANDMARK_STATES.index(s)] = 1.0
        else:
            obs[s, :N_WALL_OBSERVATIONS] = _wall_reading_distribution(cell, h)
    O = np.broadcast_to(obs, (A, S, Ob))

    return TabularModel(
        P=P,
        R=R,
        start=start,
        discount=discount,
        O=O,
        name="hallway",
        state_names=tuple(f"c{s // N_HEADINGS}-{HEADINGS[s % N_HEADINGS]}" for s in range(S)),
        action_names=ACTION_NAMES,
        observation_names=observation_names(),
    )
