"""Which unknowns of the robot decide whether it lands safely: Morris screening, then Sobol'.

For each of the paper's two legs (compliant, rigid) and each strategy (``none``: no reflex;
``learned``: the reflex RLPF learned on the *nominal* model, deployed unchanged on every
sampled robot) the model function `LegOutputs` maps one sample of the uncertainty model
(`drake_hopleg.robust.uncertainty`) to three outputs:

- ``tau_max``: tau*, the peak link torque of the drop from the nominal height [N m];
- ``peak_motor_torque``: the peak motor torque N Kt i of that drop, at the link [N m];
- ``max_safe_height``: the largest drop height that is safe (`drake_hopleg.trial.safety`:
  link torque, motor torque, current) with the envelope's drive rule, the current clamp on
  (`drake_hopleg.envelope`), by bracketing and bisection (`drake_hopleg.envelope.search`) at the
  fast fidelity with the final bracket verified at the accurate one.

The drop from the nominal height runs the scenario's drive as configured; the safe-height
search turns the current clamp on (the envelope's drive rule); a search unsafe already at the
bottom of the bracket counts as height_lo, one safe at its top as height_hi (a lower bound).
The drop height offset of the uncertainty model is an error of the height *estimate*: the
robot drops from h + offset while it believes h (and times its reflex for h).  With the learned
strategy the robot lands without a reflex up to the nominal leg's passive safe height h0 and
with the reflex above it, the reflex kept fixed relative to the predicted touchdown, as in the
envelope's layered ``learned`` strategy.

The stage (`run_sensitivity`): Morris screening of every parameter (`SensitivitySettings.
morris_trajectories` trajectories, all three outputs from each trial), then Sobol' first-order
and total indices from Saltelli's designs, the parameters not kept held at their nominal
values: one design for the two torques of the drop (one drop per trial: base size
`sobol_n_drop`, over the `sobol_top` parameters with the largest mu* of either torque) and one
for the max safe height (about a dozen drops per trial: base size `sobol_n_height`, over the
`sobol_top` parameters with the largest mu* of the height).  Every row of a design is one
trial on the executor, stored per chunk (`drake_hopleg.robust.indices.evaluate_design`), so a
run resumes.  Outputs in `out_dir`: ``morris.csv`` / ``morris.md``, ``sobol.csv`` /
``sobol.md`` (with SALib's 95 % bootstrap confidence intervals), ``sensitivity.png`` / ``.svg``
(the total and first-order indices as bars), ``summary.md`` and ``summary.json``
(`drake_hopleg.robust.sensitivity_report`).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.envelope.point import shifted_reflex
from drake_hopleg.envelope.search import max_safe_height, verify_safe_height
from drake_hopleg.landing.reflex import Reflex
from drake_hopleg.robust.indices import (
    evaluate_design,
    morris_design,
    morris_indices,
    sobol_design,
    sobol_indices,
    top_parameters,
)
from drake_hopleg.robust.sensitivity_report import OUTPUTS, write_outputs
from drake_hopleg.robust.uncertainty import UncertaintyModel, load_uncertainty
from drake_hopleg.scenario import FIDELITIES, Scenario, config_to_yaml, load_scenario

__all__ = ["OUTPUTS", "STRATEGIES", "LegOutputs", "SensitivitySettings", "run_sensitivity"]

STRATEGIES = ("none", "learned")
MEASURES = ("all", "drop", "height")
DROP_OUTPUTS = ("tau_max", "peak_motor_torque")


@dataclass(frozen=True)
class SensitivitySettings:
    """How the sensitivity stage samples and measures (stored with every chunk's key).

    Attributes:
        cases: the named scenarios analysed (the paper's two legs).
        strategies: subset of `STRATEGIES`.
        uncertainty: the uncertainty model's name in ``robust/uncertainty.yaml``.
        parameters: the parameters screened (None: all of the model).
        morris_trajectories: Morris trajectories r [-]; (d + 1) r trials per leg and strategy.
        morris_levels: Morris grid levels p [-].
        sobol_top: parameters kept for each Sobol' design [-] (k).
        sobol_n_drop: Saltelli base sample N (power of 2) of the torques' design [-]:
            N (k + 2) trials of one drop per leg and strategy.
        sobol_n_height: Saltelli base sample N (power of 2) of the height's design [-]:
            N (k + 2) safe-height searches per leg and strategy.
        chunk_size: trials per stored chunk [-].
        height_lo: bottom of the safe-height bracket [m].
        height_hi: top of the safe-height bracket [m].
        height_tol: bisection tolerance of the safe height [m].
        post_impact_horizon: simulated time after the predicted touchdown in the search [s].
        search_fidelity: the bisection's fidelity (verified at the scenario's).
        learning_trials: RLPF trials of each learned reflex [-].
    """

    cases: tuple[str, ...] = ("compliant", "rigid")
    strategies: tuple[str, ...] = STRATEGIES
    uncertainty: str = "default"
    parameters: tuple[str, ...] | None = None
    morris_trajectories: int = 8
    morris_levels: int = 4
    sobol_top: int = 4
    sobol_n_drop: int = 128
    sobol_n_height: int = 32
    chunk_size: int = 16
    height_lo: float = 0.0
    height_hi: float = 0.6
    height_tol: float = 0.005
    post_impact_horizon: float = 0.3
    search_fidelity: str = "fast"
    learning_trials: int = 150

    def __post_init__(self) -> None:
        object.__setattr__(self, "cases", tuple(self.cases))
        object.__setattr__(self, "strategies", tuple(self.strategies))
        if self.parameters is not None:
            object.__setattr__(self, "parameters", tuple(self.parameters))
        unknown = [s for s in self.strategies if s not in STRATEGIES]
        if unknown or not self.strategies:
            raise ValueError(f"SensitivitySettings.strategies: {unknown or '(empty)'}; allowed: "
                             f"{', '.join(STRATEGIES)}")
        if not self.cases:
            raise ValueError("SensitivitySettings.cases: give at least one scenario")
        for name, least in (("morris_trajectories", 2), ("morris_levels", 2), ("sobol_top", 1),
                            ("sobol_n_drop", 2), ("sobol_n_height", 2), ("chunk_size", 1),
                            ("learning_trials", 2)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"SensitivitySettings.{name} must be an integer >= {least}, "
                                 f"got {value!r}")
        for name in ("sobol_n_drop", "sobol_n_height"):
            value = getattr(self, name)
            if value & (value - 1):
                raise ValueError(f"SensitivitySettings.{name} must be a power of 2, got {value}")
        if not 0.0 <= self.height_lo < self.height_hi or not self.height_tol > 0.0:
            raise ValueError(f"SensitivitySettings: need 0 <= height_lo < height_hi and "
                             f"height_tol > 0 m, got {self.height_lo}, {self.height_hi}, "
                             f"{self.height_tol}")
        if self.search_fidelity not in FIDELITIES:
            raise ValueError(f"SensitivitySettings.search_fidelity must be one of "
                             f"{', '.join(FIDELITIES)}, got {self.search_fidelity!r}")

    @classmethod
    def quick(cls) -> SensitivitySettings:
        """A smoke test: 3 parameters, 2 trajectories, Sobol' of 2 with N = 4 (torques) and
        N = 2 (height), a 5 cm tolerance up to 0.3 m, a 12-trial reflex."""
        return cls(parameters=("ground.stiffness", "transmission.damping", "drop.drop_height"),
                   morris_trajectories=2, sobol_top=2, sobol_n_drop=4, sobol_n_height=2,
                   chunk_size=8, height_hi=0.3, height_tol=0.05, learning_trials=12)

    def as_dict(self) -> dict[str, Any]:
        return json.loads(json.dumps(dataclasses.asdict(self)))


# ----------------------------------------------------------------------------------------------
# The leg's model function.


def _with_fidelity(config: Scenario, fidelity: str) -> Scenario:
    from drake_hopleg.trial.simulate import with_fidelity

    return with_fidelity(config, fidelity)


class _Simulators:
    """The drops of one model evaluation, counted; every one runs on the process's simulator of
    its structure (`trial.simulate.get_simulator`): a sampled robot's numbers are set in the
    Context (`model.plant_parameters`), so one built diagram serves every sampled robot."""

    def __init__(self) -> None:
        self.drops = 0

    def run(self, config: Scenario):
        from drake_hopleg.trial.simulate import get_simulator

        self.drops += 1
        return get_simulator(config).run(config)


@dataclass(frozen=True)
class LegOutputs:
    """The model function of one leg and strategy: parameter values -> the three `OUTPUTS`.

    Picklable (it runs in worker processes or on Dask workers).

    Attributes:
        config: the case's scenario at the nominal drop height, no reflex.
        model: the uncertain parameters whose values the function receives.
        reflex: the learned reflex (times since release for the nominal height), or None.
        switch_height: the height above which the reflex is used (the nominal leg's passive
            safe height h0) [m].
        settings: the stage's settings (the search bracket, tolerance and fidelity).
        measure: "all" outputs, only the "drop" (the two torques) or only the "height".
    """

    config: Scenario
    model: UncertaintyModel
    reflex: Reflex | None
    switch_height: float
    settings: SensitivitySettings
    measure: str = "all"

    def __post_init__(self) -> None:
        if self.measure not in MEASURES:
            raise ValueError(f"LegOutputs.measure must be one of {', '.join(MEASURES)}, got "
                             f"{self.measure!r}")

    def __call__(self, values: np.ndarray) -> dict[str, float]:
        from drake_hopleg.trial.flight import predicted_touchdown_time
        from drake_hopleg.trial.safety import safety_check

        sims = _Simulators()
        sampled = self.model.apply(self.config, values)
        offset = sampled.drop.drop_height - self.config.drop.drop_height
        out: dict[str, float] = {}
        if self.measure in ("all", "drop"):
            drop = sampled if self.reflex is None else self.reflex.applied_to(sampled)
            metrics = sims.run(drop).metrics
            out.update(tau_max=float(metrics.peak_link_torque),
                       peak_motor_torque=float(metrics.peak_motor_torque_reflected),
                       failed=float(metrics.failed))
        if self.measure == "drop":
            out["drops"] = float(sims.drops)
            return out

        nominal_touchdown = predicted_touchdown_time(self.config)
        relative = None if self.reflex is None else Reflex(
            self.reflex.t1 - nominal_touchdown, self.reflex.t2 - nominal_touchdown,
            self.reflex.theta_r)
        clamped = copy.deepcopy(sampled)
        clamped.controller.current_limit_enabled = True

        def predicate(base: Scenario):
            def is_safe_at(height: float) -> bool:
                believed = copy.deepcopy(base)
                believed.drop.drop_height = height
                trial = copy.deepcopy(base)
                trial.drop.drop_height = max(0.0, height + offset)
                trial.drop.horizon = (predicted_touchdown_time(trial)
                                      + self.settings.post_impact_horizon)
                if relative is not None and height > self.switch_height:
                    reflex = shifted_reflex(relative, predicted_touchdown_time(believed))
                    trial = reflex.applied_to(trial)
                result = sims.run(trial)
                return safety_check(result, result.config).safe
            return is_safe_at

        s = self.settings
        found = max_safe_height(predicate(_with_fidelity(clamped, s.search_fidelity)),
                                lo=s.height_lo, hi=s.height_hi, tol=s.height_tol)
        if s.search_fidelity != clamped.simulation.fidelity:
            found = verify_safe_height(found, predicate(clamped), lo=s.height_lo,
                                       hi=s.height_hi, tol=s.height_tol)
        out["max_safe_height"] = s.height_lo if found.unsafe_at_lo else float(found.height)
        out["safe_at_hi"] = float(found.safe_at_hi)  # the height is then a lower bound
        out["drops"] = float(sims.drops)
        return out


def passive_safe_height(config: Scenario, model: UncertaintyModel,
                        settings: SensitivitySettings) -> float:
    """The nominal leg's safe height without a reflex, current clamp on [m] (the switch height
    of the learned strategy): `model`'s parameters at their nominal values."""
    outputs = LegOutputs(config, model, None, math.inf, settings, measure="height")
    return outputs(model.nominal_values(config))["max_safe_height"]


