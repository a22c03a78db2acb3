"""marl.schema, marl.config and marl.learners.registry: strict validation whose errors name the key path."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Optional

import pytest

from marl.config import TrainConfig, load_train_config, train_config_from_dict
from marl.errors import ConfigError
from marl.learners import registry
from marl.schema import apply_overrides, from_dict, load_yaml, parse_overrides, validate


def train_data(**train) -> dict:
    return {"train": {"game": "gym/CliffWalking-v1", "learner": "tabular_q", **train}}


def error_of(data: dict) -> str:
    with pytest.raises(ConfigError) as caught:
        train_config_from_dict(data)
    return str(caught.value)


# --- the generic validator -----------------------------------------------------------------------


@dataclass
class Inner:
    width: int = 4
    rate: float = 0.5


@dataclass
class Outer:
    name: str
    inner: Inner = field(default_factory=Inner)
    maybe: Optional[float] = None
    sizes: tuple[int, ...] = (64, 64)
    pair: tuple[int, str] = (1, "a")
    tags: list[str] = field(default_factory=list)
    table: dict[str, Inner] = field(default_factory=dict)
    mode: Literal["fast", "slow"] = "fast"
    flag: bool = False
    count: int = field(default=1, metadata={"min": 1})


def test_from_dict_converts_yaml_values_to_the_annotated_types() -> None:
    value = from_dict(
        Outer,
        {"name": "x", "inner": {"rate": 1}, "maybe": "3e-4", "sizes": [8, 16], "pair": [2, "b"],
         "tags": ["t"], "table": {"k": {"width": 2}}, "mode": "slow", "count": "1e3"},
        "root",
    )
    assert value.inner == Inner(4, 1.0) and isinstance(value.inner.rate, float)
    assert value.maybe == pytest.approx(3e-4)  # YAML 1.1 reads 3e-4 as a string; we read it as YAML 1.2 does
    assert value.sizes == (8, 16) and value.pair == (2, "b") and value.tags == ["t"]
    assert value.table == {"k": Inner(2, 0.5)} and value.mode == "slow" and value.count == 1000
    assert from_dict(Outer, {"name": "y", "maybe": None}).maybe is None


@pytest.mark.parametrize(
    "data, message",
    [
        ({"name": 3}, "root.name: expected str, got 3"),
        ({}, "root.name: missing required key"),
        ({"name": "x", "bogus": 1}, "root.bogus: unknown key"),
        ({"name": "x", "inner": {"widht": 2}}, "root.inner.widht: unknown key (valid keys: width, rate); did you mean 'width'?"),
        ({"name": "x", "inner": {"rate": "fast"}}, "root.inner.rate: expected float, got 'fast'"),
        ({"name": "x", "inner": 5}, "root.inner: expected a mapping of keys to values, got 5"),
        ({"name": "x", "maybe": "soon"}, "root.maybe: expected null or float, got 'soon'"),
        ({"name": "x", "sizes": [8, "wide"]}, "root.sizes[1]: expected int, got 'wide'"),
        ({"name": "x", "pair": [1]}, "root.pair: expected a list of 2 values"),
        ({"name": "x", "tags": "t"}, "root.tags: expected a list, got 't'"),
        ({"name": "x", "table": {"k": {"width": 1.5}}}, "root.table.k.width: expected int, got 1.5"),
        ({"name": "x", "mode": "medium"}, "root.mode: unknown value 'medium' (choose from fast, slow)"),
        ({"name": "x", "flag": 1}, "root.flag: expected bool, got 1"),
        ({"name": "x", "count": True}, "root.count: expected int, got True"),
        ({"name": "x", "count": 0}, "root.count: expected a value >= 1, got 0"),
        ({"name": "x", "inner": {"rate": float("nan")}}, "root.inner.rate: expected a number, got NaN"),
    ],
)
def test_from_dict_rejects_bad_values_naming_the_key_path(data: dict, message: str) -> None:
    with pytest.raises(ConfigError) as caught:
        from_dict(Outer, data, "root")
    assert str(caught.value).startswith(message)


# --- TrainConfig --------------------------------------------------------------------------------


def test_train_config_holds_defaults_and_overrides() -> None:
    config = train_config_from_dict(train_data(num_envs=4, learner_config={"alpha": 0.5}))
    assert isinstance(config, TrainConfig)
    assert config.num_envs == 4 and config.learner_config == {"alpha": 0.5} and config.seed == 0
    assert config.agent_learner("agent_0") == ("tabular_q", {"alpha": 0.5}, "train")


def test_per_agent_learners_merge_over_the_default_only_for_the_same_learner() -> None:
    config = train_config_from_dict(
        train_data(
            game="matrix/rps",
            learner_config={"alpha": 0.5, "epsilon": 0.2},
            agents={"player_0": {"learner_config": {"alpha": 0.1}}, "player_1": {"learner": "sarsa"}},
        )
    )
    assert config.agent_learner("player_0") == ("tabular_q", {"alpha": 0.1, "epsilon": 0.2}, "train.agents.player_0")
    assert config.agent_learner("player_1") == ("sarsa", {}, "train.agents.player_1")


@pytest.mark.parametrize(
    "train, message",
    [
        ({"learner": "tabular_qq"}, "train.learner: unknown learner 'tabular_qq' (choose from tabular_q, sarsa"),
        ({"learner_config": {"alpha": "fast"}}, "train.learner_config.alpha: expected float, got 'fast'"),
        ({"learner_config": {"alpha": 2.0}}, "train.learner_config.alpha: expected a value <= 1.0, got 2.0"),
        ({"learner_config": {"alpha": 0.0}}, "train.learner_config.alpha: expected a value > 0.0, got 0.0"),
        ({"learner_config": {"alhpa": 0.1}}, "train.learner_config.alhpa: unknown key"),
        ({"learner_config": {"num_actions": 4}}, "train.learner_config.num_actions: set from the game's action space"),
        ({"bogus": 1}, "train.bogus: unknown key"),
        ({"num_env_steps": "many"}, "train.num_env_steps: expected int, got 'many'"),
        ({"num_envs": 0}, "train.num_envs: expected a value >= 1, got 0"),
        ({"eval_opponent": "strong"}, "train.eval_opponent: unknown value 'strong' (choose from auto, uniform, learned)"),
        ({"game": "gym/CliffWalkin-v1"}, "train.game: unknown game 'gym/CliffWalkin-v1'"),
        ({"game": "gym/CliffWalking-v1?slippery=1"}, "train.game: game 'gym/CliffWalking-v1' has no option 'slippery'"),
        ({"agents": {"agent_0": {"learner": "sarsaa"}}}, "train.agents.agent_0.learner: unknown learner 'sarsaa'"),
        ({"agents": {"agent_0": {"learner_config": {"epsilon": "x"}}}},
         "train.agents.agent_0.learner_config.epsilon: expected float, got 'x'"),
        ({"agents": {"agent_0": {}}, "opponents": {"agent_0": "uniform"}}, "train.agents.agent_0: agent_0 is also a fixed opponent"),
        ({"opponents": {"agent_0": "random"}}, "train.opponents.agent_0: unknown value 'random' (choose from uniform)"),
    ],
)
def test_train_config_errors_name_the_key_path(train: dict, message: str) -> None:
    assert error_of(train_data(**train)).startswith(message)


def test_root_of_the_file_is_the_train_section() -> None:
    assert error_of({}).startswith("train: missing required key")
    assert error_of({"train": {}}).startswith("train.game: missing required key")
    assert error_of({"trian": {}}).startswith("trian: unknown key (valid keys: train); did you mean 'train'?")
    assert error_of({"train": [1]}).startswith("train: expected a mapping of keys to values")


def test_deep_learner_configs_are_checked_field_by_field() -> None:
    assert error_of(train_data(game="gym/CartPole-v1", learner="dqn", learner_config={"learning_rate": "fast"})).startswith(
        "train.learner_config.learning_rate: expected float, got 'fast'"
    )
    assert error_of(train_data(game="gym/CartPole-v1", learner="dqn", learner_config={"hidden_sizes": [64, "x"]})).startswith(
        "train.learner_config.hidden_sizes[1]: expected int, got 'x'"
    )
    config = registry.learner_config("dqn", {"hidden_sizes": [32], "learning_rate": "1e-3"}, "train")
    assert config.hidden_sizes == (32,) and config.learning_rate == pytest.approx(1e-3)


def test_a_learner_whose_module_is_missing_is_not_available(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(
        registry._LEARNERS, "ghost", registry.LearnerEntry("marl.learners.ghost_not_written", "Ghost", "GhostConfig")
    )
    with pytest.raises(ConfigError, match=r"^train.learner: learner 'ghost' is not available"):
        train_config_from_dict(train_data(learner="ghost"))
    assert "ghost" not in registry.available_learners() and "ghost" in registry.learner_names()
    assert {"tabular_q", "sarsa", "expected_sarsa"} <= set(registry.available_learners())


def test_build_learner_checks_the_spaces() -> None:
    from gymnasium import spaces

    from marl.learners.tabular import TabularQLearning

    learner = registry.build_learner("tabular_q", {"alpha": 0.2}, spaces.Discrete(5), spaces.Discrete(3), 0, "train")
    assert isinstance(learner, TabularQLearning) and learner.config.num_actions == 3 and learner.config.alpha == 0.2
    with pytest.raises(ConfigError, match=r"^train.learner: tabular_q needs a Discrete action space"):
        registry.build_learner("tabular_q", {}, spaces.Discrete(5), spaces.Box(-1, 1, (1,)), 0, "train")
    with pytest.raises(ConfigError, match=r"^train.learner: tabular_q needs actions numbered from 0"):
        registry.build_learner("tabular_q", {}, spaces.Discrete(5), spaces.Discrete(3, start=1), 0, "train")


def test_build_learner_reports_a_learner_that_does_not_fit_the_game() -> None:
    from gymnasium import spaces

    with pytest.raises(ConfigError, match=r"^train.agents.a.learner: dqn cannot be built for .* action space Box"):
        registry.build_learner("dqn", {}, spaces.Box(-1, 1, (3,)), spaces.Box(-1, 1, (1,)), 0, "train.agents.a")


# --- YAML and --set ------------------------------------------------------------------------------


def test_parse_overrides_reads_values_as_yaml_and_defaults_to_the_train_section() -> None:
    pairs = parse_overrides(["num_envs=4", "train.learner_config.alpha=5e-1", "agents={}", "out=", "game=matrix/rps?rounds=3"])
    assert pairs == [
        ("train.num_envs", 4), ("train.learner_config.alpha", "5e-1"), ("train.agents", {}), ("train.out", None),
        ("train.game", "matrix/rps?rounds=3"),
    ]
    with pytest.raises(ConfigError, match=r"is not of the form key.path=value"):
        parse_overrides(["num_envs"])
    with pytest.raises(ConfigError, match=r"^--set train.x: not valid YAML"):
        parse_overrides(["x=[1, 2"])
    with pytest.raises(ConfigError, match=r"is not a dotted key path"):
        parse_overrides(["a..b=1"])


def test_apply_overrides_creates_sections_and_refuses_to_descend_into_values() -> None:
    data = {"train": {"game": "matrix/rps", "learner_config": {"alpha": 0.1}}}
    out = apply_overrides(data, [("train.learner_config.epsilon", 0.3), ("train.agents.player_0.learner", "sarsa")])
    assert out["train"]["learner_config"] == {"alpha": 0.1, "epsilon": 0.3}
    assert out["train"]["agents"] == {"player_0": {"learner": "sarsa"}}
    assert data["train"]["learner_config"] == {"alpha": 0.1}  # the input is not modified
    with pytest.raises(ConfigError, match=r"^train.game: is 'matrix/rps', not a mapping"):
        apply_overrides(data, [("train.game.name", "x")])


def test_load_yaml_errors_are_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("train:\n  game: [unclosed\n", encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_yaml(bad)
    assert str(caught.value).startswith(f"{bad}: not valid YAML (line") and "\n" not in str(caught.value)
    with pytest.raises(ConfigError, match=r"no such config file"):
        load_yaml(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match=r"is a directory"):
        load_yaml(tmp_path)
    # safe_load: a YAML tag that would build a Python object is refused, not executed.
    evil = tmp_path / "evil.yaml"
    evil.write_text("train: !!python/object/apply:os.system ['echo hacked']\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"not valid YAML"):
        load_yaml(evil)


def test_load_train_config_applies_set_overrides(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("train:\n  game: gym/CliffWalking-v1\n  learner: tabular_q\n", encoding="utf-8")
    config = load_train_config(path, ["num_env_steps=1e4", "learner_config.alpha=0.5"])
    assert config.num_env_steps == 10_000 and config.learner_config == {"alpha": 0.5}
    with pytest.raises(ConfigError, match=r"^train.learner_config.alpha: expected float, got 'fast'"):
        load_train_config(path, ["learner_config.alpha=fast"])
