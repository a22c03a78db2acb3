"""Members of a league and the populations they belong to (DESIGN.md, "The league layer").

A `Member` is one frozen policy of the league: for an OpenSpiel game a tabular policy
``{info_state_key: [prob per distinct action]}`` over its seat's information states, for a
normal-form game a mixed (usually pure) strategy vector ``[prob per action]``. Policies are kept
as plain JSON data (lists, dicts of lists) so that they travel unchanged into executor jobs, are
written to disk without conversion and compare with ``==`` after a reload.

A two-player game whose seats differ (poker) keeps one `Population` per seat, PSRO's standard
form (Lanctot et al. 2017); a symmetric game keeps one population whose members play any seat,
as in self-play (seed A13.262: a policy trained against a mixture of its past versions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterator

import numpy as np

from league.errors import LeagueError, LeagueStateError



@dataclass
class Member:
    """One policy of the league, with where it came from (role "initial" or "best_response" for now)."""

    id: str
    population: int
    role: str
    generation: int
    policy: Any
    created_at: float
    parent: str | None = None
    # How many generations' oracles returned exactly this policy: fictitious play's counts,
    # which the "uniform" meta-solver weights by (a duplicate adds no new strategy to the game).
    copies: int = 1
    info: dict[str, Any] = field(default_factory=dict)

    def metadata(self) -> dict[str, Any]:
        """Everything but the policy, JSON-ready (the policy lives in its own file)."""
        return {
            "id": self.id,
            "population": self.population,
            "role": self.role,
            "generation": self.generation,
            "created_at": self.created_at,
            "parent": self.parent,
            "copies": self.copies,
            "info": dict(self.info),
        }

    @staticmethod
    def from_metadata(data: Any, policy: Any, where: str) -> "Member":
        """Inverse of `metadata` (plus the policy); malformed data raises LeagueStateError naming `where`."""
        if not isinstance(data, dict):
            raise LeagueStateError(f"{where}: a member must be a JSON object, got {type(data).__name__}")
        expected = {
            "id": str,
            "population": int,
            "role": str,
            "generation": int,
            "created_at": (int, float),
            "copies": int,
            "info": dict,
        }
        for key, kind in expected.items():
            value = data.get(key)
            if not isinstance(value, kind) or isinstance(value, bool):
                raise LeagueStateError(f"{where}: member field {key!r} is missing or has the wrong type ({value!r})")
        parent = data.get("parent")
        if parent is not None and not isinstance(parent, str):
            raise LeagueStateError(f"{where}: member field 'parent' must be a string or null, got {parent!r}")
        if data["copies"] < 1:
            raise LeagueStateError(f"{where}: member {data['id']!r} has copies {data['copies']}, expected >= 1")
        return Member(
            id=data["id"],
            population=data["population"],
            role=data["role"],
            generation=data["generation"],
            policy=policy,
            created_at=float(data["created_at"]),
            parent=parent,
            copies=data["copies"],
            info=dict(data["info"]),
        )


class Population:
    """The members that can sit in a given set of seats, in the order they joined."""

    def __init__(self, index: int, seats: tuple[int, ...], members: list[Member] | None = None) -> None:
        if not seats:
            raise LeagueError("a population must sit in at least one seat")
        self.index = index
        self.seats = tuple(int(s) for s in seats)
        self.members: list[Member] = list(members or [])

    def __len__(self) -> int:
        return len(self.members)

    def __iter__(self) -> Iterator[Member]:
        return iter(self.members)

    def __getitem__(self, position: int) -> Member:
        return self.members[position]

    def __repr__(self) -> str:
        return f"Population({self.index}, seats={self.seats}, members={len(self.members)})"

    def next_id(self) -> str:
        """The id the next member of this population gets (``p<population>-<position>``)."""
        return f"p{self.index}-{len(self.members):04d}"

    def find(self, policy: Any) -> int | None:
        """Position of a member whose policy equals `policy` exactly, or None."""
        for position, member in enumerate(self.members):
            if member.policy == policy:
                return position
        return None

    def add(self, member: Member) -> None:
        """Append a member (its id must be `next_id()`, so ids stay positions)."""
        if member.population != self.index:
            raise LeagueError(f"member {member.id!r} belongs to population {member.population}, not {self.index}")
        if member.id != self.next_id():
            raise LeagueError(f"member id {member.id!r} out of order; expected {self.next_id()!r}")
        self.members.append(member)

    def copies(self) -> np.ndarray:
        """How many times each member was produced, as floats (fictitious play's empirical counts)."""
        return np.array([m.copies for m in self.members], dtype=np.float64)

    def metadata(self) -> dict[str, Any]:
        """JSON-ready description without the policies."""
        return {"index": self.index, "seats": list(self.seats), "members": [m.metadata() for m in self.members]}


def check_distribution(weights: Any, size: int, what: str) -> np.ndarray:
    """A probability vector of length `size` (LeagueError otherwise), renormalised against round-off."""
    vector = np.asarray(weights, dtype=np.float64)
    if vector.shape != (size,):
        raise LeagueError(f"{what} has shape {vector.shape}, expected ({size},)")
    if not np.all(np.isfinite(vector)) or vector.min() < -1e-9:
        raise LeagueError(f"{what} is not a probability vector: {vector.tolist()}")
    vector = np.clip(vector, 0.0, None)
    total = float(vector.sum())
    if not math.isfinite(total) or total <= 0.0:
        raise LeagueError(f"{what} has no positive weight: {vector.tolist()}")
    return vector / total