# ----------------------------------------------------------------------------------------------
# The stage.


def _label(case: str, strategy: str) -> str:
    return f"{case}, {'no reflex' if strategy == 'none' else 'learned reflex'}"


def _identity(function: LegOutputs, design: str, seed: int) -> dict[str, Any]:
    """What a design's outputs depend on, as JSON (the chunks' cache key)."""
    yaml_text = config_to_yaml(function.config)
    return {"function": "drake_hopleg.robust.sensitivity.LegOutputs/1", "design": design,
            "measure": function.measure,
            "seed": seed, "config_sha256": hashlib.sha256(yaml_text.encode()).hexdigest(),
            "model": function.model.table_rows(),
            "reflex": None if function.reflex is None else list(function.reflex.as_tuple()),
            "switch_height": function.switch_height, "settings": function.settings.as_dict()}


def _filled(y: np.ndarray) -> tuple[np.ndarray, int]:
    """Non-finite outputs (a diverged drop) set to the worst finite one; and their count."""
    y = np.asarray(y, dtype=float)
    bad = ~np.isfinite(y)
    if bad.any():
        y = y.copy()
        y[bad] = np.nanmax(np.where(bad, np.nan, y)) if (~bad).any() else 0.0
    return y, int(bad.sum())


def _spread_text(y: np.ndarray, unit: str) -> str:
    lo, mid, hi = np.percentile(y, [5, 50, 95])
    scale, unit_text = (100.0, "cm") if unit == "m" else (1.0, unit)
    return f"median {scale * mid:.3g} {unit_text}, 5-95 % {scale * lo:.3g}-{scale * hi:.3g}"


