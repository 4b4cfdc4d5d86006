"""The stages of `hopleg reproduce`: what each one runs, what it must write, what its cache covers.

A stage is either a study, named by its module (``drake_hopleg.studies.NAME``, run in its own
process as ``python -m MODULE --out DIR [--quick] ...``), or a built-in of
`drake_hopleg.reproduce.builtins` (``playback``, ``diagram``).  The library never imports a
study: a study is found by `importlib.util.find_spec` (or as ``NAME.py`` in a folder given with
``--studies``), hashed by its source file and run as a child process.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drake_hopleg import __version__

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # drake_hopleg/
REPO_DIR = PACKAGE_DIR.parent  # the source checkout (or site-packages in a wheel)
DIAGRAMS_DIR = REPO_DIR / "diagrams"
STUDIES_PACKAGE = "drake_hopleg.studies"
BUILTINS_MODULE = "drake_hopleg.reproduce.builtins"
STAGE_FILE = "stage.json"


@dataclass(frozen=True)
class Stage:
    """One step of the reproduction.

    Attributes:
        name: the stage's name (``--stages``) and the name of its output folder.
        title: one line for the report.
        module: the study's module (``drake_hopleg.studies.NAME``); None for a built-in.
        builtin: the name of a built-in of `drake_hopleg.reproduce.builtins` when module is None.
        quick_args: extra arguments in ``--quick`` mode (``--quick`` itself is added).
        full_args: extra arguments in full mode.
        outputs: glob patterns (relative to the stage folder, recursive with ``**``); each must
            match at least one non-empty file for the stage to count as done.
        after: stages that must finish before this one starts (when they run in the same call).
        reflex_from: a stage whose ``best_reflex*.yaml`` files this one reuses: it gets
            ``--reflex-dir DIR/<that stage>`` (when that folder exists) instead of learning its
            own reflexes, and those files enter its settings hash.
        dirs_from: (option, stage) pairs: the study gets ``option DIR/<stage>`` (when that
            folder exists); that folder's reflex files and ``evidence.json`` enter its settings
            hash.
        takes_workers: the study has a ``--workers N`` option (processes of its own); it gets
            the cores left per running stage, ``max(1, cores // --workers)``.
        weight: rough relative run time; heavier stages start first.
        default: run when ``--stages`` is not given; an opt-in stage (False) runs only when
            named, and the report says how to run it.
        opt_in_note: for an opt-in stage, what it costs (for the report).
        data_dirs: folders of the shipped data (``data/NAME`` of the checkout, or
            ``drake_hopleg/data/NAME`` of a wheel) whose files enter its settings hash.
    """

    name: str
    title: str
    module: str | None = None
    builtin: str | None = None
    quick_args: tuple[str, ...] = ()
    full_args: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ("**/*.png",)
    after: tuple[str, ...] = ()
    reflex_from: str | None = None
    dirs_from: tuple[tuple[str, str], ...] = ()
    takes_workers: bool = False
    weight: float = 1.0
    default: bool = True
    opt_in_note: str = ""
    data_dirs: tuple[str, ...] = ()

    def args(self, quick: bool) -> list[str]:
        """The arguments after ``--out DIR``."""
        return ["--quick", *self.quick_args] if quick else list(self.full_args)

    @property
    def study_name(self) -> str | None:
        """The study's short name (its module's last component, its file name in studies/)."""
        return None if self.module is None else self.module.rsplit(".", 1)[-1]

    @property
    def where(self) -> str:
        """What runs: the study's module or ``built-in NAME``."""
        return self.module if self.module is not None else f"built-in {self.builtin}"


