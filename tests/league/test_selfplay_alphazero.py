"""Mixed self-play leagues (league.selfplay): an AlphaZero learner (A13.217) beside PPO learners on connect four."""

from __future__ import annotations

import dataclasses

import numpy as np
import pyspiel
import pytest
import torch

from league.errors import LeagueConfigError
from league.selfplay import SelfPlayLeague, config_from_dict
from league.selfplay_config import dump_config
from selfplay_support import comparable, whole_and_resumed

TINY_ALPHAZERO = {"hidden_sizes": [32], "num_simulations": 8, "eval_simulations": 8, "search_batch_size": 2,
                  "games_per_step": 2, "min_buffer": 16, "batch_size": 16, "train_steps": 2, "buffer_size": 500}


def _mixed(**changes):
    config = config_from_dict({"selfplay": {
        "game": "openspiel/connect_four", "learner": "ppo",
        "learner_config": {"rollout_steps": 64, "minibatch_size": 32, "num_epochs": 1, "hidden_sizes": [32]},
        "learners": [{"id": "main", "role": "main_agent", "learner": "alphazero", "learner_config": TINY_ALPHAZERO},
                     {"id": "exploiter", "role": "main_exploiter"}],
        "rounds": 2, "steps_per_round": 100, "num_envs": 2, "eval_episodes": 2, "uniform_eval_episodes": 2,
        "snapshot": {"step_budget": 100}, "seed": 1,
    }})
    return dataclasses.replace(config, **changes)


def _comparable(league):
    """`comparable` and the AlphaZero learner's network, counters and replay."""
    main = league.learners["main"].state_dict()
    return {**comparable(league), "main_net": {k: v.tolist() for k, v in main["net"].items()},
            "main_counters": main["counters"], "main_replay": main["buffer"]["z"].tolist()}


def test_a_mixed_league_runs_two_rounds_with_alphazero_against_ppo_entries(tmp_path):
    torch.set_num_threads(1)
    league = SelfPlayLeague.create(_mixed(), tmp_path / "run").run()
    assert league.finished and league.round == 2
    assert league.algorithms == {"main": ("alphazero", TINY_ALPHAZERO), "exploiter": ("ppo", league.config.learner_config)}
    for entry in league.history:
        main = entry["learners"]["main"]
        assert main["steps"] >= 100 * entry["round"]  # its own self-play moves (whole games)
        assert "alphazero/losses/total" in main["metrics"]
        assert 0.0 <= main["win_rate_vs_uniform"] <= 1.0
    members = [m for m in league.populations[0]]
    az = [i for i, m in enumerate(members) if m.info.get("learner") == "main"]
    ppo = [i for i, m in enumerate(members) if m.info.get("learner") == "exploiter"]
    assert az and ppo
    filled = league.payoffs.filled()
    assert league.payoffs.is_complete()
    for i in az:
        for j in ppo:
            assert filled[i, j] and filled[j, i]  # AZ-vs-PPO in both seat orders
            assert -1.0 <= league.payoffs.mean[0][i, j] <= 1.0
    # The member file holds the frozen network; the trainer (replay, Adam, counters) is in league.pt.
    from marl.checkpoint import load_checkpoint

    tensors, _ = load_checkpoint(tmp_path / "run" / members[az[0]].policy.file)
    assert set(tensors) == {"network"}
    summary = league.summary()
    assert summary["learner"] == "alphazero, ppo" and summary["algorithms"] == {"main": "alphazero", "exploiter": "ppo"}


def test_an_alphazero_members_matches_search_from_the_state(tmp_path, monkeypatch):
    torch.set_num_threads(1)
    league = SelfPlayLeague.create(_mixed(rounds=1), tmp_path / "run").run()
    member = next(m for m in league.populations[0] if m.info.get("learner") == "main")
    league.pool.worker._policies.clear()  # the member is built afresh from its file's tensors
    policy = league.member_policy(member)
    calls = {"act_state": 0}
    states = []
    real = type(policy).act_state

    def counting(self, state, rng):
        calls["act_state"] += 1
        states.append(str(state))
        return real(self, state, rng)

    def head_only(self, obs, legal_mask=None, *, rng):
        raise AssertionError("an AlphaZero member must play with search, not act() on observations")

    monkeypatch.setattr(type(policy), "act_state", counting)
    monkeypatch.setattr(type(policy), "act", head_only)
    uniform = league.member_policy(league.populations[0][0])
    played = league.play(policy, uniform, 4, seed=5)
    assert played.shape == (4, 2) and calls["act_state"] > 0
    # The search saw the real game state: the empty board at the start of each game it opened.
    assert states.count(str(pyspiel.load_game("connect_four").new_initial_state())) == 4
    # Against a PPO member (which acts on observations), in seat 1, the AlphaZero member still searches.
    ppo_member = next(m for m in league.populations[0] if m.info.get("learner") == "exploiter")
    calls["act_state"] = 0
    league.play(league.member_policy(ppo_member), policy, 2, seed=6)
    assert calls["act_state"] > 0


