"""Exact exploitability, policy tables and files, and CFR baselines on OpenSpiel games."""

from __future__ import annotations

import json

import numpy as np
import pyspiel
import pytest
import torch
from gymnasium import spaces

from games import extensive
from games.errors import PolicyError, SolverError
from games.openspiel_env import load_game, observation_vector
from marl.play import UniformRandomPolicy

torch.set_num_threads(1)


class MaskedMLPPolicy:
    """A small seeded torch MLP over the information-state tensor with a masked softmax."""

    def __init__(self, obs_dim: int, num_actions: int, seed: int) -> None:
        generator = torch.Generator().manual_seed(seed)
        self.net = torch.nn.Sequential(
            torch.nn.Linear(obs_dim, 32), torch.nn.Tanh(), torch.nn.Linear(32, num_actions)
        )
        with torch.no_grad():
            for parameter in self.net.parameters():
                parameter.copy_(torch.randn(parameter.shape, generator=generator))
        self.calls = 0

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        self.calls += 1
        with torch.no_grad():
            logits = self.net(torch.as_tensor(obs, dtype=torch.float32))
            if legal_mask is not None:
                logits = logits.masked_fill(torch.as_tensor(legal_mask) == 0, float("-inf"))
            return torch.softmax(logits, dim=-1).numpy()


class ConstantPolicy:
    """Returns fixed rows, whatever the observation (for the validation tests)."""

    def __init__(self, row: list[float]) -> None:
        self.row = np.asarray(row, dtype=np.float64)

    def action_probabilities(self, obs: np.ndarray, legal_mask: np.ndarray | None = None) -> np.ndarray:
        return np.tile(self.row, (len(obs), 1))


def random_table(game: pyspiel.Game, seed: int) -> dict[str, np.ndarray]:
    """A Dirichlet-random distribution over the legal actions of every information state."""
    rng = np.random.default_rng(seed)
    table = {}
    for infos in extensive.enumerate_info_states(game):
        for key, _, mask in infos:
            row = np.zeros(game.num_distinct_actions())
            legal = np.flatnonzero(mask)
            row[legal] = rng.dirichlet(np.ones(len(legal)))
            table[key] = row
    return table


def test_info_states_enumerated_once_with_the_env_observation(kuhn, leduc):
    kuhn_states = extensive.enumerate_info_states(kuhn)
    # Kuhn: 3 cards x {first move, after pass-bet} for player 0, 3 cards x {pass, bet} for player 1.
    assert [len(p) for p in kuhn_states] == [6, 6]
    assert {k for k, _, _ in kuhn_states[1]} == {"0p", "0b", "1p", "1b", "2p", "2b"}
    leduc_states = extensive.enumerate_info_states(leduc)
    assert [len(p) for p in leduc_states] == [468, 468]
    for player, infos in enumerate(leduc_states):
        assert len({k for k, _, _ in infos}) == len(infos)
        assert all(obs.shape == (leduc.information_state_tensor_shape()[0],) for _, obs, _ in infos)
    state = leduc.new_initial_state().child(0).child(3)  # deal J and Q
    key = state.information_state_string(0)
    obs = {k: o for k, o, _ in leduc_states[0]}[key]
    np.testing.assert_array_equal(obs, observation_vector(state, 0))


def test_uniform_kuhn_closed_form(kuhn):
    result = extensive.exploitability_from_file(kuhn, None)
    assert result.nash_conv == pytest.approx(11 / 12, abs=1e-12)
    assert result.exploitability == pytest.approx(11 / 24, abs=1e-12)
    assert result.values == pytest.approx([1 / 8, -1 / 8], abs=1e-12)
    assert sum(result.gains) == pytest.approx(result.nash_conv, abs=1e-12)


def test_uniform_leduc_through_a_marl_policy(leduc):
    policy = UniformRandomPolicy(spaces.Discrete(leduc.num_distinct_actions()))
    result = extensive.exploitability(leduc, policy)
    assert result.nash_conv == pytest.approx(4.747222222222222, abs=1e-6)
    assert result.exploitability == pytest.approx(result.nash_conv / 2, abs=1e-12)


def test_cfr_plus_reaches_kuhn_equilibrium(kuhn):
    # OpenSpiel's CFR+ average is not monotone in the iteration count; it is below 1e-3 at 68.
    best = min(extensive.exploitability(kuhn, extensive.solve(kuhn, "cfr+", n)).exploitability for n in (68, 100))
    assert best < 1e-3
    result = extensive.exploitability(kuhn, extensive.solve(kuhn, "cfr+", 100))
    assert result.values[0] == pytest.approx(-1 / 18, abs=1e-3)
    assert result.exploitability < 2e-3


