"""Speed of ``ftavc campaign`` (issue 16).

Scenario: the demo (20-mode beam, 40-state Beard-Jones filter, SOF library, two
actuators unplugged), every run ``--duration`` s at 5 kHz; ``--calibration-runs``
fault-free runs, then ``--runs`` faulty runs with the frozen thresholds, on ``--jobs``
local worker processes. Defaults: 1000 x 10 s + 500 calibration runs, 2 jobs.

Prints, measured in the same process:
  * the wall time of the whole campaign and the share of each stage (design,
    calibration runs, calibration fit, faulty runs, output files incl. ROC);
  * the per-step cost of the simulation inside the campaign (worker CPU seconds per
    step) against the single-run engine (one warm ``Simulator.run`` of the same length);
  * the per-run evaluation (decision-level metrics on the run's change points +
    residual-level sweep over all ROC scales) in ms per run and as a share of the
    workers' time, and the sweep against the obvious alternatives (the same sweep with
    the numpy/scipy references instead of the numba kernels; re-evaluating every run
    once per threshold scale);
  * "ROC + metrics" = that per-run share + the aggregation in the main process
    (``campaign.json``, the ROC table, the confusion matrix) as a share of the wall time;
    the files, figures and report.html are printed separately ("all outputs").

Targets (2-core machine): campaign <= 30 s with --jobs 2; per-step cost <= 1.3 x the
single-run engine; ROC + metrics <= 10 % of the total.

Run: ``python benchmarks/campaign_speed.py [--runs 100 --calibration-runs 50]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

from ftavc.evaluation import detection_performance, threshold_sweep  # noqa: E402
from ftavc.evaluation.runs import as_run  # noqa: E402
from ftavc.simulation._blas import single_thread_blas  # noqa: E402
from ftavc.studies.campaign import FAULTY, _simulator, design, draw_events, spec_of  # noqa: E402
from ftavc.studies.campaign_runner import run_campaign  # noqa: E402
from ftavc.studies.runner import derive_seed, scenario_text  # noqa: E402
from ftavc.studies.schema import parse_scenario  # noqa: E402


def scenario(duration: float):
    text = scenario_text("demo").replace("[campaign]\n", f"[campaign]\nduration = {duration}\n")
    return parse_scenario(text, source="demo-bench.toml")


def single_run(sc, thr, duration: float) -> tuple[float, list]:
    """Best-of-3 CPU us/step of one warm engine run, and 20 runs' residuals for the ROC."""
    from ftavc.studies import build
    from ftavc.studies.campaign import _signals

    spec = spec_of(sc, runs=20, calibration_runs=3)
    d = design(spec)
    sim = _simulator(d, tuple(thr))
    dist, noise = _signals(spec.settings, d.noise_rms)
    faults = build.fault_events(spec.settings)
    best = np.inf
    runs = []
    with single_thread_blas():
        sim.run(duration, faults, disturbance=dist, sensor_noise=noise, seed=1)
        for i in range(3):
            t0 = time.thread_time()
            res = sim.run(duration, faults, disturbance=dist, sensor_noise=noise, seed=2 + i)
            best = min(best, time.thread_time() - t0)
        n = res.t.size
        for i in range(20):
            ev = build.fault_events({"faults": {"events": draw_events(spec, i)}})
            r = sim.run(duration, ev, disturbance=dist, sensor_noise=noise,
                        seed=derive_seed(spec.seed, FAULTY, i))
            runs.append(as_run((r.t, r.residual, r.fault_active)))  # checked once, untimed
    return best / n * 1e6, runs


