"""Self-play leagues of RL learners (league.selfplay): presets, exact resume, AlphaStar resets, config errors."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from league.errors import LeagueConfigError, LeagueStateError
from league.population import AnchorPolicy, UniformPolicy
from league.selfplay import SelfPlayLeague, config_from_dict
from marl.schema import load_yaml
from selfplay_support import comparable, whole_and_resumed

PRESETS = Path(__file__).resolve().parents[2] / "configs" / "league"
SELFPLAY_PRESETS = sorted(p.name for p in PRESETS.glob("*.yaml") if "selfplay:" in p.read_text())


def _small(config, **changes):
    learner_config = {**config.learner_config, "rollout_steps": 128, "minibatch_size": 64, "num_epochs": 1}
    values = dict(rounds=2, steps_per_round=200, num_envs=2, eval_episodes=2, uniform_eval_episodes=2,
                  learner_config=learner_config)
    values.update(changes)
    return dataclasses.replace(config, **values)


def _tic_tac_toe(**changes):
    config = config_from_dict({"selfplay": {
        "game": "openspiel/tic_tac_toe", "learner": "ppo",
        "learners": [{"id": "main", "role": "main_agent"}, {"id": "exploiter", "role": "main_exploiter"}],
        "snapshot": {"step_budget": 200}, "seed": 3,
    }})
    return _small(config, **changes)


@pytest.mark.parametrize("preset", SELFPLAY_PRESETS)
def test_every_selfplay_preset_runs_a_round(preset, tmp_path):
    assert {"connect_four_alphastar.yaml", "simple_tag_pfsp.yaml"} <= set(SELFPLAY_PRESETS)
    config = config_from_dict(load_yaml(PRESETS / preset))
    # Each of the matches_per_round segments splits its steps evenly between the seats (an odd step is
    # dropped, test_matches_per_round...): 50 steps a segment keep the round at steps_per_round or more.
    config = _small(config, rounds=1, steps_per_round=max(200, 50 * config.matches_per_round))
    league = SelfPlayLeague.create(config, tmp_path / "run").run()
    assert league.finished and league.round == 1
    entry = league.history[-1]
    assert set(entry["learners"]) == {s.id for s in config.learners}
    for record in entry["learners"].values():
        assert 0.0 <= record["win_rate_vs_uniform"] <= 1.0 and record["steps"] >= config.steps_per_round
        if config.sides is None:  # symmetric: the overall rate is the mean of the two seats' (equal halves)
            seats = record["win_rate_vs_uniform_by_seat"]
            assert len(seats) == 2 and record["win_rate_vs_uniform"] == pytest.approx(sum(seats) / 2)
        else:
            assert "win_rate_vs_uniform_by_seat" not in record
        assert "snapshot" in record  # the last round snapshots every learner
    assert SelfPlayLeague.load(tmp_path / "run").round == 1


def test_resumed_league_ends_identical_to_an_uninterrupted_one(tmp_path):
    torch.set_num_threads(1)
    reference, resumed = whole_and_resumed(_tic_tac_toe(), tmp_path)
    assert comparable(resumed) == comparable(reference)
    # Snapshots are frozen members with their own files; the table covers every pair, both seat orders.
    members = [m for p in reference.populations for m in p]
    assert members[0].policy == UniformPolicy()
    assert all((tmp_path / "whole" / m.policy.file).exists() for m in members[1:])
    assert reference.payoffs.is_complete()


def test_main_exploiter_is_reset_on_every_snapshot(tmp_path):
    from marl.checkpoint import load_checkpoint

    # 1200 moves a round: each seat's 600 give the learner ~300 of its own, enough for PPO updates.
    league = SelfPlayLeague.create(_tic_tac_toe(rounds=1, steps_per_round=1200), tmp_path / "run").run()
    record = league.history[-1]["learners"]
    assert record["exploiter"].get("reset") is True and "reset" not in record["main"]
    assert league.resets == {"main": 0, "exploiter": 1}
    # The snapshot kept the trained parameters; the live exploiter starts again from scratch.
    snapshot = next(m for m in league.populations[0] if m.id == record["exploiter"]["snapshot"])
    saved = load_checkpoint(tmp_path / "run" / snapshot.policy.file)[0]["learner"]
    assert saved["num_updates"] > 0
    assert league.learners["exploiter"].state_dict()["num_updates"] == 0
    assert league.learners["main"].state_dict()["num_updates"] > 0


@pytest.mark.parametrize("data, message", [
    ({"selfplay": {"game": "openspiel/tic_tac_toe", "learners": [{"id": "a", "role": "boss"}]}}, "unknown role"),
    ({"selfplay": {"game": "openspiel/tic_tac_toe", "rounds": "many"}}, "selfplay.rounds"),
    ({"selfplay": {"game": "openspiel/tic_tac_toe", "learner_config": {"lr": 1}}}, "selfplay.learner_config.lr"),
    ({"selfplay": {"game": "mpe/simple_tag", "sides": {"a": ["adversary_0"], "b": ["agent_0"]},
                   "learners": [{"id": "x", "role": "main_agent", "side": "a"}]}}, "team games"),
    ({"selfplay": {"game": "openspiel/tic_tac_toe", "learners": [{"id": "a", "role": "self_play",
                                                                 "weighting": "thompson"}]}}, "does not draw"),
    ({"selfplay": {"game": "openspiel/tic_tac_toe", "learners": [{"id": "a", "role": "prioritized_fictitious_self_play",
                                                                 "weighting": "greedy"}]}}, r"learners\[0\].weighting"),
])
def test_config_errors_name_the_key(data, message):
    with pytest.raises(LeagueConfigError, match=message):
        config_from_dict(data)


def test_a_game_with_unequal_seats_needs_sides():
    with pytest.raises(LeagueConfigError, match="selfplay.sides"):
        SelfPlayLeague(config_from_dict({"selfplay": {"game": "mpe/simple_tag"}}), None)


def test_win_rates_feed_matchmaking(tmp_path):
    league = SelfPlayLeague.create(_tic_tac_toe(rounds=2), tmp_path / "run").run()
    rates = league._win_rates()
    ids = [m.id for m in league.populations[0]]
    assert list(rates.ids) == ids
    matrix = np.asarray(rates.matrix)
    off = ~np.eye(len(ids), dtype=bool)
    assert np.all((matrix[off] >= 0) & (matrix[off] <= 1))
    # Every sampled pair carries its episodes (both seat orders), what the bandit weightings read.
    filled = league.payoffs.filled()
    np.testing.assert_array_equal(rates.counts, league.payoffs.count + league.payoffs.count.T)
    assert rates.counts[filled].min() > 0


def test_a_learner_can_draw_its_opponents_by_thompson_sampling(tmp_path):
    config = _tic_tac_toe(rounds=2)
    learners = [dataclasses.replace(spec, weighting="thompson") if spec.role != "self_play" else spec
                for spec in config.learners]
    league = SelfPlayLeague.create(dataclasses.replace(config, learners=learners), tmp_path / "run").run()
    strategies = {lid: s for lid, s in league.matchmaker.strategies.items()}
    assert all(getattr(s, "weighting", "thompson") == "thompson" for s in strategies.values())
    assert len(league.history) == 2


def test_an_exploiter_before_the_main_agents_first_snapshot_plays_the_initial_member(tmp_path):
    # Large step budget: nobody snapshots in round 1, so the exploiter's "latest main" is the start member.
    config = _tic_tac_toe(rounds=2, snapshot=dataclasses.replace(_tic_tac_toe().snapshot, step_budget=10_000,
                                                                  win_rate_threshold=1.0))
    league = SelfPlayLeague.create(config, tmp_path / "run")
    entry = league.step()
    assert entry["learners"]["exploiter"]["opponent"] == "p0-0000"
    assert "snapshot" not in entry["learners"]["main"]


def test_cli_runs_resumes_and_reports_a_selfplay_league(tmp_path, capsys):
    import json

    import yaml

    from marl.cli import main

    config = tmp_path / "sp.yaml"
    config.write_text(yaml.safe_dump({"selfplay": {
        "game": "openspiel/tic_tac_toe", "learner": "ppo",
        "learner_config": {"rollout_steps": 128, "minibatch_size": 64, "num_epochs": 1},
        "learners": [{"id": "main", "role": "main_agent"}], "rounds": 1, "steps_per_round": 200, "num_envs": 2,
        "eval_episodes": 2, "uniform_eval_episodes": 2, "snapshot": {"step_budget": 200}}}))
    out = tmp_path / "league"
    assert main(["league", "run", str(config), "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["round"] == 1
    assert main(["league", "resume", str(out), "--generations", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["round"] == 2
    assert main(["league", "status", str(out)]) == 0
    status = capsys.readouterr().out
    assert "round 2/2" in status
    seats = SelfPlayLeague.load(out).history[-1]["learners"]["main"]["win_rate_vs_uniform_by_seat"]
    assert f"(as player 0 {seats[0]:.3f}, as player 1 {seats[1]:.3f})" in status
    last = SelfPlayLeague.load(out).history[-1]["learners"]["main"]
    entropy = last["metrics"]["losses/entropy"]
    assert 0.0 < entropy <= np.log(9) + 1e-6  # tic-tac-toe has at most 9 legal moves
    assert "policy entropy" in status
    assert re.search(rf"^2 +main +\S+ +{last['win_rate_vs_uniform']:.3f} +{entropy:.3f} ", status, re.M)
    assert main(["league", "report", str(out), "--json"]) == 0
    files = {p.split("/")[-1] for p in json.loads(capsys.readouterr().out)["files"]}
    assert files == {"win_rate_vs_uniform.png", "elo.png", "snapshot_elo.png", "payoff_heatmap.png", "report.md"}
    report = (out / "report" / "report.md").read_text()
    assert "| 2 | main |" in report and f"| {seats[0]:.3f} / {seats[1]:.3f} | {entropy:.3f} |" in report


def test_agent_id_gives_the_shared_learner_its_seat(tmp_path):
    torch.set_num_threads(1)
    league = SelfPlayLeague.create(_tic_tac_toe(agent_id=True, rounds=1), tmp_path / "run")
    observation_size = int(np.prod(league.observation_spaces[league.agents[0]]["observation"].shape))
    space, _, append = league.game.side_space("both")
    assert append and space.shape == (observation_size + 2,)
    # In play and in training each seat's policy sees its own one-hot id after the observation.
    seen = {}

    class Probe:
        def act(self, obs, legal_mask=None, rng=None):
            seen.setdefault(obs.shape[1], set()).update(map(tuple, np.asarray(obs)[:, -2:].tolist()))
            return np.asarray([int(np.flatnonzero(m)[0]) for m in legal_mask])

    table = league.game.play_table(Probe(), Probe(), swap=False)
    league.play(Probe(), Probe(), 2, seed=0)
    assert set(table) == set(league.agents)
    assert seen == {observation_size + 2: {(1.0, 0.0), (0.0, 1.0)}}
    league.run()
    assert league.finished and SelfPlayLeague.load(tmp_path / "run").config.agent_id


def test_matches_per_round_split_the_round_between_fresh_opponents(tmp_path):
    torch.set_num_threads(1)
    league, resumed = whole_and_resumed(_tic_tac_toe(matches_per_round=3, rounds=3, steps_per_round=301), tmp_path)
    for entry in league.history:
        for record in entry["learners"].values():
            assert len(record["opponents"]) == len(record["branches"]) == 3
            assert record["opponent"] == record["opponents"][0]
    # Every round still trains about steps_per_round env steps per learner: segments of 101, 100,
    # 100 steps, half in each seat (50 + 50 each), as one 301-step segment gives 150 + 150.
    assert league.learner_steps == {"main": 900, "exploiter": 900}
    # Later rounds see more members; the three draws of a round are not forced to agree.
    assert any(len(set(r["opponents"])) > 1 for e in league.history[1:] for r in e["learners"].values())
    # Resuming mid-run ends where the uninterrupted run ends.
    assert comparable(resumed) == comparable(league)


def test_perspective_swap_shows_seat_one_the_board_from_its_side(tmp_path):
    # OpenSpiel tic-tac-toe observes three absolute planes of 9 cells: empty, nought (player 1),
    # cross (player 0). With [9, 18, 9], seat 1 sees its own noughts where seat 0 sees its crosses.
    torch.set_num_threads(1)
    league = SelfPlayLeague.create(_tic_tac_toe(perspective_swap=[9, 18, 9], rounds=1), tmp_path / "run")
    seen = {0: [], 1: []}

    class Probe:
        def __init__(self, seat):
            self.seat = seat

        def act(self, obs, legal_mask=None, rng=None):
            seen[self.seat].extend(np.asarray(obs).tolist())
            return np.asarray([int(np.flatnonzero(m)[0]) for m in legal_mask])

    league.play(Probe(0), Probe(1), 1, seed=0)
    first_reply = np.asarray(seen[1][0])  # seat 0 has put a cross in cell 0
    assert first_reply[9] == 1.0 and first_reply[18] == 0.0  # ... which seat 1 sees in the "own pieces" plane
    assert np.asarray(seen[0][1])[18] == 1.0 and np.asarray(seen[0][1])[9 + 1] == 1.0  # seat 0: absolute planes

    # Stored seat-1 transitions are swapped the same way; seat 0's are left as the game gives them.
    from marl.core import Transitions

    obs = np.arange(2 * 27, dtype=np.float32).reshape(2, 27)
    batch = Transitions(obs=obs, actions=np.zeros(2, dtype=np.int64), rewards=np.zeros(2), next_obs=obs + 100,
                        terminated=np.zeros(2, dtype=bool), truncated=np.zeros(2, dtype=bool))
    mine = league.game.learner_transitions(batch, "both", league.agents[1])
    expected = np.concatenate([obs[:, :9], obs[:, 18:27], obs[:, 9:18]], axis=1)
    np.testing.assert_array_equal(mine.obs, expected)
    np.testing.assert_array_equal(mine.next_obs, expected + 100)
    np.testing.assert_array_equal(league.game.learner_transitions(batch, "both", league.agents[0]).obs, obs)
    league.run()
    assert league.finished and SelfPlayLeague.load(tmp_path / "run").config.perspective_swap == [9, 18, 9]


@pytest.mark.parametrize("swap, message", [
    ([9, 18], "expected \\[start_a, start_b, length\\]"),
    ([9, 14, 9], "overlap"),
    ([9, 20, 9], "reaches past the 27"),
    ([-1, 18, 9], "starts must be >= 0"),
])
def test_perspective_swap_errors_name_the_key(swap, message):
    with pytest.raises(LeagueConfigError, match=f"selfplay.perspective_swap: .*{message}"):
        SelfPlayLeague(_tic_tac_toe(perspective_swap=swap), None)


def test_perspective_swap_needs_a_symmetric_league():
    config = config_from_dict({"selfplay": {
        "game": "mpe/simple_tag", "sides": {"adversary": ["adversary_0", "adversary_1", "adversary_2"],
                                            "agent": ["agent_0"]},
        "learners": [{"id": "a", "role": "fictitious_self_play", "side": "adversary"},
                     {"id": "b", "role": "fictitious_self_play", "side": "agent"}],
        "perspective_swap": [0, 2, 2]}})
    with pytest.raises(LeagueConfigError, match="selfplay.perspective_swap: only symmetric"):
        SelfPlayLeague(config, None)


def test_perspective_swap_is_read_from_the_config_file():
    data = {"selfplay": {"game": "openspiel/connect_four", "perspective_swap": [0, 42, 42]}}
    assert config_from_dict(data).perspective_swap == [0, 42, 42]
    with pytest.raises(LeagueConfigError, match="selfplay.perspective_swap"):
        config_from_dict({"selfplay": {"game": "openspiel/connect_four", "perspective_swap": "planes"}})


def _connect_four_with_anchor(**anchor):
    config = config_from_dict({"selfplay": {
        "game": "openspiel/connect_four", "learner": "ppo", "learner_config": {"hidden_sizes": [16]},
        "learners": [{"id": "main", "role": "main_agent"}, {"id": "exploiter", "role": "main_exploiter"}],
        "anchor": {"policy": "winning_random", "share": 0.4, **anchor}, "perspective_swap": [0, 42, 42],
        "matches_per_round": 10, "seed": 5,
    }})
    return _small(config, rounds=2, steps_per_round=200)


def test_winning_random_anchor_takes_immediate_wins_else_plays_uniformly():
    import pyspiel

    from games.openspiel_env import observation_vector
    from games.tactics import connect_four_winning_moves
    from league.selfplay_play import WinningRandomPolicy

    state = pyspiel.load_game("connect_four").new_initial_state()
    for action in (0, 0, 1, 1, 2, 2):  # player 0 to move with three in the bottom row
        state.apply_action(action)
    opening = observation_vector(pyspiel.load_game("connect_four").new_initial_state(), 0)
    obs = np.stack([observation_vector(state, 0), opening])
    legal = np.ones((2, 7), bool)
    legal[1, 6] = False
    policy = WinningRandomPolicy(7, connect_four_winning_moves)
    probs = policy.action_probabilities(obs, legal)
    np.testing.assert_allclose(probs[0], np.eye(7)[3])
    np.testing.assert_allclose(probs[1], [1 / 6] * 6 + [0.0])
    actions = np.array([policy.act(obs, legal, rng=np.random.default_rng(s)) for s in range(300)])
    assert (actions[:, 0] == 3).all() and set(actions[:, 1]) == set(range(6))


def test_an_anchor_joins_the_league_and_takes_its_share_of_the_main_agents_matches(tmp_path):
    torch.set_num_threads(1)
    league, resumed = whole_and_resumed(_connect_four_with_anchor(), tmp_path)
    members = list(league.populations[0])
    assert [m.role for m in members[:2]] == ["initial", "anchor"] and members[1].policy == AnchorPolicy("winning_random")
    assert type(league.member_policy(members[1])).__name__ == "WinningRandomPolicy"
    branches = [b for e in league.history for b in e["learners"]["main"]["branches"]]
    assert 2 <= branches.count("anchor") <= 14  # 20 draws at probability 0.4
    assert all(o == members[1].id for e in league.history for o, b in
               zip(e["learners"]["main"]["opponents"], e["learners"]["main"]["branches"]) if b == "anchor")
    assert "anchor" not in [b for e in league.history for b in e["learners"]["exploiter"]["branches"]]
    assert league.payoffs.is_complete()  # the anchor has its payoff entries like every member
    # The anchor member and its matches survive a resume; the stored config keeps the anchor.
    assert resumed.config.anchor == league.config.anchor
    assert comparable(resumed) == comparable(league)


@pytest.mark.parametrize("change, message", [
    ({"anchor": {"policy": "bot"}}, "selfplay.anchor.policy: unknown value 'bot'"),
    ({"anchor": {"share": 1.0}}, "selfplay.anchor.share"),
    ({"anchor": {"share": 0}}, "selfplay.anchor.share"),
    ({"anchor": {"sharee": 0.2}}, "selfplay.anchor.sharee: unknown key"),
    ({"game": "openspiel/tic_tac_toe"}, "winning_random reads immediate wins"),
    ({"learners": [{"id": "x", "role": "self_play"}]}, "no main_agent"),
])
def test_anchor_config_errors_name_the_key(change, message):
    data = {"game": "openspiel/connect_four", "learners": [{"id": "main", "role": "main_agent"}], "anchor": {}}
    data.update(change)
    with pytest.raises(LeagueConfigError, match=message):
        config_from_dict({"selfplay": data})


def test_a_team_league_takes_no_anchor():
    with pytest.raises(LeagueConfigError, match="only symmetric"):
        config_from_dict({"selfplay": {"game": "mpe/simple_tag", "sides": {"a": ["adversary_0", "adversary_1", "adversary_2"],
                                                                           "b": ["agent_0"]},
                                       "learners": [{"id": "x", "role": "fictitious_self_play", "side": "a"}],
                                       "anchor": {"policy": "uniform"}}})


def test_a_league_directory_declares_its_kind_and_opens_through_the_engine(tmp_path):
    import json

    from league.engine import LeagueEngine, open_league

    league = SelfPlayLeague.create(_tic_tac_toe(rounds=1), tmp_path / "run")
    assert isinstance(league, LeagueEngine) and league.kind == "selfplay"
    assert json.loads((tmp_path / "run" / "league.json").read_text()) == {"kind": "selfplay", "format_version": 1}
    league.run()
    opened = open_league(tmp_path / "run")
    assert type(opened) is SelfPlayLeague and opened.finished and comparable(opened) == comparable(league)
    with pytest.raises(LeagueConfigError, match="already holds a league"):
        SelfPlayLeague.create(_tic_tac_toe(rounds=1), tmp_path / "run")


def test_a_league_directory_without_a_manifest_loads_as_format_version_one(tmp_path):
    """A directory written before league.json existed: league.pt alone, its members with a null parent."""
    import json

    from marl.checkpoint import load_checkpoint, save_checkpoint

    torch.set_num_threads(1)
    reference, _ = whole_and_resumed(_tic_tac_toe(), tmp_path)
    old = tmp_path / "killed"
    (old / "league.json").unlink()
    tensors, meta = load_checkpoint(old / "league.pt")
    for population in meta["populations"]:
        for member in population["members"]:
            member["parent"] = None
    save_checkpoint(old / "league.pt", tensors, meta)
    league = SelfPlayLeague.load(old)
    assert league.round == 2 and comparable(league) == comparable(reference)
    # A killed old-format run resumes exactly too: round 1 of it, without its manifest.
    first = SelfPlayLeague.create(_tic_tac_toe(), tmp_path / "old_killed")
    first.step()
    (tmp_path / "old_killed" / "league.json").unlink()
    resumed = SelfPlayLeague.load(tmp_path / "old_killed")
    assert not (tmp_path / "old_killed" / "league.json").exists()  # loading writes nothing
    assert comparable(resumed.run()) == comparable(reference)
    # Its first save in the new format declares it.
    assert json.loads((tmp_path / "old_killed" / "league.json").read_text()) == {"kind": "selfplay", "format_version": 1}


def test_a_directory_of_another_format_or_kind_is_refused_in_one_line(tmp_path):
    import json

    league = SelfPlayLeague.create(_tic_tac_toe(rounds=1), tmp_path / "run")
    manifest = tmp_path / "run" / "league.json"
    manifest.write_text(json.dumps({"kind": "selfplay", "format_version": 7}))
    with pytest.raises(LeagueStateError, match=r"format version 7; this version of marl reads format versions 1 to 1$"):
        SelfPlayLeague.load(league.out)
    manifest.write_text(json.dumps({"kind": "psro", "format_version": 1}))
    with pytest.raises(LeagueStateError, match="a psro league, not a self-play league"):
        SelfPlayLeague.load(league.out)
    with pytest.raises(LeagueStateError, match="is not a league directory"):
        SelfPlayLeague.load(tmp_path)
    with pytest.raises(LeagueStateError, match="no such directory"):
        SelfPlayLeague.load(tmp_path / "missing")


def test_load_with_generations_raises_the_round_budget(tmp_path):
    SelfPlayLeague.create(_tic_tac_toe(rounds=1), tmp_path / "run").run()
    assert SelfPlayLeague.load(tmp_path / "run").finished
    more = SelfPlayLeague.load(tmp_path / "run", generations=2)
    assert more.config.rounds == 2 and not more.finished
    more.run()
    assert SelfPlayLeague.load(tmp_path / "run").round == 2
    with pytest.raises(LeagueConfigError, match="generations: 1 would shrink the league"):
        SelfPlayLeague.load(tmp_path / "run", generations=1)


def test_an_executor_other_than_local_or_ray_is_refused_not_ignored(tmp_path):
    from marl.executors import LocalExecutor

    class Remote:
        def map(self, fn, jobs):
            return [fn(job) for job in jobs]

    with pytest.raises(LeagueConfigError, match="trains on the local or the Ray executor, not a Remote"):
        SelfPlayLeague.create(_tic_tac_toe(rounds=1), tmp_path / "run", executor=Remote())
    assert not (tmp_path / "run").exists()
    league = SelfPlayLeague.create(_tic_tac_toe(rounds=1), tmp_path / "run", executor=LocalExecutor())
    assert SelfPlayLeague.load(league.out, executor=LocalExecutor()).round == 0


def test_a_recurrent_learner_plays_a_selfplay_league_and_resumes_identically(tmp_path):
    """recurrent_ppo as the league's learner: it trains, its snapshots play as opponents, a resume changes nothing."""
    torch.set_num_threads(1)
    config = _tic_tac_toe(rounds=3, learner="recurrent_ppo", learner_config={
        "rollout_steps": 128, "minibatch_size": 8, "num_epochs": 1, "sequence_length": 5, "recurrent_size": 16})
    whole, resumed = whole_and_resumed(config, tmp_path)
    assert comparable(whole) == comparable(resumed)
    assert whole.learners["main"].state_dict()["num_updates"] > 0
    assert whole.learners["main"].state_dict()["algorithm"] == "recurrent_ppo"
    assert len(whole.populations[0]) >= 2  # a snapshot of the recurrent learner joined as a member
