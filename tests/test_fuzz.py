"""Fuzzing the `marl` command line with hostile input: every failure is exit 2 and one line on stderr.

Each generator below turns a `random.Random` and a scratch directory into one command line
(with the files it names written there): malformed payoff, policy, results, Markov-game and
config files, hostile game options, out-of-range numbers and unusable output paths, for
`marl games`, `marl eval`, `marl train` and `marl league`. `run_case` runs it in this process and
classifies the outcome; the tests draw a few cases per generator (hypothesis, bounded in
examples and time) and `bench/fuzz.py` runs thousands, each in its own subprocess with a time limit.
"""

from __future__ import annotations

import contextlib
import io
import json
import random
import struct
import sys
import tempfile
import traceback
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

# --- hostile pieces ---------------------------------------------------------------------------------------

_BAD_NUMBERS = ["0", "-1", "1e20", "abc", "", "2.5", "nan", "inf", "-0", "9" * 30, "1" * 5000, "true", "0x10", "1_0"]
_BAD_FLOATS = ["nan", "inf", "-inf", "1e-300", "0", "-1", "1e400", "abc", "", "1e20"]


def _deep_json(rng: random.Random) -> str:
    depth = rng.choice([70, 1000, 100_000])
    return "[" * depth + "]" * depth if rng.random() < 0.5 else "[" * depth


def _hostile_json(rng: random.Random) -> str:
    """A JSON text past a reader's bounds or not JSON at all."""
    choice = rng.randrange(9)
    if choice == 0:
        return _deep_json(rng)
    if choice == 1:
        return '{"payoffs": [[' + "1" * rng.choice([401, 4301, 10_000]) + "]]}"
    if choice == 2:
        return '{"payoffs": [[1' + "0" * 400 + '.5, 1], [1, 1]], "name": "x"}'
    if choice == 3:
        return '{"payoffs": [[1, 2], [3, 4]], "name": "\\ud800", "players": ["\\udfff", "b"]}'
    if choice == 4:
        return json.dumps({"payoffs": [[1, 2], [3]]})
    if choice == 5:
        return "{" * rng.randrange(1, 5) + '"payoffs": '
    if choice == 6:
        return json.dumps({"payoffs": [[float("nan"), 1], [1, 1]]}).replace("NaN", rng.choice(["NaN", "Infinity", "1e999"]))
    if choice == 7:
        return json.dumps(rng.choice([[], {}, None, 1, "x", {"payoffs": "x"}, {"payoffs": [[True, False], [1, 1]]}]))
    return "".join(rng.choice('{}[]",:0123456789.eE-+ \\ud800ab') for _ in range(rng.randrange(1, 200)))


def _npy_bytes(rng: random.Random) -> bytes:
    """A .npy file that is 0-d, claims a huge shape, holds objects, or is cut short."""
    choice = rng.randrange(5)
    if choice == 0:
        buffer = io.BytesIO()
        np.save(buffer, np.array(rng.random()))
        return buffer.getvalue()
    if choice in (1, 2):
        shape = rng.choice([(2, 100_000, 100_000), (2, 2**40, 2), (3, 10**6, 10**6, 10**6)])
        header = "{'descr': '<f8', 'fortran_order': False, 'shape': %r, }" % (shape,)
        header = header.ljust(118) + "\n"
        return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin1") + b"\x00" * 64
    if choice == 3:
        header = "{'descr': '|O', 'fortran_order': False, 'shape': (2, 2, 2), }".ljust(118) + "\n"
        return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode("latin1") + b"\x80\x04N."
    buffer = io.BytesIO()
    np.save(buffer, np.ones((2, 3, 3)))
    data = buffer.getvalue()
    return data[: rng.randrange(len(data) - 1)]


def _hostile_csv(rng: random.Random) -> str:
    choice = rng.randrange(4)
    if choice == 0:
        return '"' + "1" * rng.choice([140_000, 200_000]) + '"\n'
    if choice == 1:
        return "1 2,3 4\n5,6\n"
    if choice == 2:
        return "a,b\nc,d\n"
    return '"1,2\n3,4'


