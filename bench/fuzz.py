"""Fuzzing the `marl` command line at length: the generators of tests/test_fuzz.py, thousands of inputs.

Each input is one generator (`GENERATORS` of tests/test_fuzz.py, taken in turn) with its own seed.
Inputs run in worker subprocesses that import marl once and run one command at a time in
process; a worker that dies (a segfault) counts its input as a crash and is replaced, and an input
that runs past ``--time-limit`` seconds (signal.alarm in the worker, a kill from here as backstop)
counts as a hang. Outcomes: ``ok`` (exit 0), ``exit2-one-line``, ``multi-line`` (exit 2 with more
than one line on stderr), ``traceback``, ``crash``, ``hang``.

Writes bench/results/fuzz.json: the counts overall and per generator, and every input that was not
``ok`` or ``exit2-one-line`` (its generator, seed, command line and the end of its stderr).

    python bench/fuzz.py [--inputs 4000] [--time-limit 20] [--workers 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import random
import select
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

OUTCOMES = ("ok", "exit2-one-line", "multi-line", "traceback", "crash", "hang")


def _fuzz_module() -> Any:
    """tests/test_fuzz.py, imported by path (tests/ is not a package)."""
    spec = importlib.util.spec_from_file_location("marl_fuzz_cases", ROOT / "tests" / "test_fuzz.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _Hang(BaseException):
    """Raised in a worker by SIGALRM when one input runs past the time limit."""


def worker(time_limit: int) -> None:
    """Read ``{"generator", "seed"}`` lines on stdin; answer each with one JSON line of its outcome."""
    fuzz = _fuzz_module()

    def on_alarm(signum: int, frame: Any) -> None:
        raise _Hang()

    signal.signal(signal.SIGALRM, on_alarm)
    for line in sys.stdin:
        job = json.loads(line)
        rng = random.Random(job["seed"])
        start = time.perf_counter()
        hung = False
        with tempfile.TemporaryDirectory() as tmp:
            argv = fuzz.GENERATORS[job["generator"]](rng, Path(tmp))
            signal.alarm(time_limit)
            try:
                outcome, stderr = fuzz.run_case(argv)
            except _Hang:
                outcome, stderr, hung = "hang", "", True
            finally:
                signal.alarm(0)
            if not hung and "_Hang" in stderr:
                outcome = "hang"  # the alarm went off inside the command and was reported as its traceback
            shown = [a if len(a) <= 120 else a[:117] + "..." for a in argv]
        answer = {"outcome": outcome, "argv": shown, "stderr": stderr[-1500:], "seconds": time.perf_counter() - start}
        sys.__stdout__.write(json.dumps(answer) + "\n")
        sys.__stdout__.flush()


class _Worker:
    """One worker subprocess and the input it is running."""

    def __init__(self, time_limit: int) -> None:
        self.process = subprocess.Popen(
            [sys.executable, __file__, "--worker", "--time-limit", str(time_limit)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            cwd=ROOT,
        )
        self.job: dict[str, Any] | None = None
        self.started = 0.0

    def send(self, job: dict[str, Any]) -> None:
        assert self.process.stdin is not None
        self.job, self.started = job, time.monotonic()
        self.process.stdin.write(json.dumps(job) + "\n")
        self.process.stdin.flush()

    def kill(self) -> None:
        self.process.kill()
        self.process.wait()


def run(inputs: int, time_limit: int, workers: int, seed: int) -> dict[str, Any]:
    """Run `inputs` generated commands; the counts and the findings."""
    names = sorted(_fuzz_module().GENERATORS)
    master = random.Random(seed)
    jobs = [{"generator": names[k % len(names)], "seed": master.randrange(2**32)} for k in range(inputs)]
    counts = {o: 0 for o in OUTCOMES}
    per_generator: dict[str, dict[str, int]] = {n: {o: 0 for o in OUTCOMES} for n in names}
    findings: list[dict[str, Any]] = []
    seconds: list[float] = []
    pool = [_Worker(time_limit) for _ in range(workers)]
    pending = list(reversed(jobs))
    done = 0
    start = time.monotonic()

    def record(job: dict[str, Any], answer: dict[str, Any]) -> None:
        nonlocal done
        outcome = answer["outcome"]
        counts[outcome] += 1
        per_generator[job["generator"]][outcome] += 1
        seconds.append(answer.get("seconds", 0.0))
        if outcome not in ("ok", "exit2-one-line"):
            findings.append({**job, **answer})
        done += 1
        if done % 100 == 0:
            print(f"{done}/{inputs} inputs, {time.monotonic() - start:.0f} s: {counts}", flush=True)

    for w in pool:
        if pending:
            w.send(pending.pop())
    while any(w.job is not None for w in pool):
        streams = {w.process.stdout: w for w in pool if w.job is not None}
        ready, _, _ = select.select(list(streams), [], [], 1.0)
        for stream in ready:
            w = streams[stream]
            line = stream.readline()
            job = w.job
            assert job is not None
            if line:
                record(job, json.loads(line))
                w.job = None
            else:  # the worker died running this input
                code = w.process.wait()
                record(job, {"outcome": "crash", "argv": [], "stderr": f"worker exited with {code}"})
                pool[pool.index(w)] = w = _Worker(time_limit)
            if pending:
                w.send(pending.pop())
        for i, w in enumerate(pool):
            if w.job is not None and time.monotonic() - w.started > time_limit + 30:
                job = w.job
                w.kill()
                record(job, {"outcome": "hang", "argv": [], "stderr": "killed past the time limit"})
                pool[i] = w = _Worker(time_limit)
                if pending:
                    w.send(pending.pop())
    for w in pool:
        assert w.process.stdin is not None
        w.process.stdin.close()
        w.process.wait()
    return {
        "inputs": inputs,
        "time_limit_s": time_limit,
        "counts": counts,
        "per_generator": per_generator,
        "wall_seconds": round(time.monotonic() - start, 1),
        "max_input_seconds": round(max(seconds, default=0.0), 2),
        "findings": findings,
    }


def main() -> None:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--inputs", type=int, default=4000)
    parser.add_argument("--time-limit", type=int, default=20, help="seconds per input before it counts as a hang")
    parser.add_argument("--workers", type=int, default=max(1, min(4, (os.cpu_count() or 2))))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.time_limit)
        return
    from common import write_results

    results = run(args.inputs, args.time_limit, args.workers, args.seed)
    command = "python bench/fuzz.py " + shlex.join(sys.argv[1:])
    path = write_results("fuzz", command.strip(), [args.seed], results)
    print(json.dumps(results["counts"]))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