def test_mlp_policy_equals_its_tabular_copy(leduc, tmp_path):
    obs_dim = leduc.information_state_tensor_shape()[0]
    policy = MaskedMLPPolicy(obs_dim, leduc.num_distinct_actions(), seed=3)
    direct = extensive.exploitability(leduc, policy)
    assert policy.calls == 2  # one batched call per player

    table = extensive.tabularize(leduc, policy)
    path = tmp_path / "mlp.json"
    extensive.save_tabular_policy(path, leduc, table)
    loaded = extensive.load_tabular_policy(path, leduc)
    from_file = extensive.exploitability_from_file(leduc, path)
    from_table = extensive.exploitability(leduc, loaded)
    for other in (from_file, from_table):
        assert abs(other.nash_conv - direct.nash_conv) <= 1e-12
        assert np.allclose(other.values, direct.values, atol=1e-12, rtol=0)
    # A random network is far from equilibrium, so the comparison is not vacuous.
    assert direct.nash_conv > 0.5

    # The same table through OpenSpiel's own Python policy and its exploitability.
    openspiel_policy = extensive.to_openspiel_policy(leduc, loaded)
    from open_spiel.python.policy import python_policy_to_pyspiel_policy

    reference = pyspiel.exploitability(leduc, python_policy_to_pyspiel_policy(openspiel_policy))
    assert reference == pytest.approx(direct.exploitability, abs=1e-10)
    back = extensive.from_openspiel_policy(openspiel_policy)
    assert all(np.allclose(back[k], loaded[k], atol=1e-15) for k in loaded)
    assert abs(extensive.exploitability(leduc, openspiel_policy).nash_conv - direct.nash_conv) <= 1e-12

    by_index = extensive.exploitability(leduc, {0: policy, 1: policy})
    by_agent = extensive.exploitability(leduc, {"player_0": policy, "player_1": policy})
    # pyspiel's best response sums in hash-map order, so repeated runs agree to rounding only.
    assert by_index.nash_conv == pytest.approx(direct.nash_conv, abs=1e-12)
    assert by_agent.nash_conv == pytest.approx(direct.nash_conv, abs=1e-12)


def test_agrees_with_pyspiel_on_random_tables(kuhn, leduc):
    for game, seed in ((kuhn, 0), (leduc, 1)):
        table = random_table(game, seed)
        ours = extensive.exploitability(game, table)
        entries = {k: [(a, float(p)) for a, p in enumerate(row) if p > 0] for k, row in table.items()}
        reference_expl = pyspiel.exploitability(game, pyspiel.TabularPolicy(entries))
        reference_nash_conv = pyspiel.nash_conv(game, pyspiel.TabularPolicy(entries))
        assert ours.exploitability == pytest.approx(reference_expl, abs=1e-10)
        assert ours.nash_conv == pytest.approx(reference_nash_conv, abs=1e-10)
        assert ours.values[0] + ours.values[1] == pytest.approx(0.0, abs=1e-12)


def test_three_player_kuhn(tmp_path):
    game = load_game("kuhn_poker", {"players": 3})
    result = extensive.exploitability_from_file(game, None)
    uniform = pyspiel.TabularPolicy(
        {k: [(a, 0.5) for a in (0, 1)] for infos in extensive.enumerate_info_states(game) for k, _, _ in infos}
    )
    assert len(result.values) == 3
    assert result.nash_conv == pytest.approx(pyspiel.nash_conv(game, uniform), abs=1e-10)
    assert result.nash_conv == pytest.approx(2.0625, abs=1e-10)
    assert result.exploitability == pytest.approx(result.nash_conv / 3, abs=1e-12)

    # A file for 2-player Kuhn names its parameters when loaded on the 3-player game.
    two = load_game("kuhn_poker")
    path = tmp_path / "kuhn2.json"
    extensive.save_tabular_policy(path, two, extensive.uniform_table(two))
    with pytest.raises(PolicyError, match=r"is for game kuhn_poker\(players=2\), not kuhn_poker\(players=3\)"):
        extensive.load_tabular_policy(path, game)


