"""hopleg drop: simulate one drop, print its metrics, write its time series, config and plot."""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from pathlib import Path

from drake_hopleg.cli.options import (
    add_reflex_arguments,
    add_scenario_arguments,
    joined_negative_values,
    scenario_with_reflex_from_args,
)
from drake_hopleg.results import (
    atomic_save_npz,
    atomic_savefig,
    atomic_write_json,
    atomic_write_text,
)
from drake_hopleg.scenario import ConfigError, Scenario, config_to_yaml


def config_from_args(args) -> Scenario:
    """The scenario of the scenario options with the --reflex / --reflex-file applied."""
    return scenario_with_reflex_from_args(args, prog="hopleg drop")


def add_drop_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    add_reflex_arguments(parser)


# The ground reaction force, each value named for what it is: the simulated series' peak, and the
# ground law's closed-form value the instant the foot lands (D v0, a spike shorter than a step
# that no sampled series holds).  DropMetrics.peak_grf / peak_grf_100ms, the larger of the two,
# are left out of what `hopleg drop` prints and writes.
AMBIGUOUS_GRF_KEYS = ("peak_grf", "peak_grf_100ms")


def simulated_peak_grf_100ms(series, metrics) -> float:
    """The largest sampled normal GRF in the 100 ms after the impact [N] (nan without one)."""
    if not math.isfinite(metrics.impact_time):
        return math.nan
    window = (series.time >= metrics.impact_time) & (series.time <= metrics.impact_time + 0.1)
    return float(series.grf_normal[window].max()) if window.any() else math.nan


def metrics_record(series, metrics) -> dict:
    """The metrics as written to metrics.json: the GRF named for what it is."""
    record = {k: v for k, v in metrics.as_dict().items() if k not in AMBIGUOUS_GRF_KEYS}
    record["sampled_peak_grf_100ms"] = simulated_peak_grf_100ms(series, metrics)
    return record


def metrics_table(metrics, series=None) -> str:
    """The printed table of a drop's metrics (`series`: for the 100 ms GRF window)."""
    sampled = series is not None and series.time.size > 1
    log_ms = 1e3 * float(series.time[1] - series.time[0]) if sampled else 1.0
    rows = [
        ("impact time", metrics.impact_time * 1e3, "ms"),
        (f"GRF simulated peak ({log_ms:g} ms samples)", metrics.sampled_peak_grf, "N"),
    ]
    if series is not None:
        rows.append(("  in the 100 ms after impact", simulated_peak_grf_100ms(series, metrics),
                     "N"))
    rows += [
        ("GRF at touchdown D v0 (closed form)", metrics.touchdown_grf, "N"),
        ("peak |link torque| tau*", metrics.peak_link_torque, "N m"),
        ("  its time after impact", metrics.peak_link_torque_time_after_impact * 1e3, "ms"),
        ("peak reflected motor torque", metrics.peak_motor_torque_reflected, "N m"),
        ("peak current", metrics.peak_current, "A"),
        ("knee angle min", math.degrees(metrics.min_knee_angle), "deg"),
        ("knee angle max", math.degrees(metrics.max_knee_angle), "deg"),
        ("time in voltage saturation", 100 * metrics.voltage_saturation_fraction, "%"),
        ("foot slip", metrics.foot_slip * 1e3, "mm"),
        ("reward exp(-c tau*)", metrics.reward, "-"),
    ]
    lines = [f"{name:<36} {value:>10.4g} {unit}" for name, value, unit in rows]
    lines.append(f"{'failed':<36} {str(metrics.failed):>10} {metrics.reason}")
    return "\n".join(lines)


def write_series(series, out: Path) -> None:
    data = series.as_dict()
    atomic_save_npz(out / "timeseries.npz", **data)
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    names = list(data)
    writer.writerow(names)
    for row in zip(*(data[n] for n in names), strict=True):
        writer.writerow([f"{x:.9g}" for x in row])
    atomic_write_text(out / "timeseries.csv", buffer.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hopleg drop", description=__doc__)
    add_drop_arguments(parser)
    parser.add_argument("--out", default="results/drop", help="output folder")
    parser.add_argument("--no-plot", action="store_true", help="skip the figure")
    args = parser.parse_args(joined_negative_values(argv, ("--reflex",)))
    try:
        config = config_from_args(args)
    except ConfigError as err:
        print(f"hopleg drop: {err}", file=sys.stderr)
        return 2
    from drake_hopleg.trial.safety import safety_check
    from drake_hopleg.trial.simulate import simulate_drop

    result = simulate_drop(config)
    print(f"{args.case} drop from {config.drop.drop_height:.3f} m, reflex "
          f"(t1, t2, theta_r) = ({config.reflex.t1:g} s, {config.reflex.t2:g} s, "
          f"{config.reflex.theta_r:g} rad); {result.wall_time * 1e3:.0f} ms wall")
    print(metrics_table(result.metrics, result.series))
    verdict = safety_check(result, config)
    print(verdict.table(config.transmission.gear_ratio))
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        print(f"hopleg drop: --out {out}: {err.strerror}", file=sys.stderr)
        return 2
    write_series(result.series, out)
    atomic_write_text(out / "config.yaml", config_to_yaml(config))
    record = metrics_record(result.series, result.metrics)
    record["safety"] = verdict.as_dict()
    atomic_write_json(out / "metrics.json", record)  # strict JSON: a NaN metric is null
    if not args.no_plot:
        import matplotlib

        matplotlib.use("Agg")
        from drake_hopleg.viz.plots import plot_drop

        figure = plot_drop(result.series, result.metrics, config,
                           title=f"{args.case} joint drop (cf. paper Fig. "
                                 f"{8 if args.case == 'compliant' else 9})")
        atomic_savefig(figure, out / "drop.png", dpi=120)
        atomic_savefig(figure, out / "drop.svg")
    print(f"wrote {out}/timeseries.npz, timeseries.csv, config.yaml, metrics.json"
          + ("" if args.no_plot else ", drop.png, drop.svg"))
    return 0 if not result.metrics.failed else 1
