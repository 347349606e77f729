"""Planning: the joint lattice, a batched JAX hash table and batched Weighted A* (robot- and
world-independent; cost models plug in as `edge_cost_fn`)."""

from blindjax.planning import hashtable
from blindjax.planning.lattice import (
                                       Lattice,
                                       action_delta,
                                       check_vertex,
                                       contains,
                                       distance,
                                       edge_length,
                                       nearest_vertex,
                                       snap_goal,
                                       successor,
                                       vertex,
)
from blindjax.planning.search import (
                                       CAPACITY,
                                       FOUND,
                                       NO_PATH,
                                       RUNNING,
                                       STATUS_NAMES,
                                       TIMEOUT,
                                       PlanResult,
                                       SearchConfig,
                                       SearchState,
                                       init,
                                       path_q,
                                       plan,
                                       result,
                                       run_chunk,
                                       weighted_astar,
)

__all__ = [
    "CAPACITY", "FOUND", "NO_PATH", "RUNNING", "STATUS_NAMES", "TIMEOUT", "Lattice",
    "PlanResult", "SearchConfig", "SearchState", "action_delta", "check_vertex", "contains",
    "distance", "edge_length", "hashtable", "init", "nearest_vertex", "path_q", "plan", "result",
    "run_chunk", "snap_goal", "successor", "vertex", "weighted_astar",
]