def roc_alternatives(runs, thr, scales, debounce) -> tuple[float, float, float]:
    """CPU s of the sweep over all scales (numba debounce and up-step kernels), of the
    same sweep on their numpy/scipy references, and of re-evaluating every run once per
    scale."""
    from ftavc.evaluation import performance as perf

    def sweep() -> float:
        t0 = time.thread_time()
        for r in runs:
            threshold_sweep(r, thr, scales, min_duration=debounce)
        return time.thread_time() - t0

    sweep()  # warm (the numba kernel is loaded from its on-disk cache once per process)
    t_sweep = min(sweep() for _ in range(3))
    from ftavc.evaluation import _kernels

    fast = perf._held, _kernels.up_steps  # the numba kernels -> their numpy references
    perf._held, _kernels.up_steps = perf._held_reference, perf._up_steps_reference
    try:
        t_ref = min(sweep() for _ in range(3))
    finally:
        perf._held, _kernels.up_steps = fast
    t0 = time.thread_time()
    for s in scales:
        detection_performance(runs, np.asarray(thr) * s, min_duration=debounce)
    return t_sweep, t_ref, time.thread_time() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--calibration-runs", type=int, default=500)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--duration", type=float, default=10.0)
    a = ap.parse_args()
    sc = scenario(a.duration)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = run_campaign(sc, os.path.join(tmp, "c"), runs=a.runs,
                           calibration_runs=a.calibration_runs, jobs=a.jobs, progress=False)
        wall = time.perf_counter() - t0
    tm = res.timing
    spec = spec_of(sc, runs=a.runs, calibration_runs=a.calibration_runs)
    us_engine, runs = single_run(sc, res.campaign["thresholds"], a.duration)
    steps = tm["steps"] + tm["cal_steps"]
    sim_cpu = tm["sim_cpu_s"] + tm["calibration_sim_cpu_s"]
    us_campaign = sim_cpu / steps * 1e6
    eval_share = tm["eval_cpu_s"] / (tm["sim_cpu_s"] + tm["eval_cpu_s"] + tm["setup_cpu_s"])
    out_share = tm["outputs_s"] / wall
    agg_share = tm["roc_metrics_s"] / wall
    t_sweep, t_ref, t_loop = roc_alternatives(runs, res.campaign["thresholds"], spec.scales,
                                       spec.settings["supervisor"]["debounce"])
    print(f"campaign: {a.runs} faulty + {a.calibration_runs} calibration runs x "
          f"{a.duration:g} s at 5 kHz ({steps:,} steps), --jobs {a.jobs}; measured on a "
          "shared 2-core machine under load")
    print(f"  wall time            {wall:8.2f} s   (target <= 30 s)")
    for key, label in (("design_s", "design"), ("calibration_runs_s", "calibration runs"),
                       ("calibration_fit_s", "calibration fit"),
                       ("faulty_runs_s", "faulty runs"), ("outputs_s", "outputs + ROC")):
        print(f"  {label:20s} {tm.get(key, 0.0):8.2f} s   {100 * tm.get(key, 0.0) / wall:5.1f} %")
    print(f"  per step in campaign {us_campaign:8.3f} us  (worker CPU / steps, first runs incl.)")
    print(f"  single-run engine    {us_engine:8.3f} us  (same process, warm, CPU, best of 3)")
    print(f"  ratio                {us_campaign / us_engine:8.2f}     (target <= 1.3)")
    n_runs = max(a.runs - tm.get("resumed_runs", 0), 1)
    print(f"  per-run evaluation   {1e3 * tm['eval_cpu_s'] / n_runs:8.3f} ms  CPU per faulty run "
          f"= {100 * eval_share:.1f} % of worker time (decision metrics + sweep over all "
          "ROC scales)")
    print(f"  ROC table + metrics  {100 * agg_share:8.1f} %   of wall time (campaign.json, "
          "roc.csv, confusion; in the main process)")
    share = 100 * (eval_share + agg_share)
    print(f"  ==> ROC + metrics share of the campaign total: {share:.1f} % "
          f"(target <= 10 %: {'met' if share <= 10 else 'NOT met'}; per-run share of the "
          "workers + aggregation share of the wall)")
    print(f"  all outputs          {100 * out_share:8.1f} %   of wall time (aggregation, "
          "files, figures, report.html)")
    print(f"  ROC of 20 runs x {len(spec.scales)} scales: sweep {t_sweep * 1e3:.1f} ms CPU "
          f"(numba kernels), on the numpy/scipy references {t_ref * 1e3:.1f} ms "
          f"(x{t_ref / t_sweep:.2f}), re-evaluation per scale {t_loop * 1e3:.1f} ms "
          f"(x{t_loop / t_sweep:.1f})")
    print(f"  CPU/wall in faulty runs: {tm['sim_cpu_s'] + tm['eval_cpu_s']:.1f} s CPU / "
          f"{tm['faulty_runs_s']:.1f} s wall")


if __name__ == "__main__":
    main()
