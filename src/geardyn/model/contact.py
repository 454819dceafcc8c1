"""Contact states of the dead-zone elements: the one enumeration every solver uses.

Element ``e`` is on its drive flank (``s_e = +1``, ``u_e > b_e``), in the gap (``0``) or on its
back flank (``-1``, ``u_e < -b_e``); on each state the dead zone is linear,
``g(u) = |s| (u - s b)`` (seed Eq. 5). A combination of ``n`` element states has the index
``sum_e (s_e + 1) 3**e``: the layout of the compiled integrators' per-state tables.
"""

from __future__ import annotations

import itertools

import numpy as np

#: the state order tried by the static-equilibrium searches (drive flank first: the usual
#: loaded state of a gear mesh)
SEARCH_ORDER = (1, -1, 0)


def contact_states(n_elements: int, limit: int | None = None) -> list[tuple[int, ...]]:
    """Every combination of element states in search order (drive, back, gap per element),
    at most ``limit`` of them."""
    states = itertools.product(SEARCH_ORDER, repeat=int(n_elements))
    return list(states if limit is None else itertools.islice(states, int(limit)))


def state_table(n_elements: int) -> np.ndarray:
    """``(3**n, n)`` int array: row ``idx`` holds the states of combination ``idx``
    (``s_e = (idx // 3**e) % 3 - 1``), the layout of the per-state tables."""
    idx = np.arange(3 ** int(n_elements))[:, None]
    return (idx // 3 ** np.arange(int(n_elements))[None, :]) % 3 - 1


def state_index(states) -> int:
    """Index of a combination in :func:`state_table`."""
    return int(sum((int(s) + 1) * 3**e for e, s in enumerate(states)))


__all__ = ["SEARCH_ORDER", "contact_states", "state_index", "state_table"]
