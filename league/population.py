"""Members of a league, their typed policy records, and the populations they belong to (docs/design.md, "The league layer").

A `Member` is one frozen policy of the league. Its `policy` is one of a small set of records:

- `StrategyPolicy`: a mixed (usually pure) strategy of a normal-form game, ``[prob per action]``;
- `TabularPolicy`: a behavioural policy of an OpenSpiel game, ``{info_state_key: [prob per distinct action]}``;
- `MarkovPolicy`: a stationary policy of a tabular Markov game, ``[state][prob per action]``;
- `UniformPolicy`: uniform random play over the legal actions;
- `CheckpointPolicy`: a trained network saved in the league directory (``file``, relative to it);
- `AnchorPolicy`: a fixed scripted opponent named by ``anchor`` (see `league.selfplay`).

`policy_to_json` writes each record as the plain JSON a league directory holds (a list, a table,
``{"uniform": true}``, ``{"file": ...}``, ``{"anchor": ...}``) and `policy_from_json` reads it
back; the shapes do not overlap, so the JSON needs no type tag. The numeric records hold plain
lists, so that they travel unchanged into executor jobs and compare with ``==`` after a reload.

A two-player game whose seats differ (poker) keeps one `Population` per seat, PSRO's standard
form (Lanctot et al. 2017); a symmetric game keeps one population whose members play any seat,
as in self-play (seed A13.262: a policy trained against a mixture of its past versions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping, Union

import numpy as np

from league.errors import LeagueError, LeagueStateError


# --- policy records ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class StrategyPolicy:
    """A mixed strategy of one seat of a normal-form game: one probability per action."""

    probabilities: list[float]


@dataclass(frozen=True)
class TabularPolicy:
    """A behavioural policy of one seat of an OpenSpiel game: information-state key -> probabilities per distinct action."""

    table: dict[str, list[float]]


@dataclass(frozen=True)
class MarkovPolicy:
    """A stationary policy of one seat of a tabular Markov game: one row of action probabilities per state."""

    table: list[list[float]]


@dataclass(frozen=True)
class UniformPolicy:
    """Uniform random play over the legal actions."""


@dataclass(frozen=True)
class CheckpointPolicy:
    """A trained policy saved in the league directory; `file` is relative to the directory."""

    file: str


@dataclass(frozen=True)
class AnchorPolicy:
    """A fixed scripted opponent, named by `anchor` (one of `league.selfplay_config.ANCHOR_POLICIES`)."""

    anchor: str


Policy = Union[StrategyPolicy, TabularPolicy, MarkovPolicy, UniformPolicy, CheckpointPolicy, AnchorPolicy]
POLICY_TYPES = (StrategyPolicy, TabularPolicy, MarkovPolicy, UniformPolicy, CheckpointPolicy, AnchorPolicy)


def policy_to_json(policy: Policy) -> Any:
    """The plain JSON form of a policy record (what member files and league states hold)."""
    if isinstance(policy, StrategyPolicy):
        return list(policy.probabilities)
    if isinstance(policy, TabularPolicy):
        return dict(policy.table)
    if isinstance(policy, MarkovPolicy):
        return [list(row) for row in policy.table]
    if isinstance(policy, UniformPolicy):
        return {"uniform": True}
    if isinstance(policy, CheckpointPolicy):
        return {"file": policy.file}
    if isinstance(policy, AnchorPolicy):
        return {"anchor": policy.anchor}
    raise LeagueError(f"not a policy record: {type(policy).__name__}")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def policy_from_json(data: Any, where: str = "a policy") -> Policy:
    """The policy record that `policy_to_json` wrote as `data` (LeagueStateError naming `where` otherwise)."""
    if isinstance(data, list):
        if data and all(_is_number(x) for x in data):
            return StrategyPolicy([float(x) for x in data])
        if data and all(isinstance(row, list) and row and all(_is_number(x) for x in row) for row in data):
            return MarkovPolicy([[float(x) for x in row] for row in data])
    elif isinstance(data, dict):
        if data == {"uniform": True}:
            return UniformPolicy()
        if set(data) == {"file"} and isinstance(data["file"], str):
            return CheckpointPolicy(data["file"])
        if set(data) == {"anchor"} and isinstance(data["anchor"], str):
            return AnchorPolicy(data["anchor"])
        if all(isinstance(k, str) and isinstance(v, list) and all(_is_number(x) for x in v) for k, v in data.items()):
            return TabularPolicy({k: [float(x) for x in v] for k, v in data.items()})
    raise LeagueStateError(f"{where}: not a policy (a strategy, a table, uniform, a file or an anchor): {data!r:.200}")


# --- members ------------------------------------------------------------------------------------------


def type_names(kind: Any) -> str:
    """The JSON names of a type or tuple of types, as error messages give them ("int or float")."""
    names = {int: "int", float: "float", str: "str", list: "list", dict: "object", bool: "bool", type(None): "null"}
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def require_fields(data: Mapping[str, Any], expected: Mapping[str, Any], where: str) -> None:
    """Raise LeagueStateError naming the field unless each key of `expected` holds a value of its type (bools are not numbers)."""
    for key, kind in expected.items():
        if key not in data:
            raise LeagueStateError(f"{where}: {key}: missing (expected {type_names(kind)})")
        value = data[key]
        if not isinstance(value, kind) or isinstance(value, bool):
            raise LeagueStateError(f"{where}: {key}: expected {type_names(kind)}, got {value!r:.80}")


# The metadata fields of a member and their JSON types.
_MEMBER_FIELDS = {"id": str, "population": int, "role": str, "generation": int, "created_at": (int, float),
                  "copies": int, "info": dict}


@dataclass
class Member:
    """One policy of the league, with where it came from (its role, the generation it joined in)."""

    id: str
    population: int
    role: str
    generation: int
    policy: Policy
    created_at: float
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
            "copies": self.copies,
            "info": dict(self.info),
        }

    @staticmethod
    def from_metadata(data: Any, policy: Any, where: str) -> "Member":
        """Inverse of `metadata` plus the policy (a record, or its JSON); malformed data raises LeagueStateError.

        Other keys are ignored (``parent``, null in the members of some format-1 league states).
        """
        if not isinstance(data, dict):
            raise LeagueStateError(f"{where}: a member must be a JSON object, got {type(data).__name__}")
        require_fields(data, _MEMBER_FIELDS, where)
        if data["copies"] < 1:
            raise LeagueStateError(f"{where}: copies: expected an int >= 1, got {data['copies']}")
        for key in ("population", "generation"):
            if data[key] < 0:
                raise LeagueStateError(f"{where}: {key}: expected an int >= 0, got {data[key]}")
        if not math.isfinite(data["created_at"]):
            raise LeagueStateError(f"{where}: created_at: expected a finite number, got {data['created_at']!r}")
        if not isinstance(policy, POLICY_TYPES):
            policy = policy_from_json(policy, f"{where}: member {data['id']!r}")
        return Member(
            id=data["id"],
            population=data["population"],
            role=data["role"],
            generation=data["generation"],
            policy=policy,
            created_at=float(data["created_at"]),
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

    def find(self, policy: Policy) -> int | None:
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