def _payoff_file(rng: random.Random, tmp: Path) -> Path:
    kind = rng.choice(["json", "npy", "csv"])
    path = tmp / f"payoffs.{kind}"
    if kind == "json":
        path.write_text(_hostile_json(rng), encoding="utf-8", errors="surrogatepass")
    elif kind == "npy":
        path.write_bytes(_npy_bytes(rng))
    else:
        path.write_text(_hostile_csv(rng), encoding="utf-8")
    return path


def _bad_out(rng: random.Random, tmp: Path) -> str:
    (tmp / "a_file").write_text("x", encoding="utf-8")
    (tmp / "a_dir").mkdir(exist_ok=True)
    return rng.choice([".", "", str(tmp / "a_dir"), str(tmp / "a_file" / "x.json"), str(tmp / ("n" * 300 + ".json")), str(tmp) + "/"])


_YAML_BOMB = """a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
train:
  num_env_steps: *i
"""


def _hostile_yaml(rng: random.Random, root: str) -> str:
    """A YAML config that must be refused (bombs, depth, huge numbers, bad types, unknown keys, tags)."""
    choice = rng.randrange(8)
    if choice == 0:
        return _YAML_BOMB.replace("train:", f"{root}:")
    if choice == 1:
        depth = rng.choice([100, 20_000])
        return f"{root}:\n  x: " + "[" * depth + "]" * depth + "\n"
    if choice == 2:
        return f"{root}:\n  seed: {'9' * rng.choice([401, 5000])}\n"
    if choice == 3:
        return f"{root}:\n  seed: {rng.choice(['[]', 'abc', '{a: 1}', '-1', '1.5', 'true'])}\n"
    if choice == 4:
        return f"{root}:\n  no_such_key_{rng.randrange(100)}: 1\n"
    if choice == 5:
        return f"{root}: !!python/object/apply:os.system ['echo pwned']\n"
    if choice == 6:
        return f"{root}:\n  x: \"\\ud800\"\n  : : :\n"
    return "".join(rng.choice("ab: -[]{}&*!|>\n'\"#%@`") for _ in range(rng.randrange(1, 120)))


# --- the generators: (rng, tmp) -> argv -------------------------------------------------------------------

_OPENSPIEL_OPTIONS = {
    "connect_four": ["rows", "columns", "x_in_row"],
    "goofspiel": ["num_cards", "players", "num_turns"],
    "liars_dice": ["numdice", "players", "dice_sides"],
    "kuhn_poker": ["players"],
    "leduc_poker": ["players"],
    "tic_tac_toe": ["nope"],
}


def gen_games(rng: random.Random, tmp: Path) -> list[str]:
    """`marl games play|info` with hostile ids, options, episode counts and seeds."""
    game = rng.choice(list(_OPENSPIEL_OPTIONS))
    key = rng.choice(_OPENSPIEL_OPTIONS[game])
    value = rng.choice(_BAD_NUMBERS[:12] + ["100000", "101", "-5"])
    command = rng.choice(["play", "info"])
    argv = ["games", command, f"openspiel/{game}?{key}={value}"]
    if rng.random() < 0.3:
        argv = ["games", command, rng.choice(["matrix/rps", "openspiel/kuhn_poker", "nope/x", "matrix/rps?rounds=0"])]
    if command == "play":
        argv += ["--episodes", rng.choice(["1", "2"] + _BAD_NUMBERS), "--seed", rng.choice(["0", "-1", "2147483648", "abc", "1"])]
    return argv


def gen_payoffs(rng: random.Random, tmp: Path) -> list[str]:
    """`marl eval nash|alpharank|correlated|exploitability` on a hostile payoff file."""
    path = _payoff_file(rng, tmp)
    command = rng.choice(["nash", "alpharank", "correlated", "exploitability"])
    argv = ["eval", command, "--payoffs", str(path)]
    if command == "exploitability":
        argv += ["--policy", "uniform"]
    return argv


