"""Alpha-rank on large bimatrix meta-games: the sparse chain's wall time, peak memory and accuracy.

For each size n (an n x n random bimatrix, payoffs np.random.default_rng(seed).random((2, n, n)),
alpha 100, m 50: n^2 profiles, 2(n - 1) mutations each) and each seed, one fresh process runs
`games.alpharank.alpharank` and reports its wall time and peak RSS; at the sizes where the dense
GTH is feasible (`--dense-sizes`, default 30 and 50: the log-space GTH is O(P^3), minutes at
2500 profiles, so at 50 x 50 only the first seed) a second process runs the dense path and the total
variation distance between the two distributions and the largest relative error of the attractor
masses are recorded. Each run also reports the stationarity residual of the sparse answer: the
largest |log inflow - log outflow| over the profiles with pi > 1e-250 (0 at the exact answer).

The anchor, OpenSpiel's `alpharank.compute` (dense: an eigen-decomposition of the P x P chain),
runs beside ours on `--anchor-sizes` games at alpha 1 and 100; where it solves the chain the total
variation distance between the two answers is recorded, where it raises its error is.

    python bench/alpharank_sparse.py [--sizes 30 50 100 200 300] [--seeds 0 1 2] [--dense-sizes 30 50]
    python bench/alpharank_sparse.py --anchor-only   # add the OpenSpiel comparison to the existing file
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import RESULTS, write_results  # noqa: E402

def residual(tables: list[np.ndarray], pi: np.ndarray, alpha: float, m: int) -> float:
    """Largest |log inflow - log outflow| over profiles with pi > 1e-250, from the chain's log entries."""
    from scipy.special import logsumexp

    from games.alpharank import log_fixation_constant

    shape = tables[0].shape
    eta = sum(n - 1 for n in shape)
    with np.errstate(divide="ignore"):
        log_pi = np.log(pi).reshape(shape)
    inflow, outflow = [], []
    for k, n in enumerate(shape):
        table = np.moveaxis(tables[k], k, -1).reshape(-1, n)
        lp = np.moveaxis(log_pi, k, -1).reshape(-1, n)
        log_c = log_fixation_constant(alpha * (table[:, None, :] - table[:, :, None]), m) - np.log(eta)
        log_c[:, np.arange(n), np.arange(n)] = -np.inf
        inflow.append(np.moveaxis(logsumexp(lp[:, :, None] + log_c, axis=1).reshape(np.moveaxis(log_pi, k, -1).shape), -1, k))
        outflow.append(np.moveaxis((lp + logsumexp(log_c, axis=2)).reshape(np.moveaxis(log_pi, k, -1).shape), -1, k))
        del log_c
    log_in = np.logaddexp.reduce(np.stack(inflow), axis=0).ravel()
    log_out = np.logaddexp.reduce(np.stack(outflow), axis=0).ravel()
    live = pi > 1e-250
    return float(np.max(np.abs(log_in[live] - log_out[live])))


def worker(n: int, seed: int, method: str, out: str) -> None:
    """One alpha-rank run in this process: prints its time, RSS, classes; saves pi to `out`."""
    from games.alpharank import alpharank

    tables = np.random.default_rng(seed).random((2, n, n))
    start = time.perf_counter()
    result = alpharank([tables[0], tables[1]], alpha=100.0, population_size=50, method=method)
    seconds = time.perf_counter() - start
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    np.save(out, result.pi)
    document = {
        "seconds": round(seconds, 3),
        "peak_rss_bytes": int(rss),
        "classes": [{"profiles": [list(p) for p in c.profiles[:3]], "size": len(c.profiles), "mass": c.mass}
                    for c in result.classes],
        "top": [[list(lab), mass] for lab, mass in result.ranking()[:3]],
    }
    if method == "sparse":
        document["residual"] = residual([tables[0], tables[1]], result.pi, 100.0, 50)
    print(json.dumps(document))


def anchor_worker(n: int, seed: int, alpha: float) -> None:
    """OpenSpiel's alpha-rank (`open_spiel.python.egt.alpharank.compute`, dense) and ours (auto) on one game."""
    from open_spiel.python.egt import alpharank as openspiel_alpharank

    from games.alpharank import alpharank

    tables = np.random.default_rng(seed).random((2, n, n))
    document: dict[str, Any] = {}
    start = time.perf_counter()
    ours = alpharank([tables[0], tables[1]], alpha=alpha, population_size=50)
    document["marl_seconds"] = round(time.perf_counter() - start, 3)
    start = time.perf_counter()
    try:
        _, _, pi, _, _ = openspiel_alpharank.compute([tables[0], tables[1]], m=50, alpha=alpha)
    except Exception as error:  # OpenSpiel raises ValueError / overflow errors on the chains it cannot solve
        document["openspiel_error"] = f"{type(error).__name__}: {str(error).splitlines()[0][:200]}"
    else:
        document["openspiel_tv_to_marl"] = float(0.5 * np.abs(np.asarray(pi, dtype=float) - ours.pi).sum())
    document["openspiel_seconds"] = round(time.perf_counter() - start, 3)
    print(json.dumps(document))


