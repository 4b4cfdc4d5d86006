"""Figs. 8 and 9: landings of the compliant (Fig. 8) and rigid (Fig. 9) leg, with the best reflex
learned by RLPF and, for contrast, without a reflex.

Each figure has, for both runs: (a) the normalized reflex (the knee reference minus the initial
90 deg, divided by its peak) over the normalized motor and link velocities (each divided by its
largest magnitude), (b) the link torque tau and the motor torque N Kt i with the safe region
(dashed: config.safety.link_torque_limit and N x motor_torque_limit), (c) the normal ground
reaction force as simulated (the 1 ms series), (d) a close-up of the touchdown: the drop
re-simulated over the touchdown window with the plant stepping and the log sampling every 0.1 ms
(`drake_hopleg.claims.evidence.touchdown_close_up`), beside the 1 ms samples and the ground law's
closed-form value at touchdown, D v0 (the force jumps to it the instant the foot lands and
decays within about a millisecond, so no sampled series holds it).  The impact (first
touchdown) is marked.  Every title quotes only what its panel shows.

Per landing, landings.json also holds the foot's traction (`drake_hopleg.trial.metrics.
foot_traction`: the foot's x travel, in contact and in all, the peak tangential force, the peak
|F_t| / (mu F_n) and the time on the friction cone) and the same landing with the foot held
(ground friction HELD_FRICTION: it cannot slide), whose tau* says whether the slip matters.

The reflexes are read from --reflex-dir (best_reflex_compliant.yaml, best_reflex_rigid.yaml,
e.g. written by fig7_learning_convergence) or learned here with RLPF (500 trials; --quick: 24).
The figures keep the paper's unlimited drive (the drive rule,
drake_hopleg.trial.safety.DRIVE_RULE_TEXT); the drive is named in every title and in
landings.json.  The reflexes used are saved as YAML, the time series (NPZ) and metrics
(JSON) before plotting.
"""

from __future__ import annotations

import copy
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_hopleg.claims.evidence import CLOSE_UP_STEP, touchdown_close_up
from drake_hopleg.cli import study
from drake_hopleg.cli.options import learning_trials
from drake_hopleg.landing.reflex import NO_REFLEX, Reflex
from drake_hopleg.results import atomic_save_npz, atomic_write_json
from drake_hopleg.scenario import load_scenario
from drake_hopleg.trial.metrics import metrics_dict
from drake_hopleg.trial.safety import drive_record, motor_limit_at_link
from drake_hopleg.trial.simulate import simulate_drop

FIGURE = {"compliant": 8, "rigid": 9}
RUNS = ("best", "none")
FIELDS = ("time", "reflex", "pulse", "motor_velocity", "knee_velocity", "knee_angle",
          "link_torque", "motor_torque_reflected", "grf_normal", "grf_tangential", "foot_x")
# Does the foot's slip matter?  Each landing is simulated again with this ground friction (the
# largest the scenario allows, 11 times the paper's): the foot cannot slide, and the change of
# tau* is what sliding did to it.
HELD_FRICTION = 10.0


def simulate_case(case: str, config, reflex: Reflex) -> dict:
    """Runs the case with its best reflex and without; returns arrays and metrics."""
    arrays, metrics = {}, {}
    for run, pulse in (("best", reflex), ("none", NO_REFLEX)):
        trial = pulse.applied_to(config)
        result = simulate_drop(trial)
        series = result.series.as_dict()
        for name in FIELDS:
            arrays[f"{case}_{run}_{name}"] = series[name]
        close = touchdown_close_up(trial).series
        arrays[f"{case}_{run}_close_up_time"] = close.time
        arrays[f"{case}_{run}_close_up_grf_normal"] = close.grf_normal
        metrics[run] = metrics_dict(result.metrics)
        metrics[run]["grf"] = grf_record(result.metrics, close.grf_normal)
        held = copy.deepcopy(trial)
        held.ground.friction = HELD_FRICTION
        held_metrics = simulate_drop(held).metrics
        metrics[run]["foot_held"] = metrics_dict(held_metrics) | dict(friction=HELD_FRICTION)
    return dict(arrays=arrays, metrics=metrics)


def grf_record(metrics, close_up_grf: np.ndarray) -> dict:
    """The normal GRF of a run, each value named for what it is [N]."""
    return dict(
        simulated_peak=metrics.sampled_peak_grf,
        simulated_peak_note="peak of the simulated 1 ms series (panel c)",
        close_up_peak=float(np.max(close_up_grf)) if close_up_grf.size else float("nan"),
        close_up_step=CLOSE_UP_STEP,
        close_up_note="peak of the touchdown window re-simulated at close_up_step [s] (panel d)",
        touchdown_closed_form=metrics.touchdown_grf,
        touchdown_note="D v0: the ground law's value the instant the foot lands (closed form, "
                       "not a simulated sample)")