def gen_alpharank_large(rng: random.Random, tmp: Path) -> list[str]:
    """`marl eval alpharank` on a meta-game past the dense chain's size (the sparse chain ranks it), and with bad numbers."""
    size = rng.choice([60, 120])
    path = tmp / "big.npy"
    np.save(path, np.random.default_rng(rng.randrange(2**32)).random((2, size, size)))
    return ["eval", "alpharank", "--payoffs", str(path), "--alpha", rng.choice(["1", "nan", "-1", "1e400"])]


def gen_elo(rng: random.Random, tmp: Path) -> list[str]:
    """`marl eval elo` with hostile results files and prior / offset values."""
    path = tmp / "results.json"
    choice = rng.randrange(4)
    if choice == 0:
        path.write_text(_hostile_json(rng), encoding="utf-8", errors="surrogatepass")
    elif choice == 1:
        wins = rng.choice([[["1", "2"], ["3", "4"]], [[True, False], [False, True]], [[0, -1], [1, 0]], [[0, 1e300], [1, 0]]])
        path.write_text(json.dumps({"wins": wins}), encoding="utf-8")
    else:
        path.write_text(json.dumps({"wins": [[0, 3], [1, 0]]}), encoding="utf-8")
    return ["eval", "elo", "--results", str(path), "--prior-sd", rng.choice(["1000"] + _BAD_FLOATS), "--offset", rng.choice(["0"] + _BAD_FLOATS)]


def gen_solve(rng: random.Random, tmp: Path) -> list[str]:
    """`marl eval solve` with unusable --out paths, bad counts and seeds (and a few valid small runs)."""
    out = _bad_out(rng, tmp) if rng.random() < 0.6 else str(tmp / "policy.json")
    iterations = rng.choice(["1", "3"] + _BAD_NUMBERS)
    seed = rng.choice(["0", "-1", "2147483648", "abc", "7"])
    game = rng.choice(["openspiel/kuhn_poker", "openspiel/leduc_poker", "matrix/rps", "openspiel/kuhn_poker?players=abc"])
    method = rng.choice(["mccfr", "cfr", "cfr+", "nope"])
    if game == "openspiel/leduc_poker" and method != "mccfr":
        iterations = "1"
    return ["eval", "solve", "--game", game, "--method", method, "--iterations", iterations, "--seed", seed, "--out", out]


def gen_policy(rng: random.Random, tmp: Path) -> list[str]:
    """`marl eval exploitability` on Kuhn poker with a hostile tabular policy file."""
    path = tmp / "policy.json"
    choice = rng.randrange(4)
    if choice == 0:
        path.write_text(_hostile_json(rng), encoding="utf-8", errors="surrogatepass")
    else:
        document = {
            "format": rng.choice(["marl.tabular_policy/1", "other", 3]),
            "game": rng.choice(["kuhn_poker", "leduc_poker", "no_such_game", 1]),
            "game_params": rng.choice([{}, {"players": 3}, {"players": "abc"}, {"players": 0}, [], {"nope": 1}]),
            "num_actions": rng.choice([2, 3, True, "2"]),
            "policy": rng.choice([{}, {"0": [0.5, 0.5]}, [], {"0": ["a", "b"]}]),
        }
        path.write_text(json.dumps(document), encoding="utf-8")
    return ["eval", "exploitability", "--game", "openspiel/kuhn_poker", "--policy", str(path)]


def gen_markov(rng: random.Random, tmp: Path) -> list[str]:
    """`marl eval markov --file` on a hostile Markov-game file."""
    path = tmp / "markov.json"
    path.write_text(_hostile_json(rng), encoding="utf-8", errors="surrogatepass")
    return ["eval", "markov", "--file", str(path), "--epsilon", rng.choice(["1e-8", "nan", "0", "-1"])]


def gen_train(rng: random.Random, tmp: Path) -> list[str]:
    """`marl train` with a config or a --set override that must be refused before any training."""
    path = tmp / "train.yaml"
    if rng.random() < 0.7:
        path.write_text(_hostile_yaml(rng, "train"), encoding="utf-8", errors="surrogatepass")
        return ["train", str(path), "--out", str(tmp / "run")]
    path.write_text("train:\n  game: matrix/rps\n", encoding="utf-8")
    depth = rng.choice([100, 20_000])
    value = rng.choice(["[" * depth + "]" * depth, "9" * 5000, "*x", "&a [*a]", "abc"])
    return ["train", str(path), "--set", f"train.num_env_steps={value}", "--out", str(tmp / "run")]