STAGES: tuple[Stage, ...] = (
    Stage("fig3", "Fig. 3: transmissibility, stiffness sweep",
          module="drake_hopleg.studies.fig3_stiffness_transmissibility"),
    Stage("fig4", "Fig. 4: transmissibility, damping sweep",
          module="drake_hopleg.studies.fig4_damping_transmissibility"),
    Stage("spectrum", "Spectrum of the landing impact",
          module="drake_hopleg.studies.impact_spectrum"),
    Stage("leg_transmissibility", "Transmissibility of the leg model (simulated, standing)",
          module="drake_hopleg.studies.leg_transmissibility"),
    Stage("fig7", "Fig. 7: learning convergence (RLPF)",
          module="drake_hopleg.studies.fig7_learning_convergence", takes_workers=True,
          weight=10.0),
    Stage("fig6", "Fig. 6: reflex examples", module="drake_hopleg.studies.fig6_reflex_examples"),
    Stage("fig8_9", "Figs. 8 and 9: landings with and without the learned reflex",
          module="drake_hopleg.studies.fig8_fig9_landings", after=("fig7",), reflex_from="fig7",
          takes_workers=True, weight=2.0),
    Stage("prediction", "Robustness of the reflex to a mispredicted impact time",
          module="drake_hopleg.studies.prediction_robustness", after=("fig7",),
          reflex_from="fig7", takes_workers=True, weight=2.0),
    Stage("detection", "Impact detection", module="drake_hopleg.studies.impact_detection"),
    Stage("delays", "Sensor and actuator delays",
          module="drake_hopleg.studies.sensor_actuator_delays", after=("fig7",),
          reflex_from="fig7", takes_workers=True, weight=2.0),
    Stage("envelope", "Safe-landing envelope", module="drake_hopleg.studies.safe_landing_envelope",
          takes_workers=True, weight=5.0),
    Stage("claims", "The paper's claims, checked", module="drake_hopleg.studies.claims_table",
          outputs=("**/claims.md",), takes_workers=True, weight=3.0),
    Stage("drive", "The drive: motor limits, the drive-protecting objective, the drive rule",
          module="drake_hopleg.studies.drive_limits", outputs=("summary.md", "drive.json"),
          after=("fig7", "claims"), reflex_from="fig7",
          dirs_from=(("--claims-dir", "claims"),), takes_workers=True, weight=1.0),
    Stage("ablation", "What protects the leg: the ablation (passive, position, impedance, "
          "reflexes; both drives)", module="drake_hopleg.studies.protection_ablation",
          outputs=("ablation.json", "ablation.png", "summary.md"), takes_workers=True,
          weight=4.0),
    Stage("reflex_map", "The reflex's mechanism: tau* over the reflex box, the drive at its "
          "clamp", module="drake_hopleg.studies.reflex_map",
          outputs=("reflex_map.json", "reflex_map.png", "summary.md"), takes_workers=True,
          weight=2.0),
    Stage("drive_size", "The drive it takes: the highest safe drop vs the current limit and "
          "the gearbox rating", module="drake_hopleg.studies.drive_size",
          outputs=("drive_size.json", "drive_size.png", "summary.md"), takes_workers=True,
          weight=3.0),
    Stage("playback", "Meshcat playbacks of the drops (HTML)", builtin="playback",
          outputs=("*.html",), after=("fig7", "fig8_9")),
    Stage("diagram", "The drop diagram", builtin="diagram", outputs=("drop_diagram.svg",)),
    Stage("identify", "Identification of the recorded leg: fit, intervals, what it changes",
          module="drake_hopleg.studies.identify_leg",
          outputs=("report.md", "identification.json", "identified.yaml", "overlay_*.png"),
          takes_workers=True, weight=4.0, data_dirs=("measured-drops",)),
    Stage("robust", "Beyond the paper: sensitivity to model uncertainty and a robust reflex",
          module="drake_hopleg.studies.robust_reflex",
          outputs=("summary.md", "robust.json", "sensitivity/summary.md"), takes_workers=True,
          weight=20.0, default=False,
          opt_in_note="opt-in: `hopleg reproduce --stages robust` (or `hopleg robust`); about "
                      "25 min on 2 cores, `--quick` about 1 min"),
)
DEFAULT_STAGES = tuple(stage for stage in STAGES if stage.default)
STAGE_NAMES = tuple(stage.name for stage in STAGES)
STAGE_BY_NAME = {stage.name: stage for stage in STAGES}


def data_dir(name: str) -> Path:
    """A folder of the shipped data: ``data/NAME`` of a source checkout, else the wheel's
    ``drake_hopleg/data/NAME``."""
    checkout = REPO_DIR / "data" / name
    return checkout if checkout.is_dir() else PACKAGE_DIR / "data" / name


def study_file(stage: Stage, studies: Path | None = None) -> Path | None:
    """The source file of a study stage, or None when it does not exist.

    Args:
        stage: a study stage (``stage.module`` is set).
        studies: a folder of study files (``NAME.py``) that replaces the installed
            ``drake_hopleg.studies`` package; None: find the module on the path.
    """
    if stage.module is None:
        raise ValueError(f"stage {stage.name}: a built-in has no study file")
    if studies is not None:
        path = studies / f"{stage.study_name}.py"
        return path if path.is_file() else None
    try:
        spec = importlib.util.find_spec(stage.module)
    except ModuleNotFoundError:  # drake_hopleg.studies itself is absent
        return None
    if spec is None or not spec.origin or not Path(spec.origin).is_file():
        return None
    return Path(spec.origin)


# ----------------------------------------------------------------------------------------------
# Settings hash.


