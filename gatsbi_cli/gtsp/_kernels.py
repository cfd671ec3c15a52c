"""Compiled (numba) hot loops of the GTSP large-neighbourhood search: one import for the solver.

Imported only by :mod:`gatsbi_cli.gtsp.solver`. The kernels live in four modules by concern:

- :mod:`~gatsbi_cli.gtsp._kdist`: distances (``dist`` over a dense matrix or packed
  coordinates), tour and edge costs, nearest-set lists, the seeded xorshift64* random numbers;
- :mod:`~gatsbi_cli.gtsp._kinsert`: inserting sets into a linked partial tour;
- :mod:`~gatsbi_cli.gtsp._klocal`: the layered shortest path and the local search;
- :mod:`~gatsbi_cli.gtsp._klns`: removal, the LNS trial loop with its named state slots
  (``F_*``, ``I_*``, :func:`lns_state`), construction and polishing of start tours.

Conventions: sets are 0..m-1, vertices 0..n-1; a tour is ``seq`` (m,) int64 set order plus
``vsel`` (m,) int64 chosen vertex *per set*; ``pos`` (m,) int64 is the inverse of ``seq``.
Every kernel takes the instance as one tuple ``prob = (D, set_ptr, set_vert, nbr, sym)``
(``solver.Prepared.prob``) and its scratch arrays as one tuple ``work`` in the order of
``WORK_FIELDS``; :func:`lns_chunk` takes ``tours = (cur_seq, cur_vsel, best_seq, best_vsel)``
and ``state = (fstate, istate, wrem, wins, st)``.

numba's on-disk cache does not follow calls across files: after editing one kernel module,
delete ``gatsbi_cli/gtsp/__pycache__/_k*.nbi``/``.nbc`` (or touch every ``_k*.py``) so callers
in the other modules are recompiled.
"""

from __future__ import annotations

from gatsbi_cli.gtsp._kdist import (
    BIG,
    dense_matrix,
    dist,
    edge_costs,
    formula_dist,
    rand01,
    randint,
    set_neighbours_dense,
    tour_cost,
)
from gatsbi_cli.gtsp._kinsert import insert_sets
from gatsbi_cli.gtsp._klns import (
    F_BEST_COST,
    F_COOL,
    F_CUR_COST,
    F_LOCAL_SEARCH,
    F_MAX_REMOVAL,
    F_NOISE,
    F_REMOVAL_POWER,
    F_TEMP,
    I_IMPROVEMENTS,
    I_TRIALS,
    MAX_REMOVE,
    N_FSTATE,
    N_INSERT,
    N_ISTATE,
    N_REMOVAL,
    REOPT_EVERY_M,
    WORK_FIELDS,
    construct,
    lns_chunk,
    lns_state,
    nearest_neighbour,
    polish,
)
from gatsbi_cli.gtsp._klocal import local_search, reopt

__all__ = [
    "BIG",
    "F_BEST_COST",
    "F_COOL",
    "F_CUR_COST",
    "F_LOCAL_SEARCH",
    "F_MAX_REMOVAL",
    "F_NOISE",
    "F_REMOVAL_POWER",
    "F_TEMP",
    "I_IMPROVEMENTS",
    "I_TRIALS",
    "MAX_REMOVE",
    "N_FSTATE",
    "N_INSERT",
    "N_ISTATE",
    "N_REMOVAL",
    "REOPT_EVERY_M",
    "WORK_FIELDS",
    "construct",
    "dense_matrix",
    "dist",
    "edge_costs",
    "formula_dist",
    "insert_sets",
    "lns_chunk",
    "lns_state",
    "local_search",
    "nearest_neighbour",
    "polish",
    "rand01",
    "randint",
    "reopt",
    "set_neighbours_dense",
    "tour_cost",
]
