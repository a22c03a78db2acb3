"""The demonstrations format and recorder (marl.imitation.demonstrations) and `marl demos`."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from marl.cli import main
from marl.imitation.demonstrations import (Demonstrations, DemonstrationsError, load_demonstrations,
                                           record_demonstrations, save_demonstrations)
from marl.play import UniformRandomPolicy
from tests.marl.imitation_experts import CARTPOLE, cartpole_demonstrations

TIC_TAC_TOE = "openspiel/tic_tac_toe"


def test_recording_keeps_every_step_of_each_episode_in_order_with_the_collectors_returns() -> None:
    demos = record_demonstrations(CARTPOLE, None, {"agent_0": UniformRandomPolicy(__import__("gymnasium").spaces.Discrete(2))},
                                  episodes=3, seed=5)
    assert demos.num_episodes == 3 and demos.agents == ["agent_0"]
    returns = demos.episode_returns()
    # CartPole pays 1 a step: each episode's return is its number of rows, and the collector's returns agree.
    np.testing.assert_allclose(returns, [np.sum(demos.episode == k) for k in range(3)])
    np.testing.assert_allclose(returns, [r[0] for r in demos.meta["episode_returns"]])
    for k in range(3):
        rows = np.flatnonzero(demos.episode == k)
        assert demos.terminated[rows[-1]] and not demos.terminated[rows[:-1]].any()
        # Each row's next observation is the next row's observation.
        np.testing.assert_array_equal(demos.next_obs[rows[:-1]], demos.obs[rows[1:]])
    again = record_demonstrations(CARTPOLE, None, {"agent_0": UniformRandomPolicy(__import__("gymnasium").spaces.Discrete(2))},
                                  episodes=3, seed=5)
    np.testing.assert_array_equal(again.actions, demos.actions)


def test_a_file_round_trips_every_column_and_the_meta(tmp_path) -> None:
    demos = cartpole_demonstrations(2)
    path = save_demonstrations(tmp_path / "d.npz", demos)
    loaded = load_demonstrations(path)
    for name in ("obs", "actions", "rewards", "next_obs", "terminated", "truncated", "episode", "agent"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(demos, name))
    assert loaded.legal_mask is None
    assert loaded.meta["game"] == CARTPOLE and loaded.meta["source"] == "CartPoleExpert"
    assert loaded.meta["format"] == "marl-demonstrations"


def test_turn_based_games_record_each_agents_moves_with_their_masks(tmp_path) -> None:
    import games

    env = games.make(TIC_TAC_TOE)
    policies = {a: UniformRandomPolicy(env.action_space(a)) for a in env.possible_agents}
    demos = record_demonstrations(TIC_TAC_TOE, None, policies, episodes=4, seed=1)
    assert demos.agents == list(env.possible_agents) and demos.legal_mask is not None
    assert np.all(demos.legal_mask[np.arange(len(demos)), demos.actions] == 1)
    # Zero-sum: per episode the two players' returns cancel.
    returns = demos.episode_returns().reshape(4, 2)
    np.testing.assert_allclose(returns.sum(axis=1), 0.0)
    first = demos.select(agent=env.possible_agents[0], episodes=2)
    assert set(first.agent) == {0} and first.num_episodes == 2
    loaded = load_demonstrations(save_demonstrations(tmp_path / "t.npz", demos))
    np.testing.assert_array_equal(loaded.legal_mask, demos.legal_mask)


def test_select_refuses_more_episodes_than_recorded_and_unknown_agents() -> None:
    demos = cartpole_demonstrations(2)
    assert len(demos.select(episodes=1)) == int(np.sum(demos.episode == 0))
    with pytest.raises(DemonstrationsError, match="hold 2"):
        demos.select(episodes=3)
    with pytest.raises(DemonstrationsError, match="no agent 'nobody'"):
        demos.select(agent="nobody")


def _npz(**arrays) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def test_loading_refuses_other_files_with_one_line(tmp_path) -> None:
    (tmp_path / "empty.npz").write_bytes(b"")
    with pytest.raises(DemonstrationsError, match="empty"):
        load_demonstrations(tmp_path / "empty.npz")
    with pytest.raises(DemonstrationsError, match="no such file"):
        load_demonstrations(tmp_path / "missing.npz")
    (tmp_path / "text.npz").write_text("not an archive")
    with pytest.raises(DemonstrationsError, match="not a valid .npz"):
        load_demonstrations(tmp_path / "text.npz")
    (tmp_path / "other.npz").write_bytes(_npz(x=np.zeros(3)))
    with pytest.raises(DemonstrationsError, match="missing meta_json"):
        load_demonstrations(tmp_path / "other.npz")
    good = cartpole_demonstrations(1)
    path = save_demonstrations(tmp_path / "good.npz", good)
    with zipfile.ZipFile(path) as archive:
        members = {info.filename[:-4]: np.load(io.BytesIO(archive.read(info)), allow_pickle=False)
                   for info in archive.infolist()}
    meta = json.loads(members["meta_json"].tobytes())
    members["meta_json"] = np.frombuffer(json.dumps({**meta, "version": 99}).encode(), dtype=np.uint8)
    (tmp_path / "future.npz").write_bytes(_npz(**members))
    with pytest.raises(DemonstrationsError, match="version 99"):
        load_demonstrations(tmp_path / "future.npz")
    members["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    members["episode"] = members["episode"][:-1]
    (tmp_path / "short.npz").write_bytes(_npz(**members))
    with pytest.raises(DemonstrationsError, match="'episode' has"):
        load_demonstrations(tmp_path / "short.npz")


def test_pickled_arrays_are_never_loaded(tmp_path) -> None:
    buffer = io.BytesIO()
    np.savez(buffer, meta_json=np.array([{"evil": 1}], dtype=object), obs=np.zeros(1))
    (tmp_path / "pickled.npz").write_bytes(buffer.getvalue())
    with pytest.raises(DemonstrationsError, match="not numeric"):
        load_demonstrations(tmp_path / "pickled.npz")


def test_a_failed_save_writes_nothing(tmp_path) -> None:
    demos = cartpole_demonstrations(1)
    bad = Demonstrations(**{name: getattr(demos, name) for name in ("obs", "actions", "rewards", "next_obs", "terminated",
                                                                     "truncated", "episode", "agent")},
                         meta={**demos.meta, "source": object()})
    with pytest.raises(DemonstrationsError, match="not plain JSON"):
        save_demonstrations(tmp_path / "d.npz", bad)
    assert not (tmp_path / "d.npz").exists()


def test_marl_demos_records_a_trained_run_and_shows_the_file(tmp_path, capsys) -> None:
    run = tmp_path / "run"
    assert main(["train", "configs/train/ppo_cartpole.yaml", "--out", str(run), "--quiet", "--set", "num_env_steps=1024",
                 "--set", "eval_every=0"]) == 0
    capsys.readouterr()
    out = tmp_path / "demos.npz"
    assert main(["demos", "record", str(run), "--episodes", "3", "--out", str(out), "--json"]) == 0
    recorded = json.loads(capsys.readouterr().out)
    assert recorded["episodes"] == 3 and recorded["agents"] == ["agent_0"]
    demos = load_demonstrations(out)
    assert demos.meta["source"].endswith("at env step 1024")
    assert main(["demos", "show", str(out), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["transitions"] == len(demos) == recorded["transitions"]
    assert shown["mean_return"] == pytest.approx(float(np.mean(demos.episode_returns())))


def test_marl_demos_reports_bad_input_in_one_line(tmp_path, capsys) -> None:
    (tmp_path / "x.npz").write_text("junk")
    assert main(["demos", "show", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a valid .npz" in err and len(err.splitlines()) == 1
    assert main(["demos", "record", str(tmp_path / "norun"), "--episodes", "2", "--out", str(tmp_path / "o.npz")]) == 2
    assert "no training checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "o.npz").exists()


class _FirstLegalSearch:
    """A 'search' policy: decides from the game state (the lowest legal action), as AlphaZero's act_state does."""

    def act_state(self, state, rng) -> int:
        return int(state.legal_actions()[0])


