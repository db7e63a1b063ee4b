"""
The edge set Delta = {s : c(s) > eta} and the edge buffer D_Delta of the paper.

A transition ``(s_t, a_t, r_t, c_t, s_{t+1})`` carries two flags: ``next_in_edge = c_t > eta`` (``s_{t+1}`` is
in Delta) and ``in_edge`` (``s_t`` is in Delta: the previous step's ``next_in_edge``, or, for an episode's
first step, ``reset``'s cost above eta). When an episode ends, its tuples ``t <= N``, with ``N`` the largest
instant whose state ``s_N`` is in Delta, join D_Delta (Algorithms 1 and 2 of the paper; see docs/lsac.md).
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


def episode_edge_mask(in_edge: np.ndarray, next_in_edge: np.ndarray) -> np.ndarray:
    """
    Which transitions of one finished episode belong to the edge buffer D_Delta.

    :param in_edge: Shape ``(T,)``, ``e_t`` (``s_t`` in Delta) of each step of the episode, in order.
    :param next_in_edge: Shape ``(T,)``, ``e'_t`` (``s_{t+1}`` in Delta, i.e. ``c_t > eta``) of each step.
    :return: Boolean mask of shape ``(T,)``: ``True`` for the tuples ``t <= N``, with ``N`` the largest instant
        whose state ``s_N`` is in Delta (``N = T`` when the last state is; then every tuple); all ``False`` when
        no state of the episode is in Delta.
    """
    source = np.asarray(in_edge, dtype=bool)
    reached = np.asarray(next_in_edge, dtype=bool)
    if source.shape != reached.shape or source.ndim != 1:
        raise ValueError(f"in_edge and next_in_edge must be 1-D of the same length, got {source.shape} and {reached.shape}")
    mask = np.zeros(source.shape, dtype=bool)
    hits = np.flatnonzero(source | reached)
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