def test_search_finds_a_win_the_untrained_policy_head_misses():
    """x has three in a column and is to move: search plays the winning column, the near-uniform head does not."""
    torch.set_num_threads(1)
    config = _mixed(rounds=1)
    config.learners[0].learner_config = {**TINY_ALPHAZERO, "eval_simulations": 64}
    league = SelfPlayLeague(config, None)
    policy = league.greedy_policy("main")
    game = pyspiel.load_game("connect_four")
    tried = []
    for column in range(6):
        state = game.new_initial_state()
        for action in (column, column + 1, column, column + 1, column, 6):  # x: three in `column`; x to move
            state.apply_action(action)
        obs = np.asarray(state.observation_tensor(0), dtype=np.float32)[None]
        mask = np.asarray(state.legal_actions_mask(0), dtype=np.int8)[None]
        head = int(policy.act(obs, mask, rng=np.random.default_rng(0))[0])
        tried.append(head)
        if head != column:
            break
    assert head != column, f"the untrained head played every winning column: {tried}"
    assert policy.act_state(state, np.random.default_rng(0)) == column


def test_resume_after_a_round_is_exact(tmp_path):
    torch.set_num_threads(1)
    reference, resumed = whole_and_resumed(_mixed(), tmp_path)
    assert _comparable(resumed) == _comparable(reference)


@pytest.mark.parametrize("learner, message", [
    ({"id": "main", "learner": "alphazero", "learner_config": {"num_simulatons": 8}},
     r"^selfplay\.learners\[0\]\.learner_config\.num_simulatons: unknown key .*did you mean 'num_simulations'"),
    ({"id": "main", "learner": "alphazero", "learner_config": {"num_simulations": "many"}},
     r"^selfplay\.learners\[0\]\.learner_config\.num_simulations: expected int"),
    ({"id": "main", "learner": "alphazro"}, r"^selfplay\.learners\[0\]\.learner: unknown learner 'alphazro'.*'alphazero'"),
    ({"id": "main", "learner_cfg": {}}, r"^selfplay\.learners\[0\]\.learner_cfg: unknown key .*'learner_config'"),
    ({"id": "main", "learner_config": {"rollout_step": 64}}, r"^selfplay\.learners\[0\]\.learner_config\.rollout_step: unknown key"),
])
def test_a_bad_per_learner_key_is_a_one_line_error_naming_its_path(learner, message):
    with pytest.raises(LeagueConfigError, match=message) as caught:
        config_from_dict({"selfplay": {"game": "openspiel/connect_four", "learners": [learner]}})
    assert "\n" not in str(caught.value)


def test_alphazero_needs_a_symmetric_openspiel_game():
    with pytest.raises(LeagueConfigError, match=r"^selfplay\.learners\[0\]\.learner: alphazero plays both seats"):
        config_from_dict({"selfplay": {"game": "mpe/simple_tag", "sides": {"a": ["adversary_0"], "b": ["agent_0"]},
                                       "learners": [{"id": "x", "role": "fictitious_self_play", "side": "a",
                                                     "learner": "alphazero"}]}})
    with pytest.raises(LeagueConfigError, match=r"^selfplay\.learners\[0\]\.learner: alphazero searches OpenSpiel games"):
        SelfPlayLeague(config_from_dict({"selfplay": {"game": "classic/tictactoe", "learners": [
            {"id": "x", "learner": "alphazero"}]}}), None)


def test_unset_per_learner_overrides_are_left_out_of_the_stored_config():
    config = config_from_dict({"selfplay": {"game": "openspiel/tic_tac_toe"}})
    assert "learner_config: null" not in dump_config(config) and "- id: main\n    role: self_play\n" in dump_config(config)
    assert config_from_dict({"selfplay": {"game": "openspiel/tic_tac_toe", "learner_config": {"rollout_steps": 64},
                                          "learners": [{"id": "a", "learner": "ppo"}, {"id": "b", "learner": "dqn"}]}})