def test_search_policies_are_recorded_move_by_move_after_random_openings() -> None:
    import games

    env = games.make(TIC_TAC_TOE)
    search = {a: _FirstLegalSearch() for a in env.possible_agents}
    demos = record_demonstrations(TIC_TAC_TOE, None, search, episodes=6, seed=3, opening_moves=2)
    # Every recorded action is the lowest legal one under its row's mask: the teacher's, never the opening's.
    np.testing.assert_array_equal(demos.actions, np.argmax(demos.legal_mask == 1, axis=1))
    # Two random opening moves leave seven empty cells at the first recorded move.
    firsts = [np.flatnonzero(demos.episode == k)[0] for k in range(6)]
    assert all(demos.legal_mask[i].sum() == 7 for i in firsts)
    assert len({tuple(demos.obs[i].ravel()) for i in firsts}) > 1  # the openings differ between episodes
    returns = demos.episode_returns().reshape(6, 2)
    np.testing.assert_allclose(returns.sum(axis=1), 0.0)
    np.testing.assert_allclose(returns.ravel(), np.asarray(demos.meta["episode_returns"]).ravel())
    for k in range(6):
        for a in range(2):
            rows = np.flatnonzero((demos.episode == k) & (demos.agent == a))
            assert demos.terminated[rows[-1]] and not demos.terminated[rows[:-1]].any()
            np.testing.assert_array_equal(demos.next_obs[rows[:-1]], demos.obs[rows[1:]])
    with pytest.raises(DemonstrationsError, match="opening_moves"):
        record_demonstrations(CARTPOLE, None, {"agent_0": UniformRandomPolicy(env.action_space("player_0"))},
                              episodes=1, seed=0, opening_moves=1)