def run(n: int, seed: int, method: str, directory: Path) -> tuple[dict[str, Any], np.ndarray]:
    """Run `worker` in a fresh process (its peak RSS is its own)."""
    out = directory / f"pi_{n}_{seed}_{method}.npy"
    text = subprocess.run(
        [sys.executable, __file__, "--worker", str(n), str(seed), method, str(out)],
        check=True, capture_output=True, text=True,
    ).stdout
    return json.loads(text.strip().splitlines()[-1]), np.load(out)


def anchor(sizes: list[int], seeds: list[int]) -> dict[str, Any]:
    """OpenSpiel's alpha-rank beside ours at each size, alpha 1 and 100, every seed (each pair in a fresh process)."""
    out: dict[str, Any] = {}
    for n in sizes:
        for alpha in (1.0, 100.0):
            runs = []
            for seed in seeds:
                text = subprocess.run([sys.executable, __file__, "--anchor-worker", str(n), str(seed), str(alpha)],
                                      check=True, capture_output=True, text=True).stdout
                runs.append({"seed": seed, **json.loads(text.strip().splitlines()[-1])})
                print(n, alpha, runs[-1], flush=True)
            solved = [r for r in runs if "openspiel_tv_to_marl" in r]
            out[f"{n}x{n}_alpha{alpha:g}"] = {
                "marl_seconds": spread([r["marl_seconds"] for r in runs]),
                "openspiel_seconds": spread([r["openspiel_seconds"] for r in runs]),
                "openspiel_failed": len(runs) - len(solved),
                "openspiel_tv_to_marl": spread([r["openspiel_tv_to_marl"] for r in solved]) if solved else None,
                "seeds": runs,
            }
    return out


def spread(values: list[float]) -> dict[str, Any]:
    """Median and full range."""
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "runs": values}


def main() -> None:
    """Every size and seed, then `bench/results/alpharank_sparse.json`."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[30, 50, 100, 200, 300])
    parser.add_argument("--dense-sizes", type=int, nargs="*", default=[30, 50])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--anchor-sizes", type=int, nargs="*", default=[20, 40],
                        help="sizes at which OpenSpiel's dense alpha-rank runs beside ours, at alpha 1 and 100")
    parser.add_argument("--anchor-only", action="store_true", help="run only the OpenSpiel comparison (kept with the rest)")
    parser.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    parser.add_argument("--anchor-worker", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        n, seed, method, out = args.worker
        worker(int(n), int(seed), method, out)
        return
    if args.anchor_worker:
        n, seed, alpha = args.anchor_worker
        anchor_worker(int(n), int(seed), float(alpha))
        return
    if args.anchor_only:
        path = RESULTS / "alpharank_sparse.json"
        document = json.loads(path.read_text())
        document["results"]["openspiel"] = anchor(args.anchor_sizes, args.seeds)
        write_results("alpharank_sparse", document["command"], document["seeds"], document["results"])
        print(path)
        return
    results: dict[str, Any] = {"alpha": 100.0, "population_size": 50}
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            runs = []
            for seed in args.seeds:
                sparse, pi = run(n, seed, "sparse", Path(tmp))
                entry = {"seed": seed, "sparse": sparse}
                if n in args.dense_sizes and (n < 50 or seed == args.seeds[0]):
                    dense, pi_dense = run(n, seed, "dense", Path(tmp))
                    entry["dense"] = dense
                    entry["tv_to_dense"] = float(0.5 * np.abs(pi - pi_dense).sum())
                    masses = [(c["mass"], d["mass"]) for c, d in zip(sparse["classes"], dense["classes"])]
                    entry["class_mass_relative_error"] = max(abs(a - b) / b for a, b in masses if b > 1e-250)
                runs.append(entry)
                print(n, seed, json.dumps({k: v for k, v in entry.items() if k not in ("sparse", "dense")}),
                      sparse["seconds"], sparse["peak_rss_bytes"] / 2**30, flush=True)
            summary: dict[str, Any] = {
                "profiles": n * n,
                "mutations": n * n * 2 * (n - 1),
                "sparse_seconds": spread([r["sparse"]["seconds"] for r in runs]),
                "sparse_peak_rss_gib": spread([round(r["sparse"]["peak_rss_bytes"] / 2**30, 3) for r in runs]),
                "sparse_residual": spread([r["sparse"]["residual"] for r in runs]),
            }
            if any("dense" in r for r in runs):
                runs_d = [r for r in runs if "dense" in r]
                summary["dense_seconds"] = spread([r["dense"]["seconds"] for r in runs_d])
                summary["dense_peak_rss_gib"] = spread([round(r["dense"]["peak_rss_bytes"] / 2**30, 3) for r in runs_d])
                summary["tv_to_dense"] = spread([r["tv_to_dense"] for r in runs_d])
                summary["class_mass_relative_error"] = spread([r["class_mass_relative_error"] for r in runs_d])
            results[f"{n}x{n}"] = {**summary, "seeds": runs}
    results["openspiel"] = anchor(args.anchor_sizes, args.seeds)
    command = " ".join(["python", "bench/alpharank_sparse.py", *sys.argv[1:]])
    path = write_results("alpharank_sparse", command, args.seeds, results)
    print(path)


if __name__ == "__main__":
    main()