def gen_league(rng: random.Random, tmp: Path) -> list[str]:
    """`marl league run` with a hostile config, `marl league status` on a directory of garbage."""
    if rng.random() < 0.5:
        path = tmp / "league.yaml"
        path.write_text(_hostile_yaml(rng, "league"), encoding="utf-8", errors="surrogatepass")
        return ["league", "run", str(path), "--out", str(tmp / "league_run")]
    directory = tmp / "league_dir"
    directory.mkdir(exist_ok=True)
    name = rng.choice(["state.json", "league.json"])
    (directory / name).write_text(_hostile_json(rng), encoding="utf-8", errors="surrogatepass")
    target = rng.choice([str(directory), str(directory / name), str(tmp / "missing")])
    return ["league", "status", target]


GENERATORS: dict[str, Callable[[random.Random, Path], list[str]]] = {
    "games": gen_games,
    "payoffs": gen_payoffs,
    "alpharank_large": gen_alpharank_large,
    "elo": gen_elo,
    "solve": gen_solve,
    "policy": gen_policy,
    "markov": gen_markov,
    "train": gen_train,
    "league": gen_league,
}


# --- running a case ---------------------------------------------------------------------------------------


def classify(code: int | None, stderr: str) -> str:
    """An outcome: ``ok`` (exit 0), ``exit2-one-line``, ``traceback``, ``multi-line`` or ``crash`` (anything else)."""
    if "Traceback (most recent call last)" in stderr:
        return "traceback"
    if code == 0:
        return "ok"
    if code == 2:
        return "exit2-one-line" if len(stderr.rstrip("\n").splitlines()) == 1 else "multi-line"
    return "crash"


def run_case(argv: list[str]) -> tuple[str, str]:
    """Run `marl ARGV` in this process; (outcome as `classify` names it, stderr)."""
    from marl.cli import main

    stderr = io.StringIO()
    stdout = io.StringIO()
    code: int | None
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(stdout):
        try:
            code = main(argv)
        except SystemExit as exit:
            code = exit.code if isinstance(exit.code, int) else 1
        except BaseException:
            traceback.print_exc(file=stderr)
            code = 1
    return classify(code, stderr.getvalue()), stderr.getvalue()


# --- the tests ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(GENERATORS))
@settings(max_examples=6, deadline=20_000, derandomize=True, suppress_health_check=list(HealthCheck))
@given(seed=st.integers(0, 2**32 - 1))
def test_hostile_input_is_one_line_and_exit_2(name: str, seed: int) -> None:
    """Every generated command exits 0 or 2; with 2, stderr is one line and no traceback."""
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory() as tmp:
        argv = GENERATORS[name](rng, Path(tmp))
        outcome, stderr = run_case(argv)
    assert outcome in ("ok", "exit2-one-line"), f"marl {argv!r:.300}: {outcome}\n{stderr[-2000:]}"


def test_classify_names_every_outcome() -> None:
    """The classifier tells a one-line error from a traceback, several lines and a crash."""
    assert classify(0, "") == "ok"
    assert classify(2, "marl: error: bad\n") == "exit2-one-line"
    assert classify(2, "warning\nmarl: error: bad\n") == "multi-line"
    assert classify(1, "Traceback (most recent call last):\n  x\nValueError\n") == "traceback"
    assert classify(-11, "") == "crash"


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["games", "play", "openspiel/connect_four?rows=0"], "'rows' of OpenSpiel game 'connect_four' is a count and must be >= 1"),
        (["games", "info", "openspiel/kuhn_poker?players=abc"], "players"),
        (["games", "play", "openspiel/goofspiel?num_cards=0"], "'num_cards'"),
        (["games", "play", "openspiel/liars_dice?numdice=0"], "'numdice'"),
        (["games", "play", "matrix/rps", "--seed", "-1"], "expected a seed in [0, 2147483647], got -1"),
        (["games", "play", "matrix/rps", "--seed", "2147483648"], "expected a seed in [0, 2147483647]"),
        (["games", "play", "matrix/rps", "--episodes", "1e20"], "expected a number of episodes"),
        (["eval", "nash", "--game", "matrix/rps", "--method", "fictitious-play", "--iterations", "100000000000000000000"], "iterations"),
    ],
)
def test_known_hostile_commands(argv: list[str], expected: str) -> None:
    """The examples of the fuzzing report, each refused in one line naming the problem."""
    outcome, stderr = run_case(argv)
    assert outcome == "exit2-one-line", stderr
    assert expected in stderr


