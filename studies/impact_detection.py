"""Impact detection in a 0.1 m drop (the Fig. 10 analogue, Sec. VI): a fast foot contact sensor
vs the knee torque sensor.

Sensors (read from the drop's 1 kHz log): the fast contact sensor stands in for the paper's
44 kHz microphone; it is an ideal foot force switch (F_z > --contact-threshold) sampled at 1 kHz
plus --contact-latency (1 ms).  The knee torque sensor is the torsion-bar deflection torque
K_h (theta_m / N - q) sampled at 1 kHz, firing when it departs from its value at release by more
than --torque-threshold (no filtering, no latency).  Reported: the time from release to the true
touchdown, to each detection, the lead of the contact sensor (paper: 25 ms), the free-fall
prediction sqrt(2 h / g) (paper: 143 ms; the experiment saw 125 ms), a threshold sweep, and the
same detections by the simulator's in-loop detector (ReflexGenerator with trigger "contact" /
"torque").  The same drop runs on the paper's ground and on the soft rubber pad of the
experiment, the ground of scenario <case>_soft_pad (stiffness and damping, and their reasons, in
drake_hopleg/scenarios.yaml), also in --quick; --no-pad skips the pad.  Each ground's peak GRF is
reported as simulated (1 ms samples) and as the ground law's closed-form value at touchdown, D v0.
Data (NPZ, JSON, CSV) first, then the figure (PNG, SVG).
"""

from __future__ import annotations

import copy
import csv
import io
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_hopleg.analysis.detection import detect_impact
from drake_hopleg.claims.evidence import SOFT_PAD_SCENARIOS
from drake_hopleg.claims.rows import PAPER_DETECTION_LEAD, PAPER_EXPERIMENT_IMPACT
from drake_hopleg.cli import study
from drake_hopleg.landing.reflex import NO_REFLEX
from drake_hopleg.results import atomic_save_npz, atomic_write_json, atomic_write_text
from drake_hopleg.scenario import CASES, load_scenario
from drake_hopleg.trial.flight import free_fall_time, predicted_touchdown_time
from drake_hopleg.trial.simulate import simulate_drop

STEM = "impact_detection"


def in_loop_detection(config, trigger: str, latency: float) -> float:
    """Detection time [s since release] of the simulator's own detector (ReflexGenerator)."""
    probe = NO_REFLEX.applied_to(config)
    probe.reflex.trigger = trigger
    probe.reflex.detection_latency = latency
    series = simulate_drop(probe).series
    detected = series.detection_time[series.detection_time >= 0.0]
    return float(detected[0]) if detected.size else math.nan


def run_ground(label: str, config, args) -> tuple[dict, dict]:
    result = simulate_drop(NO_REFLEX.applied_to(config))
    det = detect_impact(result, contact_threshold=args.contact_threshold,
                        torque_threshold=args.torque_threshold,
                        contact_latency=args.contact_latency, torque_latency=0.0)
    sweep = []
    for threshold in args.sweep:
        d = detect_impact(result, contact_threshold=args.contact_threshold,
                          torque_threshold=threshold, contact_latency=args.contact_latency)
        sweep.append(dict(ground=label, torque_threshold=threshold,
                          torque_detection=d.torque_detection, lead=d.lead))
    info = dict(label=label, ground_stiffness=config.ground.stiffness,
                ground_damping=config.ground.damping, **det.as_dict(),
                in_loop_contact=in_loop_detection(config, "contact", args.contact_latency),
                in_loop_torque=in_loop_detection(config, "torque", 0.0),
                sampled_peak_grf=result.metrics.sampled_peak_grf,
                touchdown_grf=result.metrics.touchdown_grf, sweep=sweep)
    s = result.series
    arrays = {f"{label}_{name}": getattr(s, name) for name in
              ("time", "knee_velocity", "deflection_torque", "link_torque", "grf_normal")}
    return info, arrays


def plot(meta: dict, data: dict, out: Path) -> list[Path]:
    """Draws the figure (`draw`) and saves it as out/impact_detection.png and .svg."""
    return study.finish_figure(draw(meta, data), out, STEM, dpi=130)


