"""`marl eval`: JSON shapes, values, and one-line errors (exit 2, no traceback) for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from games.nash import gambit_available

needs_gambit = pytest.mark.skipif(not gambit_available(), reason="pygambit (the gambit extra) is not installed")

if TYPE_CHECKING:
    from tests.cli.conftest import CLI


def write(tmp_path: Path, name: str, content: str | dict) -> str:
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content), encoding="utf-8")
    return str(path)


# --- nash -----------------------------------------------------------------------------------------


@needs_gambit
def test_nash_json_shape_battle_of_sexes(cli: CLI) -> None:
    document = cli.json("eval", "nash", "--game", "matrix/battle_of_sexes", "--all")
    assert set(document) == {"method", "complete", "equilibria", "note", "pareto"}
    assert document["method"] == "enumerate" and document["complete"] is True
    # The mixed equilibrium (6/5, 6/5) is Pareto dominated; the two pure ones are efficient.
    efficient = {tuple(map(tuple, e["strategies"])): v["efficient_among_mixed"]
                 for e, v in zip(document["equilibria"], document["pareto"]["equilibria"])}
    assert efficient == {((1.0, 0.0), (1.0, 0.0)): True, ((0.6, 0.4), (0.4, 0.6)): False, ((0.0, 1.0), (0.0, 1.0)): True}
    strategies = sorted(tuple(map(tuple, e["strategies"])) for e in document["equilibria"])
    assert strategies == [((0.0, 1.0), (0.0, 1.0)), ((0.6, 0.4), (0.4, 0.6)), ((1.0, 0.0), (1.0, 0.0))]
    assert all(len(e["payoffs"]) == 2 for e in document["equilibria"])


def test_nash_lp_on_rps_and_text_table(cli: CLI) -> None:
    document = cli.json("eval", "nash", "--game", "matrix/biased_rps", "--method", "lp")
    np.testing.assert_allclose(document["equilibria"][0]["strategies"][0], [1 / 16, 5 / 8, 5 / 16], atol=1e-9)
    assert document["equilibria"][0]["payoffs"][0] == pytest.approx(0.0, abs=1e-9)
    code, out, _ = cli("eval", "nash", "--game", "matrix/prisoners_dilemma", "--method", "pure")
    assert code == 0
    assert "player" in out and "strategy" in out and "defect 1" in out and "cooperate" not in out.split("\n", 3)[-1]


@needs_gambit
def test_nash_from_payoff_files_and_iterative_methods(cli: CLI, tmp_path: Path) -> None:
    matrix = write(tmp_path, "mp.json", {"payoffs": [[1, -1], [-1, 1]]})
    document = cli.json("eval", "nash", "--payoffs", matrix)
    assert document["method"] == "lp"
    np.testing.assert_allclose(document["equilibria"][0]["strategies"], [[0.5, 0.5], [0.5, 0.5]], atol=1e-9)
    csv = write(tmp_path, "bos.csv", "3 2, 0 0\n0 0, 2 3\n")
    document = cli.json("eval", "nash", "--payoffs", csv, "--method", "fictitious-play", "--iterations", "500")
    assert document["method"] == "fictitious-play" and document["complete"] is False
    npy = tmp_path / "three.npy"
    np.save(npy, np.random.default_rng(0).integers(-2, 3, size=(3, 2, 2, 2)).astype(float))
    document = cli.json("eval", "nash", "--payoffs", str(npy), "--method", "gnm")
    assert document["equilibria"] and len(document["equilibria"][0]["strategies"]) == 3


def test_nash_on_an_openspiel_matrix_game(cli: CLI) -> None:
    document = cli.json("eval", "nash", "--game", "openspiel/matrix_rps")
    np.testing.assert_allclose(document["equilibria"][0]["strategies"], [[1 / 3] * 3] * 2, atol=1e-9)


def test_the_cli_offers_exactly_the_solver_methods(cli: CLI) -> None:
    from games.nash import METHODS
    from marl.cli import build_parser

    for method in METHODS:
        assert build_parser().parse_args(["eval", "nash", "--game", "matrix/rps", "--method", method]).method == method
    code, _, err = cli("eval", "nash", "--game", "matrix/rps", "--method", "simplex")
    assert code == 2 and "invalid choice: 'simplex'" in err


# --- exploitability -------------------------------------------------------------------------------------


def test_exploitability_of_rps_profiles(cli: CLI, tmp_path: Path) -> None:
    document = cli.json("eval", "exploitability", "--game", "matrix/rps", "--policy", "uniform")
    assert {"nash_conv", "exploitability", "values", "best_response_values"} <= set(document)
    assert document["nash_conv"] == pytest.approx(0.0, abs=1e-12)
    # Always rock against uniform: both values 0, but paper answers rock (+1) and rock cannot gain.
    rock = write(tmp_path, "rock.json", {"profile": [[1, 0, 0], [1 / 3, 1 / 3, 1 / 3]]})
    document = cli.json("eval", "exploitability", "--game", "matrix/rps", "--policy", rock)
    assert document["values"] == pytest.approx([0.0, 0.0])
    assert document["best_response_values"] == pytest.approx([0.0, 1.0])
    assert document["nash_conv"] == pytest.approx(1.0) and document["exploitability"] == pytest.approx(0.5)


def test_exploitability_of_a_profile_file(cli: CLI, tmp_path: Path) -> None:
    policy = write(tmp_path, "policy.json", {"profile": [[0.5, 0.5], [0.5, 0.5]]})
    document = cli.json("eval", "exploitability", "--game", "matrix/battle_of_sexes", "--policy", policy)
    assert document["nash_conv"] == pytest.approx(0.5) and document["exploitability"] == pytest.approx(0.25)
    assert document["best_response_values"] == pytest.approx([1.5, 1.5])


def test_exploitability_of_kuhn_poker_uniform(cli: CLI) -> None:
    document = cli.json("eval", "exploitability", "--game", "openspiel/kuhn_poker", "--policy", "uniform")
    assert document["nash_conv"] == pytest.approx(11 / 12)
    assert document["exploitability"] == pytest.approx(11 / 24)


def test_solve_then_exploitability_of_the_written_policy(cli: CLI, tmp_path: Path) -> None:
    out = tmp_path / "kuhn.json"
    summary = cli.json(
        "eval", "solve", "--game", "openspiel/kuhn_poker", "--method", "cfr+", "--iterations", "50",
        "--out", str(out),
    )
    assert out.exists() and summary["exploitability"] < 0.05
    document = cli.json("eval", "exploitability", "--game", "openspiel/kuhn_poker", "--policy", str(out))
    assert document["exploitability"] == pytest.approx(summary["exploitability"], abs=1e-9)


# --- alpha-rank, correlated, elo, markov ------------------------------------------------------------------


def test_alpharank_json(cli: CLI) -> None:
    document = cli.json("eval", "alpharank", "--game", "matrix/prisoners_dilemma", "--alpha", "100")
    assert {"pi", "profiles", "alpha", "population_size", "classes"} <= set(document)
    assert document["profiles"][int(np.argmax(document["pi"]))] == ["defect", "defect"]
    assert document["pi"][3] == 1.0 and document["population_size"] == 50 and document["alpha"] == 100.0
    document = cli.json("eval", "alpharank", "--game", "matrix/battle_of_sexes", "--alpha", "10")
    assert len(document["classes"]) == 2
    np.testing.assert_allclose(document["pi"], [0.5, 0, 0, 0.5], atol=1e-12)


def test_alpharank_single_population(cli: CLI, tmp_path: Path) -> None:
    document = cli.json("eval", "alpharank", "--game", "matrix/rps", "--symmetric", "--local")
    assert document["single_population"] is True and document["local"] is True
    assert document["profiles"] == [["rock"], ["paper"], ["scissors"]]
    # One matrix in a file: one population; M[i][j] = payoff of i against j (here: a beats b, b beats c, c beats a).
    matrix = write(tmp_path, "cycle.json", {"payoffs": [[0, 1, -1], [-1, 0, 1], [1, -1, 0]]})
    document = cli.json("eval", "alpharank", "--payoffs", matrix, "--alpha", "5", "--population-size", "20")
    assert document["single_population"] is True and len(document["pi"]) == 3
    np.testing.assert_allclose(document["pi"], [1 / 3] * 3, atol=1e-12)
    code, out, _ = cli("eval", "alpharank", "--game", "matrix/battle_of_sexes")
    assert code == 0 and "attractor class" in out


def test_correlated_chicken(cli: CLI) -> None:
    document = cli.json("eval", "correlated", "--game", "matrix/chicken")
    assert document["welfare"] == pytest.approx(16 / 3) and document["coarse"] is False
    np.testing.assert_allclose(document["joint"], [[0, 1 / 3], [1 / 3, 1 / 3]], atol=1e-9)
    document = cli.json("eval", "correlated", "--game", "matrix/chicken", "--coarse")
    assert document["coarse"] is True and document["welfare"] >= 16 / 3 - 1e-9


def test_elo_json(cli: CLI, tmp_path: Path) -> None:
    results = write(tmp_path, "r.json", {"wins": [[0, 30], [10, 0]], "names": ["strong", "weak"]})
    document = cli.json("eval", "elo", "--results", results, "--prior-sd", "1e7")
    assert document["names"] == ["strong", "weak"] and len(document["stddev"]) == 2
    assert document["ratings"][0] - document["ratings"][1] == pytest.approx(400 * np.log10(3), abs=1e-5)
    code, out, _ = cli("eval", "elo", "--results", results)
    assert code == 0 and out.index("strong") < out.index("weak")


def test_markov_from_file_and_id(cli: CLI, tmp_path: Path) -> None:
    # One matrix stage [[3, -1], [-1, 1]] then the end: the value is (3*1 - 1) / (3 + 1 + 1 + 1) = 1/3.
    game = {
        "gamma": 0.9,
        "states": [
            {
                "name": "play",
                "rewards": [[[3, -1], [-1, 1]], [[-3, 1], [1, -1]]],
                "transitions": [[[0, 1], [0, 1]], [[0, 1], [0, 1]]],
            },
            {"name": "end", "terminal": True},
        ],
    }
    document = cli.json("eval", "markov", "--file", write(tmp_path, "stage.json", game))
    assert document["value"] == pytest.approx(1 / 3)
    code, out, _ = cli("eval", "markov", "--game", "markov/soccer", "--epsilon", "1e-4")
    assert code == 0 and "value" in out


# --- bad input: one line on stderr, exit 2, no traceback --------------------------------------------------


def _bad_cases(tmp_path: Path) -> list[list[str]]:
    npy_one_player = tmp_path / "one.npy"
    np.save(npy_one_player, np.ones((1, 3)))
    ragged = write(tmp_path, "ragged.json", {"payoffs": [[[1, 2], [3]], [[1, 2], [3, 4]]]})
    nan = write(tmp_path, "nan.json", '{"payoffs": [[1, NaN], [0, 1]]}')
    inf = write(tmp_path, "inf.json", '{"payoffs": [[1, Infinity], [0, 1]]}')
    empty = write(tmp_path, "empty.json", {"payoffs": []})
    blank = write(tmp_path, "blank.json", "")
    invalid = write(tmp_path, "invalid.json", "{not json")
    three_players = write(tmp_path, "p3.json", {"profile": [[0.5, 0.5], [0.5, 0.5], [0.5, 0.5]]})
    wrong_actions = write(tmp_path, "p2.json", {"profile": [[1 / 3] * 3, [0.5, 0.5]]})
    bad_sum = write(tmp_path, "sum.json", {"profile": [[0.5, 0.2], [0.5, 0.5]]})
    no_profile = write(tmp_path, "noprofile.json", {"strategies": []})
    bad_results = write(tmp_path, "results.json", {"wins": [[0, 1], [1]]})
    negative_results = write(tmp_path, "neg.json", {"wins": [[0, -1], [1, 0]]})
    missing = str(tmp_path / "missing.json")
    return [
        ["eval", "nash", "--payoffs", ragged],
        ["eval", "nash", "--payoffs", nan],
        ["eval", "nash", "--payoffs", inf],
        ["eval", "nash", "--payoffs", empty],
        ["eval", "nash", "--payoffs", blank],
        ["eval", "nash", "--payoffs", str(npy_one_player)],
        ["eval", "nash", "--payoffs", invalid],
        ["eval", "nash", "--payoffs", missing],
        ["eval", "nash", "--game", "matrix/chicken", "--method", "lp"],
        ["eval", "nash", "--game", "matrix/chicken", "--method", "simplex"],
        ["eval", "nash", "--game", "matrix/nope"],
        ["eval", "nash", "--game", "openspiel/kuhn_poker"],
        ["eval", "nash", "--game", "matrix/rps", "--payoffs", ragged],
        ["eval", "nash"],
        ["eval", "nash", "--game", "matrix/rps", "--iterations", "0"],
        ["eval", "exploitability", "--game", "matrix/battle_of_sexes", "--policy", three_players],
        ["eval", "exploitability", "--game", "matrix/battle_of_sexes", "--policy", wrong_actions],
        ["eval", "exploitability", "--game", "matrix/battle_of_sexes", "--policy", bad_sum],
        ["eval", "exploitability", "--game", "matrix/battle_of_sexes", "--policy", no_profile],
        ["eval", "exploitability", "--game", "matrix/battle_of_sexes", "--policy", invalid],
        ["eval", "exploitability", "--game", "matrix/battle_of_sexes", "--policy", missing],
        ["eval", "exploitability", "--game", "markov/soccer", "--policy", three_players],  # not [S, A] per player
        ["eval", "exploitability", "--game", "mpe/simple_spread", "--policy", "uniform"],
        ["eval", "alpharank", "--game", "matrix/battle_of_sexes", "--symmetric"],
        ["eval", "alpharank", "--game", "matrix/rps", "--alpha", "-1"],
        ["eval", "alpharank", "--game", "matrix/rps", "--population-size", "1"],
        ["eval", "alpharank", "--payoffs", nan],
        ["eval", "correlated", "--payoffs", ragged],
        ["eval", "elo", "--results", bad_results],
        ["eval", "elo", "--results", negative_results],
        ["eval", "elo", "--results", invalid],
        ["eval", "elo", "--results", missing],
        ["eval", "solve", "--game", "matrix/rps", "--out", str(tmp_path / "x.json")],
        ["eval", "markov", "--game", "matrix/rps"],
        ["eval", "markov", "--file", missing],
    ]


def test_bad_input_is_one_line_and_exit_2(cli: CLI, tmp_path: Path) -> None:
    for argv in _bad_cases(tmp_path):
        code, out, err = cli(*argv)
        assert code == 2, (argv, out, err)
        assert "Traceback" not in err and "Traceback" not in out, argv
        lines = err.strip().splitlines()
        assert len(lines) == 1, (argv, err)
        assert "error" in lines[0], (argv, err)


def test_error_messages_say_what_is_wrong(cli: CLI, tmp_path: Path) -> None:
    cases = _bad_cases(tmp_path)
    messages = {}
    for argv in cases:
        _, _, err = cli(*argv)
        messages[" ".join(argv[1:3]) + " " + Path(argv[-1]).name] = err
    assert "general-sum" in messages["nash --game lp"]
    policy = cli("eval", "exploitability", "--game", "matrix/battle_of_sexes", "--policy", cases[15][-1])[2]
    assert "3 strategies, expected 2" in policy
    actions = cli("eval", "exploitability", "--game", "matrix/battle_of_sexes", "--policy", cases[16][-1])[2]
    assert "player 0" in actions
    unknown = cli("eval", "nash", "--game", "matrix/rsp")[2]
    assert "did you mean" in unknown and "matrix/rps" in unknown


def test_help_is_light() -> None:
    code = (
        "import sys\n"
        "from marl.cli import build_parser\n"
        "build_parser().parse_args(['eval', 'nash', '--game', 'matrix/rps'])\n"
        "heavy = [m for m in ('numpy', 'scipy', 'pygambit', 'pyspiel') if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert completed.stdout.strip() == ""


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--prior-sd", "1e-300"], "expected a prior sd in [0.001, 1e9]"),
        (["--offset", "nan"], "expected a finite number"),
        (["--offset", "1e400"], "expected a finite number"),
    ],
)
def test_elo_extremes_are_refused(cli: CLI, tmp_path: Path, extra: list[str], needle: str) -> None:
    results = write(tmp_path, "results.json", {"wins": [[0, 3], [1, 0]]})
    code, _, err = cli("eval", "elo", "--results", results, *extra)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err


def test_elo_offset_moves_the_mean(cli: CLI, tmp_path: Path) -> None:
    results = write(tmp_path, "results.json", {"wins": [[0, 3], [1, 0]]})
    document = cli.json("eval", "elo", "--results", results, "--offset", "1500")
    assert sum(document["ratings"]) / 2 == pytest.approx(1500.0, abs=1e-9)


def test_solve_mccfr_on_leduc_and_short_kuhn(cli: CLI, tmp_path: Path) -> None:
    """MCCFR writes a usable policy file on Leduc and on Kuhn below 10 iterations."""
    out = tmp_path / "leduc.json"
    code, text, err = cli("eval", "solve", "--game", "openspiel/leduc_poker", "--method", "mccfr", "--iterations", "2", "--out", str(out))
    assert code == 0, err
    assert len(json.loads(out.read_text())["policy"]) == 936
    assert "seconds: " in text and "e-" not in text.split("seconds: ")[1].split("\n")[0][8:]
    kuhn = tmp_path / "kuhn.json"
    document = cli.json("eval", "solve", "--game", "openspiel/kuhn_poker", "--method", "mccfr", "--iterations", "3", "--out", str(kuhn))
    checked = cli.json("eval", "exploitability", "--game", "openspiel/kuhn_poker", "--policy", str(kuhn))
    assert checked["nash_conv"] == pytest.approx(document["nash_conv"], abs=1e-12)


def test_hand_written_policy_with_default_parameters(cli: CLI, tmp_path: Path) -> None:
    """"game_params": {} names kuhn_poker(players=2): the uniform table's NashConv is 11/12."""
    kuhn = tmp_path / "kuhn.json"
    cli.json("eval", "solve", "--game", "openspiel/kuhn_poker", "--method", "cfr", "--iterations", "1", "--out", str(kuhn))
    document = json.loads(kuhn.read_text())
    document["game_params"] = {}
    document["policy"] = {k: [0.5, 0.5] for k in document["policy"]}
    kuhn.write_text(json.dumps(document))
    result = cli.json("eval", "exploitability", "--game", "openspiel/kuhn_poker", "--policy", str(kuhn))
    assert result["nash_conv"] == pytest.approx(11 / 12, abs=1e-12)
    code, _, err = cli("eval", "exploitability", "--game", "openspiel/kuhn_poker?players=3", "--policy", str(kuhn))
    assert code == 2 and "is for game kuhn_poker(players=2), not kuhn_poker(players=3)" in err


