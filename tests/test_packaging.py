"""The package ships its model, the committed generated files are current, the CLI works."""

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from drake_hopleg.cli.diagram import drop_diagram_dot
from drake_hopleg.model.urdf import leg_urdf
from drake_hopleg.scenario import GroundConfig, LegConfig

ROOT = Path(__file__).resolve().parents[1]


def test_committed_urdf_is_current():
    committed = (ROOT / "urdf" / "hopleg.urdf").read_text(encoding="utf-8")
    assert committed == leg_urdf(LegConfig(), GroundConfig()), (
        "urdf/hopleg.urdf is stale: run `hopleg model`")


def test_committed_diagram_is_current():
    committed = (ROOT / "diagrams" / "drop_diagram.dot").read_text(encoding="utf-8")
    assert committed == drop_diagram_dot(), "diagrams/ is stale: run `hopleg diagram`"
    svg = (ROOT / "diagrams" / "drop_diagram.svg").read_text(encoding="utf-8")
    for name in ("impedance_controller", "dc_motor", "series_elastic_transmission", "reflex",
                 "plant", "ground_reaction_sensor"):
        assert name in svg


def test_diagram_names_every_system():
    from drake_hopleg.diagram import make_drop_diagram
    from drake_hopleg.scenario import Scenario

    diagram, _ = make_drop_diagram(Scenario())
    names = {system.get_name() for system in diagram.GetSystems()}
    assert {"plant", "scene_graph", "reflex", "impedance_controller", "dc_motor",
            "series_elastic_transmission", "ground_reaction_sensor", "drop_recorder"} <= names
    assert not any(name.startswith("drake/") for name in names), names


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The project's wheel, built once for this module's tests."""
    pytest.importorskip("build")
    # Build from a clean copy of the sources, so that setuptools' build/ folder neither litters
    # the checkout nor carries stale modules of an earlier layout into the wheel.
    source = tmp_path_factory.mktemp("source") / "drake_hopleg"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "dist", "results", "*.egg-info", "__pycache__",
        ".pytest_cache", ".ruff_cache"))
    dist = tmp_path_factory.mktemp("dist")
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir",
                    str(dist), str(source)], check=True, capture_output=True)
    return next(dist.glob("drake_hopleg-*.whl"))


def test_wheel_contains_and_loads_the_model(tmp_path, wheel):
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        assert "drake_hopleg/urdf/hopleg.urdf" in names
        assert "drake_hopleg/urdf/package.xml" in names
        assert "drake_hopleg/studies/fig8_fig9_landings.py" in names
        assert "drake_hopleg/scenarios.yaml" in names
        assert "drake_hopleg/data/measured-drops/recordings.yaml" in names
        modules = {n for n in names if n.endswith(".py")}
        sources = {f"drake_hopleg/{p.relative_to(ROOT / 'drake_hopleg').as_posix()}"
                   for p in (ROOT / "drake_hopleg").rglob("*.py")}
        assert {m for m in modules if not m.startswith(("drake_hopleg/urdf/",
                                                       "drake_hopleg/studies/"))} == sources
        archive.extractall(tmp_path / "site")
    # Load the model from the unpacked wheel alone (not from the source tree).
    code = (
        "import drake_hopleg.model.urdf as m; from pydrake.multibody.plant import MultibodyPlant;"
        "from pydrake.multibody.parsing import Parser; d = m.model_directory();"
        "assert 'site' in str(d), d; p = MultibodyPlant(0.0); parser = Parser(p);"
        "m.configure_parser(parser); parser.AddModels(url=m.URDF_URL); p.Finalize();"
        "print(p.num_positions())")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True,
                         capture_output=True, text=True,
                         env={"PYTHONPATH": str(tmp_path / "site"), "PATH": "/usr/bin:/bin"})
    assert out.stdout.strip() == "3"


def _fresh_venv_with(wheel: Path, root: Path) -> Path:
    """A new virtual environment (not the repository's) with the wheel installed; it sees this
    interpreter's site-packages for the dependencies (drake, numpy, ...) through a .pth file,
    after its own, so that drake_hopleg comes from the wheel alone.  Returns its bin/ folder."""
    pytest.importorskip("pip")
    # Without PYTHONPATH: a source tree on it (with its .egg-info) would look installed to pip.
    env = {name: value for name, value in os.environ.items() if name != "PYTHONPATH"}
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True,
                   env=env)
    python = venv / "bin" / "python"
    site_dir = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path("
                               "'purelib'))"], check=True, capture_output=True, text=True,
                              env=env).stdout.strip()
    dependencies = [p for p in sys.path if p.endswith("site-packages") and Path(p).is_dir()]
    (Path(site_dir) / "test_dependencies.pth").write_text("\n".join(dependencies) + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
                    "--no-index", "--quiet", str(wheel)], check=True, capture_output=True,
                   env=env)
    return venv / "bin"


def test_installed_wheel_reproduces_from_outside_the_repository(tmp_path, wheel):
    bin_dir = _fresh_venv_with(wheel, tmp_path)
    work = tmp_path / "elsewhere"  # no source tree here, nor on the path
    work.mkdir()
    env = {"PATH": f"{bin_dir}:/usr/bin:/bin", "HOME": str(tmp_path), "MPLBACKEND": "Agg"}

    def run(*command: str) -> subprocess.CompletedProcess:
        return subprocess.run(command, cwd=work, env=env, capture_output=True, text=True,
                              timeout=600)

    where = run(str(bin_dir / "python"), "-c", "import drake_hopleg, drake_hopleg.studies as s;"
                "print(drake_hopleg.__file__); print(s.__file__)")
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():
        assert Path(line).resolve().is_relative_to(tmp_path / "venv"), line

    done = run(str(bin_dir / "hopleg"), "reproduce", "--quick", "--stages", "fig3,fig4",
               "--out", "report", "--no-progress")
    assert done.returncode == 0, done.stdout + done.stderr
    report = (work / "report" / "report.md").read_text(encoding="utf-8")
    for stage, figure in (("fig3", "fig3_stiffness_transmissibility"),
                          ("fig4", "fig4_damping_transmissibility")):
        assert re.search(rf"^\| \[{stage}\]\(#stage-{stage}\) \| [^|]* \| ok \|", report,
                         flags=re.MULTILINE), stage
        assert f"![{figure}]({stage}/{figure}.png)" in report
        assert (work / "report" / stage / f"{figure}.png").stat().st_size > 10_000
        log = (work / "report" / "logs" / f"{stage}.log").read_text(encoding="utf-8")
        assert f"-m drake_hopleg.studies.{figure} " in log.splitlines()[0]
    assert "`docs/parameters.md`" in report

    # A study's exit code is the process's: 0 on success, main's own code otherwise.
    study = run(str(bin_dir / "python"), "-m", "drake_hopleg.studies.fig4_damping_transmissibility",
                "--quick", "--out", "fig4")
    assert study.returncode == 0, study.stderr
    assert (work / "fig4" / "fig4_damping_transmissibility.png").stat().st_size > 10_000
    refused = run(str(bin_dir / "python"), "-m", "drake_hopleg.studies.safe_landing_envelope",
                  "--plot-only", "--out", "nothing_here")
    assert refused.returncode == 2, refused.stderr
    assert "does not exist" in refused.stderr


def test_cli_drop_writes_results(tmp_path):
    from drake_hopleg.cli import main

    out = tmp_path / "drop"
    assert main(["drop", "--case", "rigid", "--out", str(out), "--reflex", "0.15,0.25,0.2"]) == 0
    for name in ("timeseries.npz", "timeseries.csv", "config.yaml", "metrics.json", "drop.png",
                 "drop.svg"):
        assert (out / name).stat().st_size > 100, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert 100.0 < metrics["peak_link_torque"] < 1000.0
    assert "stiffness: 6000.0" in (out / "config.yaml").read_text()


def test_cli_drop_bad_input_writes_nothing(tmp_path, capsys):
    from drake_hopleg.cli import main

    out = tmp_path / "drop"
    assert main(["drop", "--height", "-0.1", "--out", str(out)]) == 2
    assert "drop.drop_height" in capsys.readouterr().err
    assert not out.exists()
    bad = tmp_path / "bad.yaml"
    bad.write_text("transmission: {stifness: 1.0}\n")
    assert main(["drop", "--config", str(bad), "--out", str(out)]) == 2
    assert "transmission.stifness" in capsys.readouterr().err
    assert main(["drop", "--reflex", "0.2,0.1,0.3", "--out", str(out)]) == 2
    assert "reflex.t2" in capsys.readouterr().err
    assert not out.exists()