def _sha256_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def reflex_files(out: Path) -> dict[str, Path]:
    """The best reflex per case from earlier fig8_9 / fig7 results: {case: best_reflex*.yaml}.

    A file whose path names a case (e.g. ``fig7/rigid/best_reflex.yaml``) is that case's; a file
    that names none serves every case that has no file of its own.
    """
    from drake_hopleg.scenario import CASES

    found: dict[str, Path] = {}
    generic: Path | None = None
    for stage in ("fig8_9", "fig7"):
        for path in sorted((out / stage).glob("**/best_reflex*.yaml")):
            parts = {p.lower() for p in path.relative_to(out / stage).with_suffix("").parts}
            words = set(re.split(r"[^a-z0-9]+", " ".join(parts)))
            cases = [case for case in CASES if case in words]
            for case in cases:
                found.setdefault(case, path)
            if not cases and generic is None:
                generic = path
    if generic is not None:
        for case in CASES:
            found.setdefault(case, generic)
    return found


def stage_inputs(stage: Stage, out: Path, studies: Path | None = None) -> dict[str, str]:
    """{name: sha256} of every file the stage's results depend on (besides its arguments).

    A study's own source file counts (keyed by its module name), and the reflex files it reuses.
    """
    if stage.module is not None:
        source = study_file(stage, studies)
        if source is None:
            raise FileNotFoundError(f"stage {stage.name}: no module {stage.module}")
        inputs = {stage.module: _sha256_file(source)}
        if stage.reflex_from is not None:
            for path in sorted((out / stage.reflex_from).glob("best_reflex*.yaml")):
                inputs[path.relative_to(out).as_posix()] = _sha256_file(path)
        for name in stage.data_dirs:
            folder = data_dir(name)
            for path in sorted(p for p in folder.glob("*") if p.is_file()):
                inputs[f"data/{name}/{path.name}"] = _sha256_file(path)
        for _option, source in stage.dirs_from:
            for pattern in ("best_reflex*.yaml", "evidence.json"):
                for path in sorted((out / source).glob(pattern)):
                    inputs[path.relative_to(out).as_posix()] = _sha256_file(path)
        return inputs
    if stage.builtin == "playback":
        inputs = {"drake_hopleg/viz/playback.py": _sha256_file(PACKAGE_DIR / "viz" / "playback.py")}
        for case, path in reflex_files(out).items():
            inputs[f"reflex[{case}]:{path.relative_to(out)}"] = _sha256_file(path)
        return inputs
    if stage.builtin == "diagram":
        svg = DIAGRAMS_DIR / "drop_diagram.svg"
        if svg.is_file():
            return {"diagrams/drop_diagram.svg": _sha256_file(svg)}
        return {"drake_hopleg/diagram.py": _sha256_file(PACKAGE_DIR / "diagram.py")}
    raise ValueError(f"stage {stage.name}: neither a study module nor a built-in")


def library_hash() -> str:
    """sha256 over the library's own source (every drake_hopleg/**/*.py and the model files):
    a change of the simulator or of an analysis invalidates every cached stage.  The studies
    (inside the package in a wheel) are not part of it: each stage hashes its own study."""
    from drake_hopleg.model.urdf import model_directory

    studies = PACKAGE_DIR / "studies"
    sources = [p for p in sorted(PACKAGE_DIR.rglob("*.py")) if studies not in p.parents]
    digest = hashlib.sha256()
    for path in sources + sorted(model_directory().glob("*.urdf")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def stage_settings(stage: Stage, *, quick: bool, out: Path,
                   studies: Path | None = None) -> dict[str, Any]:
    """Everything the cache key covers."""
    return dict(stage=stage.name, mode="quick" if quick else "full", args=stage.args(quick),
                package_version=__version__, library=library_hash(),
                inputs=stage_inputs(stage, out, studies))


def settings_hash(settings: dict[str, Any]) -> str:
    """The sha256 of the settings' canonical JSON text."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def output_files(stage: Stage, folder: Path) -> tuple[list[str], list[str]]:
    """(relative files matching the stage's patterns, patterns that matched nothing)."""
    files: set[str] = set()
    unmatched = []
    for pattern in stage.outputs:
        hits = [p for p in folder.glob(pattern) if p.is_file() and p.stat().st_size > 0]
        if not hits:
            unmatched.append(pattern)
        files.update(str(p.relative_to(folder)) for p in hits)
    return sorted(files), unmatched


def read_stage_record(folder: Path) -> dict[str, Any] | None:
    """The stage.json of a stage folder, or None."""
    try:
        return json.loads((folder / STAGE_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
