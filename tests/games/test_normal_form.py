"""NormalFormGame: validation, payoffs of mixed profiles, loaders, the catalogue and the repeated env."""

from __future__ import annotations

import json

import numpy as np
import pyspiel
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

from games.errors import GameOptionError, PayoffError, PolicyError, UnknownGameError
from games.normal_form import (
    MATRIX_GAMES,
    OPENSPIEL_NAMES,
    NormalFormGame,
    load_payoffs,
    matrix_game,
)

PD = [[[3, 0], [5, 1]], [[3, 5], [0, 1]]]


# --- validation ------------------------------------------------------------------------------


def test_ragged_payoffs_name_the_player_and_index() -> None:
    ragged = [[[1, 2], [3, 4]], [[1, 2], [3]]]
    with pytest.raises(PayoffError, match=r"player 1's payoffs are ragged: payoffs\[1\]\[1\] has 1 entry, expected 2"):
        NormalFormGame(ragged)


def test_ragged_depth_is_reported() -> None:
    with pytest.raises(PayoffError, match=r"player 0's payoffs are ragged: payoffs\[0\]\[1\]\[0\] is a list"):
        NormalFormGame([[[1, 2], [[3], 4]], [[1, 2], [3, 4]]])


def test_nan_and_inf_name_player_and_joint_action() -> None:
    payoffs = np.zeros((2, 2, 3))
    payoffs[1, 1, 2] = np.nan
    with pytest.raises(PayoffError, match=r"player 1 at joint action \(1, 2\) is nan"):
        NormalFormGame(payoffs)
    payoffs[1, 1, 2] = 0.0
    payoffs[0, 0, 1] = np.inf
    with pytest.raises(PayoffError, match=r"player 0 at joint action \(0, 1\) is inf"):
        NormalFormGame(payoffs)


@pytest.mark.parametrize(
    ("payoffs", "message"),
    [
        ([], "empty"),
        ([[[1, 2]]], "at least 2 players, got 1"),
        (np.zeros((1, 3)), "at least 2 players, got 1"),
        (np.zeros((2, 0, 3)), "player 0 has no actions"),
        (np.zeros((3, 2, 2)), "3 players need 3 action dimensions"),
        ([[[1, "x"], [3, 4]], [[1, 2], [3, 4]]], r"payoffs\[0\]\[0\]\[1\] is not a number: 'x'"),
        (5.0, "single number"),
        (np.array([[["a"]]]), "real numbers"),
    ],
)
def test_malformed_payoffs_are_rejected(payoffs: object, message: str) -> None:
    with pytest.raises(PayoffError, match=message):
        NormalFormGame(payoffs)


def test_names_are_validated() -> None:
    with pytest.raises(PayoffError, match="players has 3 names, expected 2"):
        NormalFormGame(PD, players=["a", "b", "c"])
    with pytest.raises(PayoffError, match=r"players\[1\] repeats the name 'a'"):
        NormalFormGame(PD, players=["a", "a"])
    with pytest.raises(PayoffError, match=r"actions\[1\] \(player 1\) has 3 names, expected 2"):
        NormalFormGame(PD, actions=[["c", "d"], ["c", "d", "e"]])
    with pytest.raises(PayoffError, match="one per player"):
        NormalFormGame(PD, actions=[["c", "d"]])


def test_payoffs_are_a_read_only_copy() -> None:
    source = np.array(PD, dtype=float)
    game = NormalFormGame(source)
    source[0, 0, 0] = 99.0
    assert game.payoffs[0, 0, 0] == 3.0
    with pytest.raises(ValueError):
        game.payoffs[0, 0, 0] = 1.0
    assert game.players == ["player_0", "player_1"]
    assert game.actions == [["a0", "a1"], ["a0", "a1"]]
    assert game.num_actions == (2, 2)


# --- structure and payoffs -------------------------------------------------------------------


def test_structure_predicates() -> None:
    assert matrix_game("rps").is_zero_sum()
    assert not matrix_game("prisoners_dilemma").is_zero_sum()
    shifted = NormalFormGame(np.array(matrix_game("rps").payoffs) + 2.0)
    assert not shifted.is_zero_sum() and shifted.is_constant_sum()
    assert not matrix_game("prisoners_dilemma").is_constant_sum()
    assert matrix_game("coordination").is_cooperative()
    assert not matrix_game("battle_of_sexes").is_cooperative()


