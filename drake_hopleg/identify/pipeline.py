"""The whole identification: read, simulate the nominal model, fit, quantify the uncertainty,
predict, and the record that the report and `identification.json` are written from.

`identify(data_dir, ...)` is the front door of ``hopleg identify``, of the ``identify_leg``
study and of the tests; it returns an `Identification` (the record, the recordings and the
simulated channels for the plots) and writes nothing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drake_hopleg.envelope.point import SweepSettings
from drake_hopleg.identify.fit import Problem, fit
from drake_hopleg.identify.model import (
    DEFAULT_PARAMETERS,
    DropModel,
    from_log,
    to_log,
    weighted_residuals,
)
from drake_hopleg.identify.recordings import CHANNELS, RecordingSet, read_recordings
from drake_hopleg.identify.uncertainty import (
    directions_in_words,
    profile_check,
    uncertainty_of,
)
from drake_hopleg.scenario import Scenario, load_scenario

__all__ = ["CONTACT_FORCE", "Identification", "IdentifySettings", "channel_statistics",
           "identify", "phase_of"]

# A recorded normal force above this is the foot on the plate [N] (5x the plate's noise).
CONTACT_FORCE = 30.0
PHASES = ("flight", "contact", "after")


@dataclass(frozen=True)
class IdentifySettings:
    """How much an identification does.

    Attributes:
        fields: the fitted dotted fields (`DEFAULT_PARAMETERS`).
        max_nfev: least_squares' residual evaluations at most.
        profile: run the profile check of the intervals (2 x fields drop sets).
        samples: parameter draws for the prediction's uncertainty (0: none).
        predict: compute the safe heights at all.
        envelope: the safe-height search's settings.
        seed: of the draws.
    """

    fields: tuple[str, ...] = DEFAULT_PARAMETERS
    max_nfev: int = 60
    profile: bool = True
    samples: int = 12
    predict: bool = True
    envelope: SweepSettings = field(default_factory=SweepSettings)
    seed: int = 0

    @classmethod
    def quick(cls, fields: Sequence[str] = DEFAULT_PARAMETERS) -> IdentifySettings:
        """Smoke-test sizes: a few iterations, no profile, 2 draws, the quick envelope."""
        return cls(fields=tuple(fields), max_nfev=4, profile=False, samples=2,
                   envelope=SweepSettings.quick())


@dataclass
class Identification:
    """An identification's record (`record`, JSON-ready), its recordings and the simulated
    channels of every drop with the nominal and the identified parameters."""

    record: dict[str, Any]
    recordings: RecordingSet
    nominal_sims: list
    identified_sims: list
    identified: Scenario


def phase_of(recording) -> np.ndarray:
    """0 flight (before the first contact), 1 contact (recorded F_z > CONTACT_FORCE), 2 the
    airborne rest after the first contact, per sample."""
    contact = recording.columns["grf_n"] > CONTACT_FORCE
    phase = np.where(contact, 1, 0)
    if contact.any():
        first = int(np.argmax(contact))
        phase[first:][~contact[first:]] = 2
    return phase


def channel_statistics(recordings: RecordingSet, sims: Sequence[dict | None]
                       ) -> dict[str, dict[str, Any]]:
    """Per recording and channel: RMS residual [unit], its ratio to sigma, and the ratio per
    phase (flight, contact, after); and the recorded and simulated tau* (max |torque sensor|
    at the samples) [N m]."""
    out: dict[str, dict[str, Any]] = {}
    for recording, sim in zip(recordings.recordings, sims, strict=True):
        row: dict[str, Any] = {}
        phase = phase_of(recording)
        for column in CHANNELS:
            if sim is None:
                row[column] = None
                continue
            error = sim[column] - recording.columns[column]
            sigma = recordings.sigma(column)
            rms = float(np.sqrt(np.mean(error ** 2)))
            entry = {"rms": rms, "sigma": sigma or None,
                     "rms_over_sigma": rms / sigma if sigma > 0 else None}
            for k, name in enumerate(PHASES):
                part = error[phase == k]
                entry[f"rms_over_sigma_{name}"] = (
                    float(np.sqrt(np.mean(part ** 2))) / sigma
                    if part.size and sigma > 0 else None)
            row[column] = entry
        recorded = float(np.max(np.abs(recording.columns["torque_sensor"])))
        simulated = None if sim is None else float(np.max(np.abs(sim["torque_sensor"])))
        row["tau_star"] = {
            "recorded": recorded, "simulated": simulated,
            "relative_error": None if simulated is None else simulated / recorded - 1.0,
            "simulated_peak_link_torque": None if sim is None else float(
                sim["peak_link_torque"][0])}
        out[recording.name] = row
    return out


def _structure(stats: dict[str, dict[str, Any]], channels: Sequence[str]) -> list[dict]:
    """The channels whose identified residual stays above twice their noise in some
    recording, with the phase where it is largest."""
    found = []
    for column in channels:
        ratios = {name: row[column]["rms_over_sigma"] for name, row in stats.items()
                  if row.get(column) and row[column]["rms_over_sigma"] is not None}
        if not ratios or max(ratios.values()) <= 2.0:
            continue
        worst = max(ratios, key=ratios.get)
        phases = {p: stats[worst][column][f"rms_over_sigma_{p}"] for p in PHASES}
        phase = max((p for p in phases if phases[p] is not None), key=lambda p: phases[p])
        found.append({"channel": column, "worst_recording": worst,
                      "rms_over_sigma": ratios[worst], "phase": phase,
                      "rms_over_sigma_by_phase": phases})
    return found


def disagreements(result, recordings: RecordingSet, channels: Sequence[str]) -> list[dict]:
    """Where the recordings pull a parameter apart: per fitted field and recording, the
    Gauss-Newton step that recording alone asks for (log units, from the estimate's Jacobian)
    and the share of that recording's cost it would remove.  A field that one recording wants
    up and another down, each with a sizeable share, is one no constant value serves: the
    model's structure, not its numbers."""
    size = len(channels) * np.array([r.time.size for r in recordings.recordings])
    edges = np.concatenate([[0], np.cumsum(size)])
    J, r = result.jacobian, result.residuals
    rows = []
    for j, name in enumerate(result.fields):
        per = {}
        for k, recording in enumerate(recordings.recordings):
            part = slice(int(edges[k]), int(edges[k + 1]))
            g, h = float(J[part, j] @ r[part]), float(J[part, j] @ J[part, j])
            cost = 0.5 * float(r[part] @ r[part])
            per[recording.name] = {"step_log": -g / h if h > 0 else 0.0,
                                   "cost_share": (g * g / (2 * h)) / cost if h > 0 and cost > 0
                                   else 0.0}
        up = [n for n, v in per.items() if v["step_log"] > 0 and v["cost_share"] > 0.05]
        down = [n for n, v in per.items() if v["step_log"] < 0 and v["cost_share"] > 0.05]
        rows.append({"field": name, "recordings": per, "conflict": bool(up and down),
                     "up": up, "down": down})
    return rows


def identify(data_dir: str | Path, *, case: str | None = None,
             settings: IdentifySettings = IdentifySettings(),
             executor: Executor | None = None) -> Identification:
    """Identifies the leg of the recordings in `data_dir` (module doc)."""
    start = time.perf_counter()
    recordings = read_recordings(data_dir)
    base = recordings.scenario() if case is None else load_scenario(case, overrides=[
        "controller.current_limit_enabled="
        f"{str(recordings.current_limit_enabled).lower()}"])
    model = DropModel.from_recordings(recordings, settings.fields, base=base)
    channels = recordings.fit_channels()
    problem = Problem(recordings, model, channels, executor)
    nominal_values = model.nominal()
    x_nominal = to_log(nominal_values)
    nominal_sims = problem.simulate([x_nominal])[0]
    r_nominal = weighted_residuals(recordings, nominal_sims, channels)
    result = fit(problem, x_nominal, max_nfev=settings.max_nfev)
    fit_seconds = result.elapsed_s
    u = uncertainty_of(result)
    identified_sims = problem.simulate([result.x])[0]
    profile = profile_check(problem, result, u) if settings.profile else []
    identification_seconds = time.perf_counter() - start
    low, high = u.interval()
    identified = model.scenario(result.values)
    parameters = {}
    for j, name in enumerate(model.fields):
        parameters[name] = {
            "nominal": float(nominal_values[j]), "estimate": float(result.values[j]),
            "interval_95": [float(low[j]), float(high[j])],
            "relative_sigma": float(u.sigma_log[j]),
            "change": float(result.values[j] / nominal_values[j] - 1.0)}
    nominal_stats = channel_statistics(recordings, nominal_sims)
    identified_stats = channel_statistics(recordings, identified_sims)
    record: dict[str, Any] = {
        "format": 1,
        "data_dir": str(Path(data_dir)),
        "case": base and (case or recordings.case),
        "drive": "current-limited" if recordings.current_limit_enabled else "voltage-limited",
        "fields": list(model.fields),
        "channels": list(channels),
        "noise": {c: recordings.sigma(c) for c in CHANNELS if recordings.sigma(c) > 0},
        "quantization": dict(recordings.quantization),
        "parameters": parameters,
        "correlation": {a: {b: float(u.correlation[i, j]) for j, b in enumerate(model.fields)}
                        for i, a in enumerate(model.fields)},
        "singular_values": [float(s) for s in u.singular_values],
        "poorly_informed": directions_in_words(u),
        "profile_check": profile,
        "fit": {"cost_nominal": 0.5 * float(r_nominal @ r_nominal), "cost": result.cost,
                "samples": int(result.residuals.size),
                "chi2_per_dof": u.chi2_per_dof, "covariance_scale": u.scale,
                "nfev": result.nfev, "njev": result.njev, "simulations": problem.simulations,
                "status": result.status, "message": result.message,
                "fit_seconds": fit_seconds,
                "identification_seconds": identification_seconds},
        "residuals": {"nominal": nominal_stats, "identified": identified_stats},
        "model_structure": _structure(identified_stats, channels),
        "disagreements": disagreements(result, recordings, channels),
    }
    if settings.predict:
        from drake_hopleg.identify.predict import predict_safe_heights

        t0 = time.perf_counter()
        samples = u.sample(settings.samples, seed=settings.seed) if settings.samples else \
            np.zeros((0, len(model.fields)))
        samples = np.clip(samples, *[from_log(b) for b in model.bounds()])
        record["prediction"] = predict_safe_heights(
            model.scenario(nominal_values), identified, model.fields, samples,
            settings=settings.envelope, executor=executor)
        record["prediction"]["seconds"] = time.perf_counter() - t0
    record["seconds"] = time.perf_counter() - start
    return Identification(record, recordings, nominal_sims, identified_sims, identified)


def finite_or_none(value: float) -> float | None:
    return value if isinstance(value, float) and math.isfinite(value) else None