def run_sensitivity(out_dir: Path, *, quick: bool = False, seed: int = 0,
                    workers: int | None = None, scheduler: str | None = None,
                    progress: bool = True, settings: SensitivitySettings | None = None,
                    fresh: bool = False) -> dict:
    """Morris screening, then Sobol' indices of tau*, the peak motor torque and the max safe
    height over the uncertainty model, for each leg and strategy (module doc).

    Args:
        out_dir: the output folder (tables, figure, summary; ``designs/`` holds the chunks,
            ``reflexes/`` the learned reflexes).
        quick: `SensitivitySettings.quick` (ignored when `settings` is given).
        seed: the seed of the designs, the bootstrap and the reflex learning.
        workers: local worker processes (None: serial, or the cluster's with a scheduler).
        scheduler: None, "local" or a Dask scheduler address
            (`drake_hopleg.learning.make_executor`).
        progress: show progress bars.
        settings: the settings (default: full, or quick).
        fresh: recompute every stored chunk.

    Returns:
        The summary as a dict (also written to ``summary.json``): per leg and strategy the
        nominal outputs, the Morris and Sobol' rows, trials and timings.
    """
    from drake_hopleg.learning.parallel import make_executor

    start = time.perf_counter()
    settings = settings if settings is not None else (
        SensitivitySettings.quick() if quick else SensitivitySettings())
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    full_model = load_uncertainty(settings.uncertainty)
    model = full_model if settings.parameters is None else full_model.subset(settings.parameters)
    sections: list[dict[str, Any]] = []
    for case in settings.cases:
        config = load_scenario(case)
        h0 = passive_safe_height(config, model, settings)
        for strategy in settings.strategies:
            # An executor per leg and strategy (fresh workers per section; a sampled robot no
            # longer builds a diagram of its own, `model.plant_parameters`).
            executor = make_executor(workers, scheduler)
            try:
                reflex = None
                if strategy == "learned":
                    reflex = _learned_reflex(case, config, settings, seed, out_dir, executor,
                                             fresh)
                sections.append(_analyse(case, strategy, config, model, reflex, h0, settings,
                                         seed, out_dir, executor, progress, fresh))
            finally:
                if executor is not None:
                    executor.shutdown()
    summary = {"settings": settings.as_dict(), "seed": seed, "workers": workers,
               "scheduler": scheduler, "uncertainty": model.table_rows(), "sections": sections,
               "elapsed_s": time.perf_counter() - start}
    trials = sum(s["trials_computed"] for s in sections)
    compute_s = sum(s["design_s"] for s in sections)
    summary["trials_computed"] = trials
    summary["trials_per_s"] = trials / compute_s if trials and compute_s > 0 else math.nan
    write_outputs(out_dir, summary)
    return summary


