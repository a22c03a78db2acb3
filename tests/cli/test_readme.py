"""Every fenced `bash` command of README.md and docs/*.md runs as written and exits 0.

The commands are extracted from the documents, run in-process through `marl.cli.main` in a
temporary directory (with `configs/` and `examples/` linked in, so relative paths resolve as in
a checkout), in document order, so a command may use what an earlier one wrote. Install steps
are not run (this environment is their result); trainings and long solves run with their step
counts shrunk by the literal replacements in SHRINK; the few commands that cannot run here are
in SKIP, each with its reason. Both tables must match the documents exactly, so neither rots.
"""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

import pytest

from games.nash import gambit_available
from marl.cli import main

ROOT = Path(__file__).resolve().parents[2]
DOCUMENTS = ("README.md", *sorted(f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md")))

# Steps of a `&&` chain that set up the environment this test already runs in.
INSTALL_STEPS = ("python3.11 -m venv ", ".venv/bin/pip install ", "pip install ", "source .venv/bin/activate")

# Commands not run, with the reason for each.
SKIP = {
    ".venv/bin/python -m pytest -q": "the whole test suite, this test included; CI's .ci/run runs it",
    "ray start --head --port=6379": "starts a Ray head node; needs a multi-machine cluster",
    "ray start --address=HEAD_IP:6379": "joins a Ray cluster at a head node's address",
    "marl league run CONFIG --executor ray --ray-address auto": (
        "needs a running Ray cluster; the same path on a local cluster is tested in tests/league/test_ray_league.py"
    ),
    "marl league resume DIR --executor ray --ray-address auto": (
        "needs a running Ray cluster; resume through Ray is tested in tests/league/test_ray_league.py"
    ),
    "marl league run configs/league/kuhn_psro_exact.yaml --out runs/kuhn_ray --executor ray --num-workers 2": (
        "starts a local Ray cluster (about 10 s); tests/league/test_ray_league.py runs leagues on Ray"
    ),
    "marl league run configs/league/connect_four_alphastar.yaml --out runs/c4_ray --executor ray --num-workers 2 "
    "--set rounds=1 --set steps_per_round=2000": (
        "starts a local Ray cluster and three learner actors; tests/league/test_ray_selfplay.py runs self-play leagues on Ray"
    ),
    "marl train configs/train/ippo_simple_spread.yaml --out runs/ippo_ray --executor ray --num-workers 2": (
        "starts a local Ray cluster (about 10 s); tests/marl/test_ray_collector.py trains through Ray"
    ),
}

# Commands that run Gambit (the optional gambit extra): without pygambit each must stop with
# exit code 2 and one line that names the extra.
NEEDS_GAMBIT = {
    "marl eval nash --game matrix/battle_of_sexes --all",
    "marl eval nash --payoffs examples/bimatrix.csv --method lemke-howson",
}

# Literal replacements that shrink long commands; each `old` must occur in its command.
SHRINK = {
    "marl train configs/train/ppo_cartpole.yaml --out runs/ppo_cartpole --set seed=1": (
        ("--set seed=1", "--set seed=1 --set num_env_steps=1024 --set eval_every=0 --set learner_config.rollout_steps=256"),
    ),
    "marl train --resume runs/ppo_cartpole --set num_env_steps=400000": (("num_env_steps=400000", "num_env_steps=2048"),),
    "marl train configs/train/ppo_cartpole.yaml --set game=openspiel/kuhn_poker --set num_env_steps=20000 --out runs/kuhn_ppo": (
        ("num_env_steps=20000", "num_env_steps=1500 --set eval_every=0 --set learner_config.rollout_steps=256"),
    ),
    "marl eval solve --game openspiel/leduc_poker --method cfr+ --iterations 200 --out leduc.json": (
        ("--iterations 200", "--iterations 3"),
    ),
    "marl eval exploitability --game openspiel/leduc_poker --policy leduc.json --approximate": (
        ("--approximate", "--approximate --seeds 1 --steps 200 --selection-episodes 0 --eval-episodes 20"),
    ),
}


def _commands(text: str) -> list[str]:
    """The commands of every ```bash block: continuation lines joined, comments, blanks and runs of spaces dropped."""
    commands: list[str] = []
    for block in re.findall(r"^[ \t]*```bash\n(.*?)^[ \t]*```", text, flags=re.S | re.M):
        for line in block.replace("\\\n", " ").splitlines():
            line = " ".join(re.sub(r"(^|\s)#.*$", "", line).split())
            if line:
                commands.append(line)
    return commands


def _runnable(command: str) -> list[str]:
    """The steps of a `&&` chain that this test runs (install steps and skipped ones removed)."""
    steps = [step.strip() for step in command.split("&&")]
    return [step for step in steps if not step.startswith(INSTALL_STEPS) and step not in SKIP]


def documented_commands() -> list[tuple[str, str]]:
    """(document, command) for every fenced bash command, in document order."""
    return [(name, command) for name in DOCUMENTS for command in _commands((ROOT / name).read_text())]


def test_skip_and_shrink_tables_name_documented_commands() -> None:
    steps = {step.strip() for _, command in documented_commands() for step in command.split("&&")}
    assert set(SKIP) <= steps, sorted(set(SKIP) - steps)
    assert set(SHRINK) <= steps, sorted(set(SHRINK) - steps)
    assert NEEDS_GAMBIT <= steps, sorted(NEEDS_GAMBIT - steps)
    for command, replacements in SHRINK.items():
        for old, _ in replacements:
            assert old in command, (command, old)


def test_every_step_is_marl_or_accounted_for() -> None:
    for document, command in documented_commands():
        for step in _runnable(command):
            assert shlex.split(step)[0] in ("marl", ".venv/bin/marl"), f"{document}: {step!r} is not a marl command"


def _runnable_in(document: str) -> list[str]:
    return [step for name, command in documented_commands() if name == document for step in _runnable(command)]


def test_extraction_finds_the_documented_commands() -> None:
    readme = _runnable_in("README.md")
    assert readme[0] == ".venv/bin/marl league run configs/league/kuhn_psro_exact.yaml --out runs/kuhn_psro"
    assert "marl games info openspiel/kuhn_poker --option players=3" in readme  # a trailing comment removed
    assert len(readme) == 19 and len(_runnable_in("docs/algorithms.md")) == 15
    assert _runnable_in("docs/distributed.md") == [] and _runnable_in("docs/leagues.md") == []


@pytest.mark.parametrize("document", [d for d in DOCUMENTS if _runnable_in(d)])
def test_documented_commands_exit_zero(document: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    for folder in ("configs", "examples"):
        (tmp_path / folder).symlink_to(ROOT / folder, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    for step in _runnable_in(document):
        command = step
        for old, new in SHRINK.get(step, ()):
            command = command.replace(old, new)
        code = main(shlex.split(command)[1:])
        captured = capsys.readouterr()
        if step in NEEDS_GAMBIT and not gambit_available():
            _assert_names_the_gambit_extra(code, captured.err)
            continue
        assert code == 0, f"{document}: `{command}` exited {code}: {captured.err.strip()[-500:]}"


def _assert_names_the_gambit_extra(code: int, err: str) -> None:
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("marl: error: ")
    assert "runs Gambit" in err or "needs Gambit" in err
    assert "pip install 'marl[gambit]'" in err


@pytest.mark.parametrize("command", sorted(NEEDS_GAMBIT))
def test_gambit_commands_without_pygambit_name_the_extra(
    command: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    (tmp_path / "examples").symlink_to(ROOT / "examples", target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, "pygambit", None)  # import pygambit now raises ImportError
    code = main(shlex.split(command)[1:])
    _assert_names_the_gambit_extra(code, capsys.readouterr().err)


def test_bare_marl_prints_help_and_exits_2(capsys) -> None:
    assert main([]) == 2
    out = capsys.readouterr().out
    assert out.startswith("usage: marl") and "COMMAND" in out and "marl games list" in out
