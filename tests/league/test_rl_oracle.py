"""The RL best-response oracle (rl_br): near-exact responses on Kuhn, reproducible and resumable leagues, config errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from league.config import config_from_dict, load_config, with_overrides
from league.errors import LeagueConfigError
from league.backends import make_backend, mix_tables, tabular_best_response
from league.loop import League
from league.oracles import ResponseRequest, make_oracle
from league.payoffs import exact_model, sequence_form

PRESETS = Path(__file__).resolve().parents[2] / "configs" / "league"
KUHN = "openspiel/kuhn_poker"


def _random_table(form, player: int, rng: np.random.Generator) -> dict:
    table = {}
    for key, legal in zip(form.keys[player], form.legal[player]):
        row = rng.random(form.num_actions) * legal
        table[key] = (row / row.sum()).tolist()
    return table


def _short(generations: int, steps: int = 4000, **league) -> dict:
    return {
        "league": {"game": KUHN, "oracle": "rl_br", "generations": generations, **league},
        "rl": {"steps_per_generation": steps},
    }


def _members(league: League) -> list[list]:
    return [[m.policy for m in population] for population in league.populations]


def test_rl_response_to_a_fixed_mixture_is_within_0_05_of_the_exact_best_response(pickling_executor):
    model = exact_model(KUHN)
    form = sequence_form(model)
    rng = np.random.default_rng(7)
    game = make_backend(KUHN)
    oracle = make_oracle("rl_br", config_from_dict(_short(1, steps=20000)))
    requests = []
    for seat in (0, 1):
        other = 1 - seat
        tables = [_random_table(form, other, rng) for _ in range(3)]
        plans = form.realization_plans(other, tables)
        mixture = mix_tables(form, other, plans, np.array([0.5, 0.3, 0.2]))
        opponents = [None, None]
        opponents[other] = mixture
        requests.append(ResponseRequest(seat, seat, opponents, seed=11 + seat))
    responses = oracle.respond(game, requests, pickling_executor)
    for request, response in zip(requests, responses):
        tables = list(request.opponents)
        _, exact = tabular_best_response(model, form, request.seat, tables)
        assert response.info["best_response_value"] == pytest.approx(exact, abs=1e-12)
        assert response.value >= exact - 0.05, (request.seat, response.value, exact)
        # The member is a valid table over the seat's information states.
        game.check_policy(request.seat, response.policy, "the RL response")


def test_short_rl_league_is_deterministic_and_goes_through_the_executor(pickling_executor):
    config = config_from_dict(_short(2))
    executor = pickling_executor
    first = League.create(config, executor=executor).run()
    second = League.create(config).run()
    assert _members(first) == _members(second)
    assert [e["exploitability"] for e in first.history] == [e["exploitability"] for e in second.history]
    assert executor.calls["rl_best_response_job"] == 2 * 2
    assert first.history[-1]["exploitability"] < first.history[0]["exploitability"]
    # Another seed trains other responses (the seeds come from the league RNG).
    other = League.create(config_from_dict(_short(2, seed=1))).run()
    assert _members(other) != _members(first) or other.history != first.history


def test_rl_league_resumes_identically_after_a_stop(tmp_path):
    config = config_from_dict(_short(3))
    reference = League.create(config, tmp_path / "whole").run()
    out = tmp_path / "stopped"
    League.create(config, out).run(max_generations=1)  # the process "dies" here
    resumed = League.load(out).run()
    assert resumed.generation == reference.generation == 3
    assert _members(resumed) == _members(reference)
    strip = lambda h: [{k: v for k, v in e.items() if k != "wall_time"} for e in h]  # noqa: E731
    assert strip(resumed.history) == strip(reference.history)


def test_a_league_measured_approximately_computes_no_exact_best_response_per_member(monkeypatch):
    import league.backends

    def refuse(*args, **kwargs):
        raise AssertionError("an exact best response was computed")

    approximate = {"method": "approximate", "approximate": {"seeds": 1, "steps": 200, "selection_episodes": 0,
                                                             "eval_episodes": 200}}
    monkeypatch.setattr(league.backends, "tabular_best_response", refuse)
    measured = League.create(config_from_dict({**_short(1), "exploitability": approximate})).run()
    assert measured.generation == 1 and measured.history[-1]["exploitability_bound"].startswith("lower bound")
    for population in measured.populations:
        for member in population:
            if member.role == "best_response":
                assert "oracle_gap" not in member.info and "best_response_value" not in member.info


@pytest.mark.parametrize(
    "overrides, path",
    [
        ({"rl": {"learner": "dqnn"}}, "rl.learner"),
        ({"rl": {"learner_config": {"alpha": "fast"}}}, "rl.learner_config.alpha"),
        ({"rl": {"learner_config": {"alphaa": 0.1}}}, "rl.learner_config"),
        ({"rl": {"learner_config": [1, 2]}}, "rl.learner_config"),
        ({"rl": {"steps_per_generation": 0}}, "rl.steps_per_generation"),
        ({"rl": {"greedy": "yes"}}, "rl.greedy"),
        ({"rl": {"warm_start": False}}, "rl.warm_start: unknown key"),
        ({"rl": {"stepz": 3}}, "rl.stepz"),
        ({"league": {"game": "matrix/biased_rps"}}, "league.oracle"),
    ],
)
def test_rl_config_errors_name_the_key_path(overrides, path):
    data = _short(1)
    for section, values in overrides.items():
        data[section] = {**data[section], **values}
    with pytest.raises(LeagueConfigError) as error:
        config_from_dict(data)
    assert str(error.value).startswith(path), str(error.value)


def test_rl_presets_load():
    for name in ("kuhn_psro_rl.yaml", "leduc_psro_rl.yaml"):
        config = load_config(PRESETS / name)
        assert config.league.oracle == "rl_br"
    # Other learners plug in by name (validated by their own config classes).
    config = with_overrides(load_config(PRESETS / "kuhn_psro_rl.yaml"), {"rl.learner": "dqn", "rl.learner_config": {}})
    assert config.rl.learner == "dqn"


def test_a_recurrent_learner_is_an_rl_oracle_whose_member_is_tabulated_along_the_tree(pickling_executor):
    """recurrent_ppo trains against a fixed mixture and its LSTM policy becomes a valid table member."""
    config = config_from_dict({**_short(1, steps=1500), "rl": {"steps_per_generation": 1500, "learner": "recurrent_ppo",
                                                              "learner_config": {"rollout_steps": 256, "sequence_length": 4}}})
    model = exact_model(KUHN)
    form = sequence_form(model)
    game = make_backend(KUHN)
    other = _random_table(form, 1, np.random.default_rng(2))
    request = ResponseRequest(0, 0, [None, other], seed=3)
    (response,) = make_oracle("rl_br", config).respond(game, [request], pickling_executor)
    game.check_policy(0, response.policy, "the recurrent RL response")
    _, exact = tabular_best_response(model, form, 0, [None, other])
    assert response.info["best_response_value"] == pytest.approx(exact, abs=1e-12)
    from games.extensive import uniform_table
    from league.approx_exploitability import exact_values

    uniform = exact_values(model, [uniform_table(model), other])[0]  # 0.256; the exact best response 0.964
    assert uniform + 0.3 < response.value <= exact + 1e-9  # it learned (0.81 after 1500 decisions)