def test_expected_payoffs_of_mixed_and_pure_profiles() -> None:
    rps = matrix_game("rps")
    np.testing.assert_allclose(rps.expected_payoffs([[1 / 3] * 3, [1 / 3] * 3]), [0.0, 0.0], atol=1e-12)
    # rock against (1/2 paper, 1/2 scissors): -1/2 + 1/2 = 0; paper against (1/2, 1/2, 0) rock/paper: 1/2.
    np.testing.assert_allclose(rps.expected_payoffs([[0, 1, 0], [0.5, 0.5, 0]]), [0.5, -0.5])
    pd = matrix_game("prisoners_dilemma")  # OpenSpiel's matrix_pd: C/C 5, C/D 0/10, D/D 1
    expected = {(0, 0): [5, 5], (0, 1): [0, 10], (1, 0): [10, 0], (1, 1): [1, 1]}
    for (a, b), value in expected.items():
        profile = [np.eye(2)[a], np.eye(2)[b]]
        np.testing.assert_allclose(pd.expected_payoffs(profile), value)
    # A profile keyed by agent id gives the same answer as one in player order.
    np.testing.assert_allclose(pd.expected_payoffs({"player_1": [1, 0], "player_0": [0, 1]}), [10, 0])


def test_expected_payoffs_three_players() -> None:
    rng = np.random.default_rng(0)
    payoffs = rng.normal(size=(3, 2, 3, 4))
    game = NormalFormGame(payoffs)
    profile = [rng.dirichlet(np.ones(n)) for n in (2, 3, 4)]
    brute = np.einsum("pijk,i,j,k->p", payoffs, *profile)
    np.testing.assert_allclose(game.expected_payoffs(profile), brute)
    for p in range(3):
        deviations = game.deviation_payoffs(profile, p)
        assert deviations.shape == (game.num_actions[p],)
        np.testing.assert_allclose(deviations @ profile[p], brute[p])
    np.testing.assert_allclose(game.deviation_payoffs(profile, 1), np.einsum("ijk,i,k->j", payoffs[1], profile[0], profile[2]))


def test_deviation_payoffs_at_biased_rps_equilibrium_are_equal() -> None:
    brps = matrix_game("biased_rps")
    nash = [[1 / 16, 5 / 8, 5 / 16]] * 2
    for p in (0, 1):
        np.testing.assert_allclose(brps.deviation_payoffs(nash, p), [0.0, 0.0, 0.0], atol=1e-12)
    # Against pure rock the column player's payoffs are -(row payoffs' first row)... column entries.
    np.testing.assert_allclose(brps.deviation_payoffs([[1, 0, 0], [1 / 3] * 3], "player_1"), [0, 25, -50])


@pytest.mark.parametrize(
    ("profile", "message"),
    [
        ([[1, 0]], "has 1 strategies, expected 2"),
        ([[1, 0, 0], [1, 0]], r"player 1 has shape \(2,\), expected \(3,\)"),
        ([[1.2, -0.2, 0], [1, 0, 0]], "player 0 gives action 1 the negative probability -0.2"),
        ([[1, 0, 0], [0.5, 0.2, 0.2]], "player 1 sums to 0.9"),
        ({"player_0": [1, 0, 0]}, r"missing \['player_1'\]"),
    ],
)
def test_bad_profiles_raise_policy_error(profile: object, message: str) -> None:
    with pytest.raises(PolicyError, match=message):
        matrix_game("rps").expected_payoffs(profile)


def test_bad_player_index() -> None:
    with pytest.raises(PolicyError, match="player index 2 is out of range"):
        matrix_game("rps").deviation_payoffs([[1 / 3] * 3] * 2, 2)


# --- dict / file formats ---------------------------------------------------------------------


