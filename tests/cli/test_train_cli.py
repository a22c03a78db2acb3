"""`marl train`: every preset runs (and resumes) a few steps; bad input is one line on stderr and exit 2."""

from __future__ import annotations

import dataclasses
import json
import typing
from pathlib import Path

import pytest
import torch

import marl.cli as cli
from marl.ctde import registry as trainers
from marl.learners import registry as learners

torch.set_num_threads(1)

PRESETS = sorted((Path(__file__).resolve().parents[2] / "configs" / "train").glob("*.yaml"))


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    try:
        code = cli.main(list(argv))
    except SystemExit as exit_:
        code = int(exit_.code or 0)
    out, err = capsys.readouterr()
    return code, out, err


def fails(capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    """The one stderr line of a command that must fail with exit code 2."""
    code, out, err = run(capsys, *argv)
    assert code == 2, (out, err)
    assert err.endswith("\n") and err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


def write(tmp_path: Path, text: str, name: str = "config.yaml") -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


CLIFF = "train:\n  game: gym/CliffWalking-v1\n  learner: tabular_q\n  num_envs: 4\n  num_env_steps: 400\n" \
        "  eval_every: 200\n  eval_episodes: 1\n  checkpoint_every: 200\n  log_every: 100\n"


# --- every preset --------------------------------------------------------------------------------


# Config fields that, where a learner or trainer has them, make it update within a few hundred env steps.
_SMALL = {"learning_starts": 50, "batch_size": 32, "rollout_steps": 64, "minibatch_size": 32, "num_episodes": 1,
          "update_every": 10, "batch_episodes": 4, "games_per_step": 1, "num_simulations": 4, "sgd_steps": 1,
          "min_buffer": 16, "eval_simulations": 4, "train_frequency": 50, "population_size": 4, "num_chains": 2,
          "num_parents": 2, "num_offspring": 4, "episodes_per_step": 1, "train_steps": 2, "train_rows": 64}


def _quick_overrides(section: str, config_class: type) -> list[str]:
    """--set pairs of `section` (learner_config / trainer_config) for the fields of `config_class` in _SMALL."""
    fields = {f.name for f in dataclasses.fields(config_class)}
    return [f"{section}.{key}={value}" for key, value in _SMALL.items() if key in fields]


def _preset_case(data: dict) -> tuple[str, str, list[str]]:
    """(``learner`` or ``trainer``, its name, quick overrides)."""
    train = data["train"]
    if train.get("trainer") is not None:
        name = train["trainer"]
        _, config_class = trainers.resolve(name, "train")
        overrides = _quick_overrides("trainer_config", config_class)
        if name in ("hdqn", "hiro"):
            # h-DQN's and HIRO's two DQNs are configured in nested sections (trainer_config.meta / .controller).
            from marl.learners.dqn import DQNConfig

            overrides += [*_quick_overrides("trainer_config.meta", DQNConfig),
                          *_quick_overrides("trainer_config.controller", DQNConfig)]
        return "trainer", name, overrides
    name = train["learner"]
    _, config_class, _ = learners.resolve(name, "train")
    overrides = _quick_overrides("learner_config", config_class)
    section = train.get("learner_config", {})
    if "inner" in section:
        # A wrapper (intrinsic, shaping, her): its inner learner's config (learner_config.inner_config)
        # is nested; shorten it there too.
        _, inner_class, _ = learners.resolve(section["inner"], "train")
        overrides += _quick_overrides("learner_config.inner_config", inner_class)
    if name == "intrinsic":
        # The bonus's model section (learner_config.<kind>) is nested too.
        model_class = typing.get_type_hints(config_class).get(section["kind"])
        if dataclasses.is_dataclass(model_class):
            overrides += _quick_overrides(f"learner_config.{section['kind']}", model_class)
    return "learner", name, overrides


@pytest.mark.parametrize("preset", PRESETS, ids=lambda p: p.stem)
def test_every_preset_runs_and_resumes_a_few_steps(preset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import yaml

    data = yaml.safe_load(preset.read_text(encoding="utf-8"))
    kind, name, overrides = _preset_case(data)
    out = tmp_path / "run"
    common = ["--set", "eval_episodes=1", "--set", "eval_every=100", "--set", "checkpoint_every=100", "--set", "log_every=50"]
    quick = [arg for pair in overrides for arg in ("--set", pair)]
    code, stdout, err = run(capsys, "train", str(preset), "--out", str(out), "--set", "num_env_steps=200", *common, *quick, "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["status"] == "finished" and summary["env_steps"] >= 200
    assert summary["config"][kind] == name
    entries = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert any(key.startswith("losses/") for row in entries for key in row), f"{preset.stem}: no update happened"
    assert any(key.startswith("eval/") for row in entries for key in row)

    code, stdout, err = run(capsys, "train", "--resume", str(out), "--set", "num_env_steps=300", "--json")
    assert code == 0, err
    assert json.loads(stdout)["env_steps"] >= 300


# --- the command -----------------------------------------------------------------------------------


def test_train_prints_evaluations_and_a_summary_then_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = write(tmp_path, CLIFF)
    out = tmp_path / "run"
    code, stdout, err = run(capsys, "train", config, "--out", str(out), "--set", "learner_config.alpha=0.5")
    assert code == 0, err
    assert "env step 200: eval mean return" in stdout and "env step 400: eval mean return" in stdout
    assert "status: finished at env step 400/400" in stdout and f"run directory: {out}" in stdout
    assert "agent_0" in stdout and "mean_return" in stdout

    code, stdout, err = run(capsys, "train", "--resume", str(out), "--set", "num_env_steps=600", "--json")
    assert code == 0, err
    document = json.loads(stdout)
    assert document["env_steps"] == 600 and document["config"]["learner_config"] == {"alpha": 0.5}
    assert document["checkpoint_env_steps"] == 600


def test_config_out_is_used_without_out(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    config = write(tmp_path, CLIFF + "  out: runs/cliff\n")
    code, stdout, err = run(capsys, "train", config, "--json")
    assert code == 0, err
    assert (tmp_path / "runs" / "cliff" / "summary.json").exists()


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--set", "learner=dqnn"], "marl: error: train.learner: unknown learner 'dqnn' (choose from tabular_q, sarsa"),
        (["--set", "learner_config.alpha=fast"], "marl: error: train.learner_config.alpha: expected float, got 'fast'"),
        (["--set", "bogus=1"], "marl: error: train.bogus: unknown key"),
        (["--set", "num_envs=0"], "marl: error: train.num_envs: expected a value >= 1, got 0"),
        (["--set", "game=gym/NoSuchGame-v0"], "marl: error: train.game: unknown game 'gym/NoSuchGame-v0'"),
        (["--set", "agents.nobody={}"], "marl: error: train.agents.nobody: unknown agent 'nobody'"),
        (["--set", "num_envs"], "marl: error: --set 'num_envs' is not of the form key.path=value"),
        (["--set", "num_envs=[1"], "marl: error: --set train.num_envs: not valid YAML"),
        ([], "marl: error: train.out: no output directory; set train.out or give --out DIR"),
        (["--set", "opponents.agent_0=uniform"], "marl: error: train.opponents: every agent is a fixed opponent"),
    ],
)
def test_bad_config_input_is_one_line_and_exit_2(
    extra: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert fails(capsys, "train", write(tmp_path, CLIFF), *extra).startswith(message)
    assert not (tmp_path / "run").exists()


def test_bad_files_and_arguments_are_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert fails(capsys, "train", str(tmp_path / "missing.yaml")).endswith("missing.yaml: no such config file")
    bad = write(tmp_path, "train:\n  game: [unclosed\n", "bad.yaml")
    assert fails(capsys, "train", bad).startswith(f"marl: error: {bad}: not valid YAML (line")
    assert fails(capsys, "train").startswith("marl: error: marl train: give either CONFIG or --resume DIR")
    config = write(tmp_path, CLIFF)
    assert fails(capsys, "train", config, "--resume", str(tmp_path)).startswith("marl: error: marl train: give either")
    assert "not a training run directory" in fails(capsys, "train", "--resume", str(tmp_path / "nowhere"))

    out = tmp_path / "run"
    assert run(capsys, "train", config, "--out", str(out), "--json")[0] == 0
    assert "already holds a training run" in fails(capsys, "train", config, "--out", str(out))
    assert fails(capsys, "train", "--resume", str(out), "--out", str(tmp_path / "x")).startswith(
        "marl: error: marl train: --out does not apply to --resume"
    )
    assert fails(capsys, "train", "--resume", str(out), "--set", "learner=sarsa").startswith(
        "marl: error: train.learner: cannot change when resuming"
    )
    checkpoint = out / "checkpoint.pt"
    checkpoint.write_bytes(checkpoint.read_bytes()[:-7])
    assert "truncated" in fails(capsys, "train", "--resume", str(out))
    checkpoint.write_bytes(b"not a checkpoint at all")
    assert "is not a marl checkpoint" in fails(capsys, "train", "--resume", str(out))


def test_usage_errors_are_argparse_one_liners(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "train", "--no-such-flag")
    assert code == 2 and err.count("\n") == 1 and "unrecognized arguments" in err


def test_a_dial_run_reports_its_normalised_reward_and_protocol(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    preset = Path(__file__).resolve().parents[2] / "configs" / "train" / "dial_switch3.yaml"
    out = tmp_path / "dial"
    code, stdout, err = run(capsys, "train", str(preset), "--out", str(out), "--set", "num_env_steps=960",
                            "--set", "eval_every=960", "--set", "eval_episodes=10")
    assert code == 0, err
    assert "evaluation: " in stdout and "normalized_return" in stdout
    assert "test-time protocol, n = 3" in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["protocol"].startswith("DIAL test-time protocol") and 0.0 <= summary["eval"]["eval/normalized_return"] <= 1.0


# --- progress off a terminal and the run's owner ----------------------------------------------------


def test_progress_lines_off_a_terminal_say_steps_rate_return_and_time_left() -> None:
    import io

    from marl.cli.output import ProgressLines

    now = [100.0]
    stream = io.StringIO()
    lines = ProgressLines(stream, "train", "env step", "steps/s", 1000, 200, every=10.0, clock=lambda: now[0])
    now[0] = 105.0
    lines.update(400)  # 5 s after the start: not due
    now[0] = 110.0
    lines.update(600, "eval return -13")  # 400 steps in 10 s
    now[0] = 115.0
    lines.update(700)  # 5 s after the last line: not due
    now[0] = 120.0
    lines.finish(1000, "eval return -13")
    assert stream.getvalue().splitlines() == [
        "train: env step 600/1000 (60.0%), 40 steps/s, eval return -13, ETA 10 s",
        "train: env step 1000/1000 (100.0%), 40 steps/s, eval return -13, done in 20 s",
    ]

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    quiet = Terminal()
    on_tty = ProgressLines(quiet, "train", "env step", "steps/s", 10, 0, every=0.0)
    on_tty.update(5)
    on_tty.finish(10)
    assert quiet.getvalue() == ""  # the progress bar draws there instead


def test_train_logs_progress_lines_off_a_terminal_and_quiet_drops_them(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    config = write(tmp_path, CLIFF)
    code, out, err = run(capsys, "train", config, "--out", str(tmp_path / "run"), "--log-every", "0")
    assert code == 0, err
    lines = [line for line in out.splitlines() if line.startswith("train: env step ")]
    # num_envs 4 x steps_per_update 1: one line per 4-step iteration (the evaluation at 400 ran in the last one).
    steps = [int(line.split()[3].split("/")[0]) for line in lines]
    assert steps == list(range(4, 401, 4))
    assert all("/400 (" in line and " steps/s" in line for line in lines)
    assert "done in" in lines[-1] and "eval return -" in lines[-1] and "eval return" not in lines[0]
    assert all("ETA" in line for line in lines[:-1])
    code, out, _ = run(capsys, "train", config, "--out", str(tmp_path / "quiet"), "--quiet")
    assert code == 0 and "train: env step" not in out and "env step 400: eval mean return" in out
    assert fails(capsys, "train", config, "--log-every", "-1").endswith("expected a finite number >= 0, got '-1'")


def test_resume_refuses_a_run_a_live_process_owns_and_takes_over_a_dead_ones(tmp_path: Path,
                                                                             capsys: pytest.CaptureFixture[str]) -> None:
    import socket
    import subprocess
    import sys
    import time

    from marl.ownership import OWNER_FILE, read_owner

    config = write(tmp_path, CLIFF.replace("num_env_steps: 400", "num_env_steps: 200"))
    directory = tmp_path / "run"
    assert run(capsys, "train", config, "--out", str(directory), "--quiet")[0] == 0
    assert read_owner(directory) is None  # a run that ended removed its record

    def record(pid: int) -> None:
        now = time.time()
        (directory / OWNER_FILE).write_text(json.dumps({"pid": pid, "host": socket.gethostname(), "started": now,
                                                        "heartbeat": now}))

    sleeper = subprocess.Popen(["sleep", "30"])
    try:
        record(sleeper.pid)
        message = fails(capsys, "train", "--resume", str(directory), "--set", "num_env_steps=400")
        assert message == (f"marl: error: {directory} is in use: process {sleeper.pid} on {socket.gethostname()} "
                           "is running it; two processes cannot run one directory at once")
    finally:
        sleeper.kill()
        sleeper.wait()
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    record(gone.pid)  # as a SIGKILLed run leaves it
    code, out, err = run(capsys, "train", "--resume", str(directory), "--set", "num_env_steps=400", "--quiet")
    assert code == 0, err
    assert f"process {gone.pid} on {socket.gethostname()}, which ran {directory}, is gone; resuming in its place" in err
    assert "status: finished at env step 400/400" in out and read_owner(directory) is None