def test_policy_file_for_another_game(kuhn, leduc, tmp_path):
    path = tmp_path / "kuhn.json"
    extensive.save_tabular_policy(path, kuhn, extensive.uniform_table(kuhn))
    document = json.loads(path.read_text())
    assert document["format"] == "marl.tabular_policy/1"
    assert document["game"] == "kuhn_poker" and document["game_params"] == {"players": 2}
    assert document["num_actions"] == 2 and len(document["policy"]) == 12
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]
    with pytest.raises(PolicyError, match="is for game kuhn_poker"):
        extensive.load_tabular_policy(path, leduc)
    with pytest.raises(PolicyError, match="is for game kuhn_poker"):
        extensive.exploitability_from_file(leduc, path)


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda text, doc: text[: len(text) // 2], "not valid JSON"),
        (lambda text, doc: "\x00\xff garbage", "not valid JSON"),
        (lambda text, doc: json.dumps({**doc, "format": "other/9"}), "is not a marl.tabular_policy/1"),
        (lambda text, doc: json.dumps({**doc, "policy": dict(list(doc["policy"].items())[1:])}), "lacks 1 of the 12"),
        (lambda text, doc: json.dumps({**doc, "policy": {**doc["policy"], "0": [0.7, 0.7]}}), "do not sum to 1"),
        (lambda text, doc: json.dumps({**doc, "policy": {**doc["policy"], "0": [1.5, -0.5]}}), "negative"),
        (lambda text, doc: json.dumps({**doc, "policy": {**doc["policy"], "0": [1.0]}}), "must have 2 entries"),
        (lambda text, doc: json.dumps({**doc, "policy": {**doc["policy"], "zz": [0.5, 0.5]}}), "not information states"),
    ],
)
def test_corrupt_policy_files(kuhn, tmp_path, mutate, message):
    path = tmp_path / "kuhn.json"
    extensive.save_tabular_policy(path, kuhn, extensive.uniform_table(kuhn))
    text = path.read_text()
    path.write_text(mutate(text, json.loads(text)), encoding="utf-8")
    with pytest.raises(PolicyError, match=message):
        extensive.load_tabular_policy(path, kuhn)


def test_missing_file_and_invalid_table_are_never_written(kuhn, tmp_path):
    with pytest.raises(PolicyError, match="no such file"):
        extensive.exploitability_from_file(kuhn, tmp_path / "absent.json")
    bad = extensive.uniform_table(kuhn)
    bad["0"] = np.array([1.0, 1.0])
    with pytest.raises(PolicyError):
        extensive.save_tabular_policy(tmp_path / "bad.json", kuhn, bad)
    assert list(tmp_path.iterdir()) == []


def test_policies_that_do_not_fit_the_game(kuhn, leduc):
    with pytest.raises(PolicyError, match="illegal actions"):
        extensive.exploitability(leduc, ConstantPolicy([1.0, 0.0, 0.0]))  # fold is illegal at the root
    with pytest.raises(PolicyError, match="shape"):
        extensive.exploitability(kuhn, ConstantPolicy([0.2, 0.3, 0.5]))
    with pytest.raises(PolicyError, match="no policy for players"):
        extensive.exploitability(kuhn, {"player_0": ConstantPolicy([0.5, 0.5])})
    with pytest.raises(PolicyError, match="cannot act"):
        extensive.exploitability(kuhn, MaskedMLPPolicy(obs_dim=5, num_actions=2, seed=0))
    # float32 softmax noise within 1e-6 is renormalised away.
    noisy = extensive.exploitability(kuhn, ConstantPolicy([0.5 + 4e-7, 0.5]))
    assert noisy.nash_conv == pytest.approx(11 / 12, abs=1e-5)


def test_solvers_and_files(kuhn, tmp_path):
    with pytest.raises(SolverError, match="unknown solver method 'dqn'"):
        extensive.solve(kuhn, "dqn", 10)
    with pytest.raises(SolverError, match="simultaneous"):
        extensive.exploitability(pyspiel.load_game("matrix_rps"), extensive.uniform_table(kuhn))
    cfr = extensive.exploitability(kuhn, extensive.solve(kuhn, "cfr", 200)).exploitability
    assert cfr < 5e-3
    first = extensive.solve(kuhn, "mccfr", 300, seed=5)
    again = extensive.solve(kuhn, "mccfr", 300, seed=5)
    other = extensive.solve(kuhn, "mccfr", 300, seed=6)
    assert all(np.array_equal(first[k], again[k]) for k in first)
    assert any(not np.array_equal(first[k], other[k]) for k in first)
    assert extensive.exploitability(kuhn, first).exploitability < extensive.exploitability_from_file(kuhn, None).exploitability

    out = tmp_path / "cfr_plus.json"
    summary = extensive.solve_to_file(kuhn, "cfr+", 68, out, seed=0)
    assert summary["method"] == "cfr+" and summary["iterations"] == 68 and summary["out"] == str(out)
    assert summary["exploitability"] < 1e-3
    assert summary["nash_conv"] == pytest.approx(2 * summary["exploitability"], abs=1e-15)
    assert extensive.exploitability_from_file(kuhn, out).exploitability == pytest.approx(summary["exploitability"], abs=1e-12)