def test_dict_round_trip_and_single_matrix_means_zero_sum() -> None:
    game = NormalFormGame(PD, players=["row", "col"], actions=[["c", "d"], ["c", "d"]], name="pd")
    assert NormalFormGame.from_dict(json.loads(json.dumps(game.to_dict()))) == game
    zero_sum = NormalFormGame.from_dict({"payoffs": [[1, -2], [3, 0]]})
    np.testing.assert_array_equal(zero_sum.payoffs[1], [[-1, 2], [-3, 0]])
    assert zero_sum.is_zero_sum()
    with pytest.raises(PayoffError, match="unknown key 'payof'"):
        NormalFormGame.from_dict({"payof": [[1]]})
    with pytest.raises(PayoffError, match=r"the payoff matrix is ragged: payoffs\[1\] has 1 entry"):
        NormalFormGame.from_dict({"payoffs": [[1, 2], [3]]})


def test_load_json(tmp_path) -> None:
    path = tmp_path / "pd.json"
    path.write_text(json.dumps({"payoffs": PD, "players": ["row", "col"]}))
    game = load_payoffs(path)
    np.testing.assert_array_equal(game.payoffs, PD)
    assert game.players == ["row", "col"] and game.name == "pd"
    (tmp_path / "m.json").write_text('{"payoffs": [[0, 1], [1, 0]]}')
    assert load_payoffs(tmp_path / "m.json").payoffs[1, 0, 1] == -1.0


def test_load_npy(tmp_path) -> None:
    payoffs = np.arange(2 * 3 * 2, dtype=float).reshape(2, 3, 2)
    np.save(tmp_path / "g.npy", payoffs)
    game = load_payoffs(tmp_path / "g.npy")
    np.testing.assert_array_equal(game.payoffs, payoffs)
    assert game.num_actions == (3, 2)


def test_load_csv_bimatrix_and_zero_sum(tmp_path) -> None:
    (tmp_path / "bos.csv").write_text("# battle of the sexes\n3 2, 0 0\n0 0, 2 3\n")
    game = load_payoffs(tmp_path / "bos.csv")
    np.testing.assert_array_equal(game.payoffs, matrix_game("battle_of_sexes").payoffs)
    (tmp_path / "mp.csv").write_text("1,-1\n-1,1\n\n")
    mp = load_payoffs(tmp_path / "mp.csv")
    np.testing.assert_array_equal(mp.payoffs, matrix_game("matching_pennies").payoffs)


