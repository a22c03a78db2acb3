"""The names of the Nash methods of `games.nash.solve_nash`, in a module that imports nothing heavy.

The CLI builds its argument parser from these (numpy, scipy and pygambit load only when a
method runs); `games.nash` re-exports them.
"""

from __future__ import annotations

METHODS: tuple[str, ...] = (
    "auto",
    "lp",
    "enumerate",
    "lemke-howson",
    "simplicial",
    "gnm",
    "logit",
    "pure",
    "regret-matching",
    "fictitious-play",
    "replicator",
)
ITERATIVE_METHODS: tuple[str, ...] = ("regret-matching", "fictitious-play", "replicator")
# The methods that return an equilibrium of every game without approximating it by iteration:
# the iterative ones and "pure" (which may find none) left out.
EXACT_METHODS: tuple[str, ...] = tuple(m for m in METHODS if m not in ITERATIVE_METHODS and m != "pure")
DEFAULT_ITERATIONS: dict[str, int] = {"regret-matching": 20000, "fictitious-play": 20000, "replicator": 20000}