def test_yaml_bomb_is_refused_fast(tmp_path: Path) -> None:
    """The nested-anchor bomb under num_env_steps is refused by its expanded size, in well under a second."""
    import time

    from marl.errors import ConfigError
    from marl.schema import load_yaml

    path = tmp_path / "bomb.yaml"
    path.write_text(_YAML_BOMB, encoding="utf-8")
    start = time.perf_counter()
    with pytest.raises(ConfigError):
        load_yaml(path)
    assert time.perf_counter() - start < 1.0
    outcome, stderr = run_case(["train", str(path), "--out", str(tmp_path / "run")])
    assert outcome == "exit2-one-line"
    assert "once its aliases are expanded" in stderr


@pytest.mark.parametrize("out", [".", "", "DIR", "FILE/x.json", "n" * 300 + ".json"])
def test_solve_out_checked_before_work(tmp_path: Path, out: str) -> None:
    """`eval solve --out` refuses unusable paths at parse time, in one line."""
    (tmp_path / "FILE").write_text("x", encoding="utf-8")
    (tmp_path / "DIR").mkdir()
    target = out if out in (".", "") else str(tmp_path / out)
    outcome, stderr = run_case(["eval", "solve", "--game", "openspiel/kuhn_poker", "--out", target])
    assert outcome == "exit2-one-line", stderr
    assert "--out" in stderr


# --- the YAML reader's bounds -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, message",
    [
        (_YAML_BOMB, "more than 200000 values once its aliases are expanded"),
        ("a: " + "[" * 20_000 + "]" * 20_000, "nested more than 64 levels deep"),
        ("a: &x [*x]", "an alias refers to a node that contains it"),
        ("a: " + "9" * 5000, "an integer of 5000 digits"),
        ('a: "\\ud800"', "lone surrogate"),
        ("a: !!python/object/apply:os.system ['true']", "not valid YAML"),
    ],
)
def test_yaml_bounds(text: str, message: str) -> None:
    """load_yaml_text refuses bombs, depth, recursion, huge integers, surrogates and unsafe tags in one line."""
    from marl.errors import ConfigError
    from marl.schema import load_yaml_text

    with pytest.raises(ConfigError, match=message) as info:
        load_yaml_text(text, "cfg.yaml")
    assert str(info.value).startswith("cfg.yaml: ") and "\n" not in str(info.value)


def test_yaml_within_bounds_and_aliases_still_load() -> None:
    """Ordinary YAML, shared anchors included, still loads; --set values go through the same bounds."""
    from marl.errors import ConfigError
    from marl.schema import load_yaml_text, parse_overrides

    data = load_yaml_text("base: &b {lr: 1.0e-3, sizes: [64, 64]}\nother: *b\n", "cfg.yaml")
    assert data == {"base": {"lr": 1e-3, "sizes": [64, 64]}, "other": {"lr": 1e-3, "sizes": [64, 64]}}
    assert parse_overrides(["num_envs=4"]) == [("train.num_envs", 4)]
    with pytest.raises(ConfigError, match=r"^--set train.x: not read: nested more than 64 levels deep$"):
        parse_overrides(["x=" + "[" * 20_000])
    with pytest.raises(ConfigError, match="characters of YAML, more than the limit"):
        load_yaml_text("a: " + "b" * (1024 * 1024), "cfg.yaml")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
