"""Sweep throughput: samples x workers, local processes or a local Dask cluster.

    python benchmarks/bench_sweep.py --controller ibvs-current --samples 10000 --workers 2
    python benchmarks/bench_sweep.py --controller nmpc-fatrop --scenario reference-150 --samples 200
    python benchmarks/bench_sweep.py --samples 2000 --workers 1 2 --dask 2     # scaling table

Each configuration runs the same sweep (scenario, distribution, seed) into a fresh results file
and prints its wall time, runs per second and the success rate; the tables of all configurations
are checked to be identical (the wall-clock columns aside). The wall time includes drawing and
checking the samples, starting the workers and writing the results file.

It then prints the per-sample time outside the simulated steps (issue 19 target: < 1 ms), in this
process: the median over ``--overhead`` samples of drawing the sample, building its scenario,
``simulate`` cut to one control period (its set-up, one step, its metrics) and the results row,
beside the median of a whole run of the same samples and its steps, and the CPU time of a simulated
step (a whole run less the same sample's one-step run, per further row); wall-clock and this
process's CPU time (which the other processes of a loaded machine move less).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))

import pandas as pd  # noqa: E402

from mpcvs.analysis.distribution import SweepDistribution  # noqa: E402
from mpcvs.analysis.sweep import (Sweep, _controllers, deterministic_columns, run_row, run_sweep,  # noqa: E402
                                  sample_scenario)
from mpcvs.sim import load_scenario, simulate  # noqa: E402


def per_sample_overhead(sweep: Sweep, count: int) -> None:
    """Print the per-sample time outside the simulated steps (module docstring)."""
    import statistics

    scenario, distribution = sweep.scenario, sweep.distribution
    controller = _controllers(sweep.controllers[:1])[0]
    dt = scenario.simulation.dt

    def sample_cost(index: int, duration: float | None) -> tuple[float, float, int]:
        start, cpu = time.perf_counter(), time.process_time()
        run = simulate(sample_scenario(scenario, distribution, sweep.sample(index)), controller, duration=duration,
                       conditioning=False)
        run_row(run)
        return time.perf_counter() - start, time.process_time() - cpu, len(run)

    sample_cost(0, dt)  # warm-up: the controller's first set-up
    count = min(count, sweep.samples - 1)
    outside = [sample_cost(i, dt) for i in range(1, count + 1)]
    whole = [sample_cost(i, None) for i in range(1, min(count, 50) + 1)]

    def median_ms(rows: list[tuple[float, float, int]], column: int) -> float:
        return statistics.median(r[column] for r in rows) * 1e3

    # each simulated step beyond the first: a whole run less the same sample's one-step run, per row
    per_step = statistics.median((w[1] - o[1]) / (w[2] - o[2]) for w, o in zip(whole, outside) if w[2] > o[2])
    print(f"{sweep.controllers[0]}: per-sample time outside the simulated steps (one step included) "
          f"median {median_ms(outside, 0):.2f} ms wall, {median_ms(outside, 1):.2f} ms CPU; a whole run median "
          f"{median_ms(whole, 0):.2f} ms wall, {median_ms(whole, 1):.2f} ms CPU "
          f"({statistics.median(n for _, _, n in whole):.0f} rows), {per_step * 1e6:.1f} us CPU per further step; "
          f"load average {os.getloadavg()[0]:.2f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="square-general")
    parser.add_argument("--controller", "-c", action="append")
    parser.add_argument("--samples", "-n", type=int, nargs="+", default=[1000])
    parser.add_argument("--workers", "-j", type=int, nargs="*", default=[os.cpu_count() or 1])
    parser.add_argument("--dask", type=int, nargs="*", default=[], help="local Dask cluster sizes (processes)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--overhead", type=int, default=200, help="samples of the per-sample overhead (0: none)")
    args = parser.parse_args()

    scenario = load_scenario(REPOSITORY / "problems" / f"{args.scenario}.toml")
    distribution = SweepDistribution(translation=(0.04, 0.04, 0.1), rotation_deg=(5.0, 5.0, 30.0), pixel_std=0.1,
                                     depth_error=0.05, focal_error=0.01, visible_margin_px=20.0)
    specs = tuple(args.controller or ["ibvs-current"])
    print(f"scenario {args.scenario}, controllers {', '.join(specs)}, cpu_count {os.cpu_count()}, "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"{'samples':>8} {'executor':>14} {'wall[s]':>8} {'runs/s':>8} {'success':>8}")
    for samples in args.samples:
        sweep = Sweep(scenario, specs, distribution, samples=samples, seed=args.seed)
        reference: pd.DataFrame | None = None
        configs = [("processes", w) for w in args.workers] + [("dask", w) for w in args.dask]
        for kind, workers in configs:
            with tempfile.TemporaryDirectory() as folder:
                out = Path(folder) / "sweep.csv"
                if kind == "dask":
                    from distributed import LocalCluster

                    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster:
                        start = time.perf_counter()
                        frame = run_sweep(sweep, out, scheduler=cluster.scheduler_address, progress=False)
                        wall = time.perf_counter() - start
                else:
                    start = time.perf_counter()
                    frame = run_sweep(sweep, out, workers=workers, progress=False)
                    wall = time.perf_counter() - start
            cols = deterministic_columns(frame.columns)
            if reference is None:
                reference = frame
            else:
                pd.testing.assert_frame_equal(reference[cols], frame[cols], check_exact=True)
            print(f"{samples:>8} {f'{kind} x{workers}':>14} {wall:>8.2f} {len(frame) / wall:>8.1f} "
                  f"{frame['success'].mean():>8.3f}", flush=True)
    if args.overhead:
        per_sample_overhead(Sweep(scenario, specs, distribution, samples=args.overhead + 1, seed=args.seed),
                            args.overhead)


if __name__ == "__main__":
    main()