def draw(meta: dict, data: dict):
    """One panel per ground: the normalized signals, the release and the detections (markers on
    the zero line), the free-fall and the experiment's impact times; the legend sits in the
    empty lower left, clear of the markers."""
    plt = study.pyplot()
    grounds = meta["grounds"]
    fig, axes = plt.subplots(len(grounds), 1, figsize=(8, 3.4 * len(grounds)), squeeze=False)
    for ax, info in zip(axes[:, 0], grounds, strict=True):
        label = info["label"]
        t = 1e3 * data[f"{label}_time"]
        vel, tau = data[f"{label}_knee_velocity"], data[f"{label}_deflection_torque"]
        grf = data[f"{label}_grf_normal"]
        def norm(x):
            peak = np.max(np.abs(x))
            return x / peak if peak > 0 else x
        ax.plot(t, norm(vel), color="tab:blue", label="knee link velocity (norm.)")
        ax.plot(t, norm(tau), color="tab:green", label="knee torque sensor (norm.)")
        ax.plot(t, norm(grf), color="0.6", lw=0.8, label="foot force F_z (norm.)")
        ax.plot([0.0], [0.0], "kD", ms=7, label="release")
        ax.plot([1e3 * info["contact_detection"]], [0.0], "rD", ms=7,
                label=f"contact sensor {1e3 * info['contact_detection']:.0f} ms")
        ax.plot([1e3 * info["torque_detection"]], [0.0], "D", color="tab:green", ms=7,
                mec="k", label=f"torque sensor {1e3 * info['torque_detection']:.0f} ms")
        ax.axvline(1e3 * info["free_fall_prediction"], color="k", ls="--", lw=1,
                   label=f"free fall √(2h/g) {1e3 * info['free_fall_prediction']:.0f} ms")
        ax.axvline(1e3 * PAPER_EXPERIMENT_IMPACT, color="tab:red", ls=":", lw=1,
                   label="experiment's impact 125 ms")
        ax.set_xlim(-5, 1e3 * info["impact_time"] + 60)
        ax.set_xlabel("time since release [ms]")
        ax.set_ylabel("normalized [-]")
        name = "soft pad" if info["label"] == "pad" else "paper's ground"
        ax.set_title(f"{name}, K = {info['ground_stiffness']:g} N/m, D = "
                     f"{info['ground_damping']:g} N s/m: lead of the contact sensor "
                     f"{1e3 * info['lead']:.0f} ms (paper: 25 ms)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.set_ylim(-1.1, 1.1)
        # Below the zero line before the impact nothing is drawn: the legend cannot hide the
        # release marker (t = 0, y = 0) or the detections there.
        ax.legend(fontsize=7, loc="lower left", ncols=2, bbox_to_anchor=(0.0, 0.0, 1.0, 0.45))
    fig.suptitle(f"Fig. 10 analogue: impact detection, {meta['drop_height']:g} m drop "
                 f"({meta['case']} leg)")
    fig.tight_layout()
    return fig


def run(argv: Sequence[str] | None = None) -> dict[str, Path]:
    """Parses `argv`, runs the study and writes its results: {name: file written}."""
    parser = study.study_parser(
        __doc__, default_out="results/impact_detection",
        quick_help="short mode: short horizon (smoke test)",
        plot_only="remake the figure from the saved data in --out")
    parser.add_argument("--case", choices=CASES, default="compliant")
    parser.add_argument("--drop-height", type=float, default=0.1, help="[m] (paper: 0.1)")
    parser.add_argument("--contact-threshold", type=float, default=20.0, help="[N]")
    parser.add_argument("--contact-latency", type=float, default=0.001, help="[s]")
    parser.add_argument("--torque-threshold", type=float, default=10.0, help="[N m]")
    parser.add_argument("--sweep", type=float, nargs="+", default=[2.0, 5.0, 10.0, 20.0, 50.0],
                        help="torque thresholds of the sweep [N m]")
    parser.add_argument("--no-pad", action="store_true",
                        help="skip the soft-pad ground (scenario <case>_soft_pad)")
    args = parser.parse_args(argv)
    out = args.out
    if args.plot_only:
        with np.load(out / f"{STEM}.npz") as npz:
            data = {k: npz[k] for k in npz.files}
        return study.by_name(plot(study.read_json(out / f"{STEM}.json"), data, out))
    start = time.perf_counter()
    config = load_scenario(args.case)
    config.drop.drop_height = args.drop_height
    config.drop.horizon = predicted_touchdown_time(config) + (0.08 if args.quick else 0.2)
    grounds = [("ground", config)]
    if not args.no_pad:
        pad = copy.deepcopy(config)
        pad.ground = load_scenario(SOFT_PAD_SCENARIOS[args.case]).ground
        grounds.append(("pad", pad))
    meta: dict = dict(case=args.case, drop_height=args.drop_height,
                      free_fall=free_fall_time(args.drop_height, config.drop.gravity),
                      paper_lead=PAPER_DETECTION_LEAD, paper_impact=PAPER_EXPERIMENT_IMPACT,
                      sensor_note="both sensors read the 1 kHz log: the contact sensor is an "
                                  "ideal foot force switch + latency, the torque sensor the "
                                  "unfiltered deflection torque", grounds=[])
    arrays: dict[str, np.ndarray] = {}
    for label, ground_config in grounds:
        info, data = run_ground(label, ground_config, args)
        meta["grounds"].append(info)
        arrays.update(data)
    meta["elapsed_s"] = time.perf_counter() - start
    paths = dict(npz=out / f"{STEM}.npz", json=out / f"{STEM}.json", csv=out / f"{STEM}.csv")
    atomic_save_npz(paths["npz"], **arrays)
    atomic_write_json(paths["json"], meta)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["ground", "ground_stiffness_N_per_m", "impact_ms", "free_fall_ms",
                     "contact_detection_ms", "torque_detection_ms", "lead_ms",
                     "in_loop_contact_ms", "in_loop_torque_ms", "ground_damping_N_s_per_m",
                     "simulated_peak_grf_N", "touchdown_grf_closed_form_N"])
    for g in meta["grounds"]:
        writer.writerow([g["label"], g["ground_stiffness"]] + [
            f"{1e3 * g[k]:.1f}" for k in ("impact_time", "free_fall_prediction",
                                          "contact_detection", "torque_detection", "lead",
                                          "in_loop_contact", "in_loop_torque")]
            + [g["ground_damping"], f"{g['sampled_peak_grf']:.0f}",
               f"{g['touchdown_grf']:.0f}"])
    writer.writerow([])
    writer.writerow(["ground", "torque_threshold_Nm", "torque_detection_ms", "lead_ms"])
    for g in meta["grounds"]:
        for s in g["sweep"]:
            writer.writerow([s["ground"], s["torque_threshold"],
                             f"{1e3 * s['torque_detection']:.1f}", f"{1e3 * s['lead'] + 0.0:.1f}"])
    atomic_write_text(paths["csv"], buffer.getvalue())
    png, svg = plot(meta, arrays, out)
    paths.update(png=png, svg=svg)
    print(buffer.getvalue(), end="")
    study.print_written(paths)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    run(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