def _normalized(x: np.ndarray) -> np.ndarray:
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    return x / peak if peak > 0 else x


def plot_case(case: str, data: dict, meta: dict, out: Path) -> list[Path]:
    plt = study.pyplot()
    info = meta["cases"][case]
    fig, axes = plt.subplots(4, 2, figsize=(11, 11), sharey="row",
                             gridspec_kw=dict(height_ratios=(1, 1, 1, 0.9)))
    link_limit, motor_limit = info["link_torque_limit"], info["motor_torque_limit_at_link"]
    for col, run in enumerate(RUNS):
        t = data[f"{case}_{run}_time"]
        m = info["metrics"][run]
        impact = m["impact_time"]
        lo, hi = impact - 0.06, min(t[-1], impact + 0.25)
        ax_a, ax_b, ax_c, ax_d = axes[:, col]
        reflex = data[f"{case}_{run}_reflex"]
        ax_a.plot(t, _normalized(reflex), "k-", lw=1.8, label="reflex θ_ref − 90° (norm.)")
        ax_a.plot(t, _normalized(data[f"{case}_{run}_motor_velocity"]), "-", color="tab:green",
                  label="motor velocity (norm.)")
        ax_a.plot(t, _normalized(data[f"{case}_{run}_knee_velocity"]), "-", color="tab:blue",
                  label="link velocity (norm.)")
        ax_b.plot(t, data[f"{case}_{run}_link_torque"], color="tab:blue", label="link torque τ")
        ax_b.plot(t, data[f"{case}_{run}_motor_torque_reflected"], color="tab:green",
                  label="motor torque N Kt i")
        for sign in (1, -1):
            ax_b.axhline(sign * link_limit, color="tab:blue", ls="--", lw=1,
                         label="safe region: link limit" if sign > 0 else None)
            ax_b.axhline(sign * motor_limit, color="tab:green", ls="--", lw=1,
                         label="safe region: N × motor peak" if sign > 0 else None)
        grf = data[f"{case}_{run}_grf_normal"]
        ax_c.plot(t, grf, color="tab:red", label="normal GRF F_z (1 ms samples)")
        for ax in (ax_a, ax_b, ax_c):
            ax.axvline(impact, color="k", ls=":", lw=1)
            ax.grid(alpha=0.3)
            ax.set_xlim(lo, hi)
        # (d) the touchdown at 0.1 ms, in ms after the impact
        forces = m["grf"]
        t_close = 1e3 * (data[f"{case}_{run}_close_up_time"] - impact)
        ax_d.plot(t_close, data[f"{case}_{run}_close_up_grf_normal"], color="tab:red", lw=1.2,
                  label=f"re-simulated at a {1e3 * forces['close_up_step']:g} ms step")
        near = (t >= impact - 0.003) & (t <= impact + 0.015)
        ax_d.plot(1e3 * (t[near] - impact), grf[near], "o", color="tab:red", mfc="none", ms=5,
                  label="the 1 ms samples of panel (c)")
        if forces["touchdown_closed_form"] is not None:
            ax_d.plot([0.0], [forces["touchdown_closed_form"]], "k*", ms=10,
                      label=f"closed form D v0 = {forces['touchdown_closed_form']:.0f} N")
        ax_d.axvline(0.0, color="k", ls=":", lw=1)
        ax_d.set_xlim(-2.0, 15.0)
        ax_d.grid(alpha=0.3)
        ax_d.set_xlabel("time after impact [ms]")
        if run == "best":
            r = info["reflex"]
            head = (f"best reflex: t1 = {1e3 * r['t1']:.0f} ms, t2 = {1e3 * r['t2']:.0f} ms, "
                    f"θr = {r['theta_r']:.2f} rad")
        else:
            head = "no reflex"
        ax_a.set_title(f"{head}\n(a) reflex and velocities", fontsize=9)
        ax_b.set_title(f"(b) torques: τ* = {m['peak_link_torque']:.0f} N m, max |N Kt i| = "
                       f"{m['peak_motor_torque_reflected']:.0f} N m", fontsize=9)
        ax_c.set_title(f"(c) simulated GRF, 1 ms samples: peak {forces['simulated_peak']:.0f} N",
                       fontsize=9)
        ax_d.set_title(f"(d) touchdown close-up: peak {forces['close_up_peak']:.0f} N "
                       f"({1e3 * forces['close_up_step']:g} ms step)"
                       + (f"; D v0 = {forces['touchdown_closed_form']:.0f} N (closed form)"
                          if forces["touchdown_closed_form"] is not None else ""), fontsize=9)
        ax_a.annotate("impact", (impact, 1.02), xytext=(3, 0), textcoords="offset points",
                      fontsize=8)
        ax_c.set_xlabel("time since release [s]")
    axes[0, 0].set_ylabel("(a) normalized [-]")
    axes[1, 0].set_ylabel("(b) torque at the knee [N m]")
    axes[2, 0].set_ylabel("(c) ground reaction force [N]")
    axes[3, 0].set_ylabel("(d) GRF at touchdown [N]")
    axes[0, 0].legend(fontsize=7, loc="lower left")
    axes[1, 0].legend(fontsize=7, loc="lower left")
    axes[2, 0].legend(fontsize=7)
    axes[3, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Fig. {FIGURE[case]}: landing of the {case} leg "
                 f"(Kh = {info['stiffness']:g} N m/rad, Kp = {info['kp']:g} N m/rad, "
                 f"h = {info['drop_height']:g} m)"
                 + (f"\n{info['drive_label']}; the drive-protecting result: the drive stage"
                    if "drive_label" in info else ""))
    return study.finish_figure(fig, out, f"fig{FIGURE[case]}_{case}_landing", dpi=130)


