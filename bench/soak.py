"""Soak: one long league run with its resident memory sampled, to show it does not grow.

Runs ``marl league run CONFIG`` as a child process (the installed CLI, as a user would) for
``--minutes`` of wall time, samples the child's RSS (``/proc/PID/status`` VmRSS) every
``--every`` seconds, then stops it with SIGINT (the league is saved after every step, so nothing
is lost). Growth is measured from the first sample after ``--warmup`` minutes to the end: the
imports, the first members and the allocator's pools settle in the warm-up.

Writes ``bench/results/soak.json``: every sample (seconds, RSS in MiB, the league's generation
from its history file), the growth after the warm-up, and the league's last history entry.

    python bench/soak.py [--config configs/league/leduc_psro_rl.yaml] [--minutes 30] [--every 30] [--warmup 5]
                         [--set league.target_exploitability=null]
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def rss_mib(pid: int) -> float | None:
    """Resident set size of process `pid` in MiB (None once it has exited)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def last_entry(out: Path) -> dict | None:
    """The last line of the league's history.jsonl (None before the first generation)."""
    path = out / "history.jsonl"
    if not path.exists():
        return None
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    return json.loads(lines[-1]) if lines else None


def main() -> None:
    """Run the soak and write bench/results/soak.json."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/league/leduc_psro_rl.yaml")
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--every", type=float, default=30.0)
    parser.add_argument("--warmup", type=float, default=5.0)
    parser.add_argument("--generations", type=int, default=100_000, help="a budget the run does not reach")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                        help="passed to marl league run (e.g. league.target_exploitability=null)")
    args = parser.parse_args()

    marl = Path(sys.executable).with_name("marl")
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "league"
        command = [str(marl), "league", "run", str(ROOT / args.config), "--out", str(out),
                   "--generations", str(args.generations), "--quiet"]
        for assignment in args.sets:
            command += ["--set", assignment]
        child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=scratch)
        start = time.monotonic()
        samples = []
        try:
            while time.monotonic() - start < args.minutes * 60 and child.poll() is None:
                rss = rss_mib(child.pid)
                entry = last_entry(out)
                samples.append({"seconds": round(time.monotonic() - start, 1), "rss_mib": rss,
                                "generation": None if entry is None else entry.get("generation")})
                print(f"{samples[-1]['seconds']:8.1f} s  rss {rss} MiB  generation {samples[-1]['generation']}", flush=True)
                time.sleep(args.every)
        finally:
            exited_early = child.poll() is not None
            if not exited_early:
                child.send_signal(signal.SIGINT)
            try:
                child.wait(timeout=120)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
            stderr = child.stderr.read().decode("utf-8", "replace") if child.stderr else ""
        entry = last_entry(out)
    settled = [s for s in samples if s["seconds"] >= args.warmup * 60 and s["rss_mib"] is not None]
    growth = None
    if len(settled) >= 2:
        growth = (settled[-1]["rss_mib"] - settled[0]["rss_mib"]) / settled[0]["rss_mib"]
    results = {
        "config": args.config,
        "minutes": args.minutes,
        "sample_every_s": args.every,
        "warmup_minutes": args.warmup,
        "exited_before_the_end": exited_early,
        "exit_code": child.returncode,
        "stderr_tail": stderr[-2000:],
        "samples": samples,
        "rss_after_warmup_mib": None if not settled else settled[0]["rss_mib"],
        "rss_at_end_mib": None if not settled else settled[-1]["rss_mib"],
        "rss_peak_mib": max((s["rss_mib"] for s in samples if s["rss_mib"] is not None), default=None),
        "growth_after_warmup": growth,
        "last_history_entry": entry,
    }
    command_line = "python bench/soak.py " + " ".join(sys.argv[1:])
    path = write_results("soak", command_line.strip(), [0], results)
    print(f"growth after {args.warmup} min: {growth if growth is None else f'{100 * growth:.1f}%'}; wrote {path}")


if __name__ == "__main__":
    main()