def _learned_reflex(case: str, config: Scenario, settings: SensitivitySettings, seed: int,
                    out_dir: Path, executor, fresh: bool) -> Reflex:
    """The case's reflex learned on the nominal model (`obtain_reflex`), kept in
    ``out_dir/reflexes/`` and read back from there by a resumed run (unless `fresh`)."""
    from drake_hopleg.landing.learn import obtain_reflex

    folder = out_dir / "reflexes"
    learned = obtain_reflex(case, config, reflex_dir=None if fresh else folder,
                            trials=settings.learning_trials, seed=seed, out_dir=folder,
                            executor=executor)
    return learned.reflex


def _analyse(case: str, strategy: str, config: Scenario, model: UncertaintyModel,
             reflex: Reflex | None, h0: float, settings: SensitivitySettings, seed: int,
             out_dir: Path, executor, progress: bool, fresh: bool) -> dict[str, Any]:
    """Morris over `model`, then Sobol' over its top parameters, for one leg and strategy."""
    label = _label(case, strategy)
    store = out_dir / "designs" / f"{case}_{strategy}"
    screen = LegOutputs(config, model, reflex, h0, settings)
    nominal = screen(model.nominal_values(config))
    unit = morris_design(model, trajectories=settings.morris_trajectories,
                         levels=settings.morris_levels, seed=seed)
    morris_run = evaluate_design(screen, model, unit, store=store / "morris",
                                 identity=_identity(screen, "morris", seed),
                                 chunk_size=settings.chunk_size, executor=executor,
                                 progress=progress, label=f"morris {label}", fresh=fresh)
    morris_rows, failed = {}, {}
    for name in OUTPUTS:
        y, failed[name] = _filled(morris_run.outputs[name])
        morris_rows[name] = morris_indices(model, unit, y, levels=settings.morris_levels,
                                           seed=seed, name=f"{label}: {name}")
    count = min(settings.sobol_top, model.dimension)
    sobol_rows, spread, kept, runs = {}, {}, {}, [morris_run]
    for measure, names, n in (("drop", DROP_OUTPUTS, settings.sobol_n_drop),
                              ("height", ("max_safe_height",), settings.sobol_n_height)):
        top = top_parameters([morris_rows[name] for name in names], count)
        sub = model.subset(top)
        function = LegOutputs(config, sub, reflex, h0, settings, measure=measure)
        sobol_unit = sobol_design(sub, n=n, seed=seed)
        run = evaluate_design(function, sub, sobol_unit, store=store / f"sobol_{measure}",
                              identity=_identity(function, f"sobol_{measure}", seed),
                              chunk_size=settings.chunk_size, executor=executor,
                              progress=progress, label=f"sobol {measure} {label}", fresh=fresh)
        runs.append(run)
        for name in names:
            y, bad = _filled(run.outputs[name])
            failed[name] += bad
            sobol_rows[name] = sobol_indices(sub, y, seed=seed, name=f"{label}: {name}")
            spread[name] = _spread_text(y, OUTPUTS[name][1])
            kept[name] = top
    computed = sum(run.computed for run in runs)
    design_s = sum(run.elapsed_s for run in runs)
    return {"case": case, "strategy": strategy, "label": label,
            "reflex": None if reflex is None else list(reflex.as_tuple()),
            "switch_height": h0, "nominal": nominal, "morris": morris_rows,
            "sobol_parameters": kept, "sobol": sobol_rows, "spread": spread,
            "non_finite": failed,
            "failed_drops": int(sum(np.nansum(run.outputs.get("failed", np.zeros(0)))
                                    for run in runs)),
            "safe_at_hi": int(sum(np.nansum(run.outputs.get("safe_at_hi", np.zeros(0)))
                                  for run in runs)),
            "trials": sum(len(run.unit) for run in runs), "trials_computed": computed,
            "drops": float(sum(np.nansum(run.outputs["drops"]) for run in runs)),
            "design_s": design_s,
            "trials_per_s": computed / design_s if computed and design_s > 0 else math.nan}
