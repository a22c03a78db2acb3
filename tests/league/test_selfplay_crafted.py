"""Crafted self-play league state (league.pt re-saved so its digest matches): one typed line naming the field, nothing written."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any, Callable

import pytest
import torch

from league.errors import LeagueError, LeagueStateError
from league.selfplay import SelfPlayLeague
from league.selfplay_config import config_from_dict
from marl.checkpoint import load_checkpoint, save_checkpoint

SMALL = {"selfplay": {
    "game": "openspiel/tic_tac_toe", "learner": "ppo",
    "learner_config": {"rollout_steps": 32, "minibatch_size": 16, "num_epochs": 1, "hidden_sizes": [8]},
    "learners": [{"id": "main", "role": "main_agent"}, {"id": "exploiter", "role": "main_exploiter"}],
    "rounds": 1, "steps_per_round": 64, "num_envs": 2, "eval_episodes": 2, "uniform_eval_episodes": 2,
    "snapshot": {"step_budget": 64}}}


@pytest.fixture(scope="module")
def pristine(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pristine") / "league"
    SelfPlayLeague.create(config_from_dict(SMALL), out).run()
    return out


@pytest.fixture
def league_dir(pristine, tmp_path) -> Path:
    out = tmp_path / "league"
    shutil.copytree(pristine, out)
    return out


def _craft(edit: Callable[[dict[str, Any], dict[str, Any]], None]) -> Callable[[Path], None]:
    """Load league.pt, let `edit(tensors, meta)` change it, save it back with a matching digest."""
    def apply(directory: Path) -> None:
        tensors, meta = load_checkpoint(directory / "league.pt")
        edit(tensors, meta)
        save_checkpoint(directory / "league.pt", tensors, meta)
    return apply


def _set(key: str, value: Any) -> Callable[[Path], None]:
    return _craft(lambda tensors, meta: meta.__setitem__(key, value))


def _drop(key: str) -> Callable[[Path], None]:
    return _craft(lambda tensors, meta: meta.pop(key))


def _learner_weight(tensors: dict[str, Any], meta: dict[str, Any]) -> None:
    state = tensors["learners"]["main"]
    def first_tensor(tree: Any) -> tuple[Any, Any] | None:
        for key, value in tree.items():
            if isinstance(value, torch.Tensor) and value.ndim == 2:
                return tree, key
            if isinstance(value, dict) and (found := first_tensor(value)) is not None:
                return found
        return None
    tree, key = first_tensor(state)
    tree[key] = torch.zeros(tree[key].shape[0] + 1, tree[key].shape[1])


CASES = [
    (_drop("config_yaml"), r"meta\.config_yaml: missing"),
    (_set("round", -1), r"meta\.round: -1 is negative"),
    (_set("round", "1"), r"meta\.round: expected int, got str"),
    (_set("resets", {"main": 0}), r"meta\.resets: expected the keys \['exploiter', 'main'\], got \['main'\]"),
    (_set("learner_steps", {"main": 1.5, "exploiter": 0}), r"meta\.learner_steps\.main: expected int, got float"),
    (_set("segments", True), r"meta\.segments: expected int, got bool"),
    (_set("rng", []), r"meta\.rng: expected Mapping, got list"),
    (_set("rng", {"bit_generator": "MT19937", "state": {}}), r"meta\.rng: not a numpy generator state"),
    (_set("matchmaker", {"format": "other"}), r"meta\.matchmaker: expected format"),
    (_set("history", []), r"meta\.history: expected 1 round records, got 0"),
    (_set("elapsed", "soon"), r"meta\.elapsed: expected"),
    (_set("populations", {}), r"meta\.populations: expected list, got dict"),
    (_set("populations", []), r"meta\.populations: expected 1 populations, got 0"),
    (_craft(lambda t, m: m["populations"][0].__setitem__("seats", [0])), r"meta\.populations\[0\]: index 0 / seats \[0\]"),
    (_craft(lambda t, m: m["populations"][0]["members"][0].__setitem__("copies", 0)), r"copies: expected an int >= 1"),
    (_craft(lambda t, m: t["learners"].pop("exploiter")), r"tensors\.learners: expected the keys"),
    (_craft(lambda t, m: t["learners"].__setitem__("main", [1, 2])), r"tensors\.learners\.main: expected Mapping, got list"),
    (_craft(lambda t, m: t.pop("payoffs")), r"tensors\.payoffs: missing"),
    (_craft(_learner_weight), r"learners\.main: the saved state does not fit its learner"),
]


@pytest.mark.parametrize("craft, message", CASES)
def test_crafted_league_state_raises_one_typed_line_naming_the_field(league_dir, craft, message):
    craft(league_dir)
    before = {p.name: p.read_bytes() for p in league_dir.rglob("*") if p.is_file()}
    with pytest.raises(LeagueStateError, match=message) as raised:
        SelfPlayLeague.load(league_dir, generations=2)
    assert "\n" not in str(raised.value) and isinstance(raised.value, LeagueError)
    assert {p.name: p.read_bytes() for p in league_dir.rglob("*") if p.is_file()} == before  # nothing written


def test_the_crafting_helper_keeps_a_valid_league_valid(league_dir):
    _craft(lambda tensors, meta: None)(league_dir)
    assert SelfPlayLeague.load(league_dir).round == 1
