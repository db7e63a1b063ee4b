"""The edge set Delta = {s : c(s) > eta} and the edge buffer D_Delta of the paper.

A transition ``(s_t, a_t, r_t, c_t, s_{t+1})`` carries two flags: ``next_in_edge = c_t > eta``
(``s_{t+1}`` is in Delta; the cost is a property of the state reached) and ``in_edge``
(``s_t`` is in Delta: the previous step's ``next_in_edge``, or, for an episode's first step,
``reset``'s cost above eta). When an episode ends, with ``N`` its last step whose ``next_in_edge``
is set, its transitions ``0..N`` form that episode's part of D_Delta (Algorithm 1 and 2).
"""

from __future__ import annotations

import numpy as np


def in_edge_set(costs: np.ndarray | float, eta: float) -> np.ndarray:
    """
    Whether states with these costs are in the edge set Delta.

    :param costs: Costs ``c`` of the states.
    :param eta: The edge threshold ``eta >= 0``.
    :return: Boolean array, ``c > eta``.
    """
    return np.asarray(costs) > eta


def episode_edge_mask(next_in_edge: np.ndarray) -> np.ndarray:
    """
    Which transitions of one finished episode belong to the edge buffer D_Delta.

    :param next_in_edge: Shape ``(T,)``, the flag ``c_t > eta`` of each step of the episode, in order.
    :return: Boolean mask of shape ``(T,)``: ``True`` for steps ``0..N``, with ``N`` the last step whose
        flag is set; all ``False`` when the episode never reached the edge set.
    """
    flags = np.asarray(next_in_edge, dtype=bool)
    mask = np.zeros(flags.shape, dtype=bool)
    hits = np.flatnonzero(flags)
    if hits.size > 0:
        mask[: hits[-1] + 1] = True
    return mask


def check_eta(eta: float) -> float:
    """
    Validate the edge threshold.

    :param eta: Candidate threshold.
    :return: ``eta`` as a float.
    :raises ValueError: If ``eta`` is negative or not finite.
    """
    eta = float(eta)
    if not np.isfinite(eta) or eta < 0.0:
        raise ValueError(f"eta (the edge-set threshold on the cost) must be a finite number >= 0, got {eta}")
    return eta
