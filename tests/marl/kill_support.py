"""What the killed-run tests share: `marl` in a child process, SIGKILLed the moment its first checkpoint exists."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DRIVER = "import sys\nimport marl.cli as cli\n\nsys.exit(cli.main(sys.argv[1:]))\n"


def kill_at_first_checkpoint(tmp_path: Path, argv: list[str], checkpoint: Path, timeout: float = 60.0) -> None:
    """Run ``marl ARGV`` in a child process and SIGKILL it as soon as `checkpoint` exists (AssertionError otherwise)."""
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER, encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    process = subprocess.Popen([sys.executable, str(driver), *argv], cwd=REPO, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + timeout
    try:
        while not checkpoint.exists() and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        assert checkpoint.exists(), process.stderr.read().decode() if process.poll() is not None else "no checkpoint"
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        process.stderr.close()
    assert process.returncode == -signal.SIGKILL  # killed, not finished