def plot_all(out: Path) -> list[Path]:
    """Remakes the figures from the saved NPZ and JSON."""
    meta = study.read_json(out / "landings.json")
    with np.load(out / "landings.npz") as npz:
        data = {k: npz[k] for k in npz.files}
    paths = []
    for case in meta["cases"]:
        paths += plot_case(case, data, meta, out)
    return paths


def run(argv: Sequence[str] | None = None) -> dict[str, Path]:
    """Parses `argv`, runs the study and writes its results: {name: file written}."""
    parser = study.study_parser(
        __doc__, default_out="results/fig8_fig9",
        quick_help="short mode: few RLPF trials, 0.35 s horizon (smoke test)",
        plot_only="remake the figures from the saved data in --out", cases=True, learning=True)
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="FIELD=VALUE", help="config override for every case, e.g. "
                        "safety.link_torque_limit=100 (repeatable)")
    args = parser.parse_args(argv)
    out = args.out
    if args.plot_only:
        return study.by_name(plot_all(out))
    trials = learning_trials(args)
    arrays: dict[str, np.ndarray] = {}
    meta: dict = dict(trials=trials, seed=args.seed, quick=bool(args.quick), cases={})
    start = time.perf_counter()
    with study.learning_pool(args.workers) as executor:
        for case in args.cases:
            config = load_scenario(case,
                                   overrides=[*args.overrides, *study.quick_overrides(args.quick)])
            reflex = study.study_reflex(args, case, config, trials=trials, executor=executor)
            result = simulate_case(case, config, reflex.reflex)
            arrays.update(result["arrays"])
            meta["cases"][case] = dict(
                reflex=reflex.to_dict(), metrics=result["metrics"],
                stiffness=config.transmission.stiffness,
                kp=config.controller.position_stiffness, kd=config.controller.position_damping,
                drop_height=config.drop.drop_height,
                link_torque_limit=config.safety.link_torque_limit,
                motor_torque_limit_at_link=motor_limit_at_link(config),
                **drive_record(config))
            m = result["metrics"]
            none, best = m["none"]["grf"], m["best"]["grf"]
            for run in RUNS:
                foot, held = m[run], m[run]["foot_held"]
                print(f"  {run}: foot x travel {100 * foot['foot_slip']:.1f} cm, "
                      f"{1e3 * foot['ground_slip']:.1f} mm of it in contact; peak F_t "
                      f"{foot['peak_tangential_grf']:.0f} N, max F_t/(mu F_n) "
                      f"{foot['peak_friction_ratio']:.2f}, on the cone "
                      f"{1e3 * foot['sliding_time']:.0f} ms; foot held (mu {HELD_FRICTION:g}): "
                      f"tau* {held['peak_link_torque']:.1f} N m")
            print(f"{case}: reflex {reflex.reflex.describe()} ({reflex.source}); tau* "
                  f"{m['none']['peak_link_torque']:.1f} -> {m['best']['peak_link_torque']:.1f} "
                  f"N m; GRF simulated peak (1 ms samples) {none['simulated_peak']:.0f} -> "
                  f"{best['simulated_peak']:.0f} N, touchdown close-up "
                  f"({1e3 * CLOSE_UP_STEP:g} ms) {none['close_up_peak']:.0f} -> "
                  f"{best['close_up_peak']:.0f} N, closed-form D v0 "
                  f"{none['touchdown_closed_form']:.0f} -> {best['touchdown_closed_form']:.0f} N")
    meta["elapsed_s"] = time.perf_counter() - start
    paths = dict(npz=out / "landings.npz", json=out / "landings.json")
    atomic_save_npz(paths["npz"], **arrays)
    atomic_write_json(paths["json"], meta)
    for path in plot_all(out):
        paths[path.name] = path
    study.print_written(paths)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the study (options: ``--help``); the exit code, 0 on success."""
    run(argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