@pytest.mark.parametrize(
    ("filename", "content", "message"),
    [
        ("a.json", "", "the file is empty"),
        ("a.json", '{"payoffs": [[[1, 2]], ', "not valid JSON"),
        ("a.json", '{"payoffs": [[[1, 2], [3, 4]], [[1, 2], [3]]]}', r"payoffs\[1\]\[1\] has 1 entry"),
        ("a.json", '{"payoffs": [[[1, NaN]], [[1, 2]]]}', r"player 0 at joint action \(0, 1\) is nan"),
        ("a.json", '[1, 2]', "must be a JSON object"),
        ("a.csv", "1 2, 3 4\n5 6\n", "line 2 has 1 cells, expected 2"),
        ("a.csv", "1 2, 3\n", "line 1, cell 2: '3' has 1 number"),
        ("a.csv", "1, x\n", "line 1, cell 2: 'x' is not a number"),
        ("a.csv", "1, nan\n", "line 1, cell 2: 'nan' is not a finite number"),
        ("a.csv", "# only a comment\n", "no payoff rows"),
        ("a.npy", "", "the file is empty"),
        ("a.npy", "not numpy", "not a valid .npy file"),
        ("a.txt", "1", "unknown payoff file type '.txt'"),
    ],
)
def test_bad_files_give_one_clear_line(tmp_path, filename: str, content: str, message: str) -> None:
    path = tmp_path / filename
    path.write_text(content)
    with pytest.raises(PayoffError, match=message) as info:
        load_payoffs(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and "\n" not in text


def test_missing_and_pickled_files(tmp_path) -> None:
    with pytest.raises(PayoffError, match="no such file"):
        load_payoffs(tmp_path / "missing.json")
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(PayoffError, match="not a numeric .npy array"):
        load_payoffs(tmp_path / "obj.npy")
    np.save(tmp_path / "nan.npy", np.array([[[np.nan]], [[0.0]]]))
    with pytest.raises(PayoffError, match=r"player 0 at joint action \(0, 0\) is nan"):
        load_payoffs(tmp_path / "nan.npy")


# --- the catalogue -----------------------------------------------------------------------------


def test_catalogue_names_and_unknown() -> None:
    assert set(MATRIX_GAMES) == set(OPENSPIEL_NAMES)
    assert len(MATRIX_GAMES) == 9
    with pytest.raises(UnknownGameError, match="unknown matrix game 'rpss'"):
        matrix_game("rpss")


def test_biased_rps_is_openspiel_matrix_brps() -> None:
    game = matrix_game("biased_rps")
    np.testing.assert_array_equal(game.payoffs[0], [[0, -25, 50], [25, 0, -5], [-50, 5, 0]])
    brps = pyspiel.load_game("matrix_brps")
    np.testing.assert_array_equal(game.payoffs[0], brps.row_utilities())
    np.testing.assert_array_equal(game.payoffs[1], brps.col_utilities())


def test_every_catalogue_game_matches_openspiel() -> None:
    for name in MATRIX_GAMES:
        ours = matrix_game(name)
        theirs = pyspiel.load_game(OPENSPIEL_NAMES[name])
        np.testing.assert_array_equal(ours.payoffs[0], theirs.row_utilities(), err_msg=name)
        np.testing.assert_array_equal(ours.payoffs[1], theirs.col_utilities(), err_msg=name)
        names = [theirs.row_action_name(i).lower() for i in range(theirs.num_rows())]
        assert ours.actions[0] == names, name


def _pure_nash(game: NormalFormGame) -> set[tuple[int, int]]:
    found = set()
    for a in range(game.num_actions[0]):
        for b in range(game.num_actions[1]):
            if game.payoffs[0, a, b] >= game.payoffs[0, :, b].max() and game.payoffs[1, a, b] >= game.payoffs[1, a, :].max():
                found.add((a, b))
    return found


def test_catalogue_equilibrium_structure() -> None:
    assert _pure_nash(matrix_game("prisoners_dilemma")) == {(1, 1)}
    assert _pure_nash(matrix_game("battle_of_sexes")) == {(0, 0), (1, 1)}
    assert _pure_nash(matrix_game("chicken")) == {(0, 1), (1, 0)}
    assert _pure_nash(matrix_game("stag_hunt")) == {(0, 0), (1, 1)}
    for name in ("rps", "biased_rps", "matching_pennies", "shapley"):
        assert _pure_nash(matrix_game(name)) == set(), name
    # Battle of the sexes' third (mixed) equilibrium: row plays B 3/5, column B 2/5; both indifferent.
    bos = matrix_game("battle_of_sexes")
    mixed = [[3 / 5, 2 / 5], [2 / 5, 3 / 5]]
    np.testing.assert_allclose(bos.deviation_payoffs(mixed, 0), [6 / 5, 6 / 5])
    np.testing.assert_allclose(bos.deviation_payoffs(mixed, 1), [6 / 5, 6 / 5])


# --- the repeated-game environment -------------------------------------------------------------


def test_env_passes_pettingzoo_api_and_seed_tests() -> None:
    for rounds in (1, 4):
        parallel_api_test(matrix_game("biased_rps").parallel_env(rounds=rounds), num_cycles=10)
        parallel_seed_test(lambda: matrix_game("chicken").parallel_env(rounds=rounds), num_cycles=10)
        api_test(matrix_game("rps").env(rounds=rounds), num_cycles=10)
        seed_test(lambda: matrix_game("rps").env(rounds=rounds), num_cycles=10)


def test_env_rewards_observations_and_termination() -> None:
    env = matrix_game("prisoners_dilemma").parallel_env(rounds=2)
    obs, infos = env.reset(seed=1)
    np.testing.assert_array_equal(obs["player_0"], np.zeros(4, dtype=np.float32))
    obs, rewards, terms, truncs, infos = env.step({"player_0": 1, "player_1": 0})
    assert rewards == {"player_0": 10.0, "player_1": 0.0}
    np.testing.assert_array_equal(obs["player_1"], [0, 1, 1, 0])  # defect one-hot, then cooperate one-hot
    assert terms == {"player_0": False, "player_1": False} and not any(truncs.values())
    obs, rewards, terms, truncs, infos = env.step({"player_0": np.int64(1), "player_1": 1})
    assert rewards == {"player_0": 1.0, "player_1": 1.0}
    assert all(terms.values()) and not any(truncs.values())  # the game is over: termination
    assert env.agents == []
    with pytest.raises(PolicyError, match="finished game"):
        env.step({})


def test_env_rejects_bad_options_and_actions() -> None:
    with pytest.raises(GameOptionError, match="rounds must be at least 1, got 0"):
        matrix_game("rps").parallel_env(rounds=0)
    with pytest.raises(GameOptionError, match="render_mode"):
        matrix_game("rps").parallel_env(render_mode="rgb")
    env = matrix_game("rps").parallel_env()
    env.reset()
    with pytest.raises(PolicyError, match="action 3 of agent 'player_1' is out of range"):
        env.step({"player_0": 0, "player_1": 3})
    with pytest.raises(PolicyError, match="no action for agent 'player_1'"):
        env.step({"player_0": 0})


def test_ansi_render() -> None:
    env = matrix_game("rps").parallel_env(rounds=3, render_mode="ansi")
    env.reset()
    env.step({"player_0": 1, "player_1": 0})
    assert env.render() == "round 1/3: player_0: paper (+1), player_1: rock (-1)"


# --- hostile payoff files ----------------------------------------------------------------------


def _npy_with_header(shape: tuple[int, ...], descr: str = "<f8", data: bytes = b"") -> bytes:
    import struct

    header = ("{'descr': '%s', 'fortran_order': False, 'shape': %r, }" % (descr, shape)).ljust(118) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin1") + data


def test_npy_header_claiming_a_huge_shape_is_refused_before_loading(tmp_path):
    path = tmp_path / "huge.npy"
    path.write_bytes(_npy_with_header((2, 100000, 100000), data=b"\x00" * 64))
    with pytest.raises(PayoffError, match=r"claims shape \(2, 100000, 100000\) \(20000000000 entries\); at most 50000000"):
        load_payoffs(path)
    small = tmp_path / "short.npy"
    small.write_bytes(_npy_with_header((2, 3, 3), data=b"\x00" * 16))
    with pytest.raises(PayoffError, match=r"144 bytes of data\) but the file holds 16 bytes"):
        load_payoffs(small)


def test_zero_dimensional_and_object_npy_are_refused(tmp_path):
    path = tmp_path / "scalar.npy"
    np.save(path, np.array(3.0))
    with pytest.raises(PayoffError, match=r"a single number \(a 0-d array\)"):
        load_payoffs(path)
    objects = tmp_path / "objects.npy"
    objects.write_bytes(_npy_with_header((2, 2, 2), descr="|O", data=b"\x80\x04N."))
    with pytest.raises(PayoffError, match="pickled objects, which are not loaded"):
        load_payoffs(objects)
    with pytest.raises(PayoffError, match="a single number"):
        NormalFormGame(np.array(1.0))


def test_csv_cell_over_the_field_limit_and_json_bounds(tmp_path):
    path = tmp_path / "wide.csv"
    path.write_text('"' + "1" * 140_000 + '"\n', encoding="utf-8")
    with pytest.raises(PayoffError, match=r"not a valid CSV file \(line 1: field larger than field limit"):
        load_payoffs(path)
    cell = tmp_path / "text.csv"
    cell.write_text("x" * 500 + ",1\n1,1\n", encoding="utf-8")
    with pytest.raises(PayoffError, match=r"'xxxx.*'\.\.\. must be one number|is not a number") as info:
        load_payoffs(cell)
    assert len(str(info.value)) < 200
    deep = tmp_path / "deep.json"
    deep.write_text('{"payoffs": ' + "[" * 100_000 + "}", encoding="utf-8")
    with pytest.raises(PayoffError, match="nested more than 64 levels deep"):
        load_payoffs(deep)
    odd = tmp_path / "line\nbreak.json"
    odd.write_text('{"payoffs": [[1, 2], [3]]}', encoding="utf-8")
    with pytest.raises(PayoffError) as info:
        load_payoffs(odd)
    assert "\n" not in str(info.value) and str(info.value).startswith("'")