@pytest.mark.parametrize(
    ("out", "needle"),
    [
        (".", "names a directory, not a file"),
        ("", "the output path is empty"),
        ("DIR", "is a directory, not a file"),
        ("FILE/x.json", "is a file, so"),
        ("n" * 300 + ".json", "longer than 255 bytes"),
    ],
)
def test_solve_out_is_checked_before_solving(cli: CLI, tmp_path: Path, out: str, needle: str) -> None:
    (tmp_path / "FILE").write_text("x")
    (tmp_path / "DIR").mkdir()
    target = out if out in (".", "") else str(tmp_path / out)
    code, _, err = cli("eval", "solve", "--game", "openspiel/kuhn_poker", "--iterations", "100000000", "--out", target)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--seed", "-1"], "expected a seed in [0, 2147483647], got -1"),
        (["--seed", "2147483648"], "expected a seed in [0, 2147483647]"),
        (["--iterations", "1e20"], "expected a number of iterations, got '1e20'"),
        (["--iterations", "100000000000"], "expected a number of iterations in [1, 100000000]"),
    ],
)
def test_solve_numbers_are_range_checked(cli: CLI, tmp_path: Path, extra: list[str], needle: str) -> None:
    code, _, err = cli("eval", "solve", "--game", "openspiel/kuhn_poker", "--out", str(tmp_path / "p.json"), *extra)
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err, err


def test_solve_by_the_sequence_form_lp_writes_an_exact_policy(cli: CLI, tmp_path: Path) -> None:
    out = tmp_path / "kuhn_lp.json"
    document = cli.json("eval", "solve", "--game", "openspiel/kuhn_poker", "--method", "sequence-form-lp", "--out", str(out))
    assert abs(document["game_value"] + 1 / 18) < 1e-9 and document["exploitability"] < 1e-9
    assert cli.json("eval", "exploitability", "--game", "openspiel/kuhn_poker", "--policy", str(out))["nash_conv"] < 1e-9
    code, _, stderr = cli("eval", "solve", "--game", "openspiel/kuhn_poker?players=3", "--method", "sequence-form-lp",
                          "--out", str(tmp_path / "three.json"))
    assert code == 2 and "two-player" in stderr and not (tmp_path / "three.json").exists()
