"""Linear sum assignment for compiled callers: scipy's algorithm, in numba.

:func:`solve_assignment` is a line-by-line port of scipy's
``linear_sum_assignment`` (``scipy/optimize/rectangular_lsap``: the shortest
augmenting path of Crouse, "On implementing 2D rectangular assignment
algorithms", IEEE TAES 2016), with the same order of operations and the same
tie rules, so it returns the same assignment as scipy, ties included (a test
checks it against scipy on random and tied tables). It exists so that a whole
per-frame step (:mod:`labeler.children`) runs compiled without a call back
into Python; code that is not compiled calls scipy.
"""
from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["solve_assignment"]


@njit(cache=True, nogil=True)
def _augmenting_path(nc, cost, u, v, path, row4col, shortest, i, sr, sc, remaining):
    """One shortest augmenting path from row ``i``; (sink column or -1 when infeasible, its cost)."""
    min_val = 0.0
    num_remaining = nc
    for it in range(nc):
        remaining[it] = nc - it - 1  # reverse order: a constant table gives the identity (as scipy)
    sr[:] = False
    sc[:] = False
    shortest[:] = np.inf
    sink = -1
    while sink == -1:
        index = -1
        lowest = np.inf
        sr[i] = True
        for it in range(num_remaining):
            j = remaining[it]
            r = min_val + cost[i, j] - u[i] - v[j]
            if r < shortest[j]:
                path[j] = i
                shortest[j] = r
            if shortest[j] < lowest or (shortest[j] == lowest and row4col[j] == -1):
                lowest = shortest[j]
                index = it
        min_val = lowest
        if min_val == np.inf:
            return -1, min_val
        j = remaining[index]
        if row4col[j] == -1:
            sink = j
        else:
            i = row4col[j]
        sc[j] = True
        num_remaining -= 1
        remaining[index] = remaining[num_remaining]
    return sink, min_val


@njit(cache=True, nogil=True)
def solve_assignment(cost):
    """Rows and columns of the least-cost assignment of a (R, C) table (compiled).

    Parameters
    ----------
    cost : (R, C) float64
        Finite costs.

    Returns
    -------
    rows, cols : (min(R, C),) int64
        The assigned rows (ascending) and their columns, as
        ``scipy.optimize.linear_sum_assignment(cost)`` returns them; both
        empty when the table is infeasible.
    """
    nr, nc = cost.shape
    if nc < nr:  # a tall table is solved transposed (as scipy does), then read back by row
        cols, rows = _solve_wide(np.ascontiguousarray(cost.T))
        order = np.argsort(rows)
        return rows[order], cols[order]
    return _solve_wide(cost)


@njit(cache=True, nogil=True)
def _solve_wide(cost):
    """:func:`solve_assignment` of a (R, C) table with R <= C."""
    nr, nc = cost.shape
    if nr == 0 or nc == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    u = np.zeros(nr)
    v = np.zeros(nc)
    shortest = np.empty(nc)
    path = np.full(nc, -1, np.int64)
    col4row = np.full(nr, -1, np.int64)
    row4col = np.full(nc, -1, np.int64)
    sr = np.zeros(nr, np.bool_)
    sc = np.zeros(nc, np.bool_)
    remaining = np.empty(nc, np.int64)
    for cur in range(nr):
        sink, min_val = _augmenting_path(nc, cost, u, v, path, row4col, shortest, cur, sr, sc, remaining)
        if sink < 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        u[cur] += min_val
        for i in range(nr):
            if sr[i] and i != cur:
                u[i] += min_val - shortest[col4row[i]]
        for j in range(nc):
            if sc[j]:
                v[j] -= min_val - shortest[j]
        j = sink
        while True:
            i = path[j]
            row4col[j] = i
            j, col4row[i] = col4row[i], j
            if i == cur:
                break
    return np.arange(nr), col4row