def test_policy_file_with_default_parameters_left_out(kuhn, tmp_path):
    """A file naming kuhn_poker with {} is the same game as kuhn_poker(players=2); other parameters are not."""
    path = tmp_path / "kuhn.json"
    extensive.save_tabular_policy(path, kuhn, extensive.uniform_table(kuhn))
    document = json.loads(path.read_text())
    path.write_text(json.dumps({**document, "game_params": {}}), encoding="utf-8")
    table = extensive.load_tabular_policy(path, kuhn)
    assert len(table) == 12
    assert extensive.exploitability_from_file(kuhn, path).nash_conv == pytest.approx(11 / 12, abs=1e-12)
    path.write_text(json.dumps({**document, "game_params": {"players": 3}}), encoding="utf-8")
    with pytest.raises(PolicyError, match=r"is for game kuhn_poker\(players=3\), not kuhn_poker\(players=2\)"):
        extensive.load_tabular_policy(path, kuhn)
    path.write_text(json.dumps({**document, "game_params": {"players": "abc"}}), encoding="utf-8")
    with pytest.raises(PolicyError, match="cannot be loaded"):
        extensive.load_tabular_policy(path, kuhn)
    path.write_text(json.dumps({**document, "game": "leduc_poker", "game_params": {}}), encoding="utf-8")
    with pytest.raises(PolicyError, match=r"is for game leduc_poker\(\), not kuhn_poker"):
        extensive.load_tabular_policy(path, kuhn)


@pytest.mark.parametrize("iterations", [1, 2, 9, 10])
def test_mccfr_on_kuhn_at_few_iterations(kuhn, iterations):
    """MCCFR's average policy is read state by state, so it works before every state has been sampled."""
    table = extensive.solve(kuhn, "mccfr", iterations, seed=3)
    assert len(table) == 12
    for probs in table.values():
        assert probs.sum() == pytest.approx(1.0, abs=1e-12)
    again = extensive.solve(kuhn, "mccfr", iterations, seed=3)
    assert all(np.array_equal(table[k], again[k]) for k in table)
    assert extensive.exploitability(kuhn, table).nash_conv >= 0.0


def test_mccfr_on_leduc(leduc, tmp_path):
    """`marl eval solve --game openspiel/leduc_poker --method mccfr` works: 936 states, a valid file."""
    out = tmp_path / "leduc.json"
    summary = extensive.solve_to_file(leduc, "mccfr", 3, out, seed=0)
    table = extensive.load_tabular_policy(out, leduc)
    assert len(table) == 936
    assert extensive.exploitability_from_file(leduc, out).nash_conv == pytest.approx(summary["nash_conv"], abs=1e-12)
    uniform = extensive.uniform_table(leduc)
    moved = [k for k in table if not np.allclose(table[k], uniform[k])]
    assert 0 < len(moved) < 936  # sampled states carry the average, the rest are uniform
    assert all(np.array_equal(table[k], v) for k, v in extensive.solve(leduc, "mccfr", 3, seed=0).items())


class DecisionCountPolicy:
    """A policy with memory: its state counts the player's own earlier decisions; first decision action 0, later 1."""

    def __init__(self, consistent: bool = True) -> None:
        self.consistent = consistent
        self.calls = 0

    def action_probabilities_recurrent(self, obs, legal_mask, states):
        self.calls += 1
        count = [0 if s is None else s for s in states]
        probs = np.zeros(np.shape(legal_mask), dtype=np.float64)
        for row, c in enumerate(count):
            if self.consistent:
                probs[row, int(c > 0)] = 1.0
            else:  # it also reads how often it was called: two histories of one key disagree
                probs[row] = [1.0 / (self.calls + 1), 1.0 - 1.0 / (self.calls + 1)]
        return probs, [c + 1 for c in count]


def test_a_policy_with_memory_is_tabulated_along_each_history(kuhn):
    table = extensive.tabularize(kuhn, DecisionCountPolicy())
    # Kuhn keys: the card, then the betting so far. Player 0 moves first ("0", "1", "2") and again after
    # pass-bet ("0pb"); player 1 moves once. Action 0 at every first decision, action 1 at the second.
    assert len(table) == 12
    for key, row in table.items():
        second = key[1:] == "pb"  # player 0's second decision
        np.testing.assert_array_equal(row, [0.0, 1.0] if second else [1.0, 0.0])
    assert sum(key[1:] == "pb" for key in table) == 3
    with pytest.raises(PolicyError, match="different probabilities"):
        extensive.tabularize(kuhn, DecisionCountPolicy(consistent=False))
