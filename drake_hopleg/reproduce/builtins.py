"""The built-in stages of `hopleg reproduce`, run in their own process like the studies:

    python -m drake_hopleg.reproduce.builtins playback --out DIR [--quick] [--reflex-file CASE=FILE]
    python -m drake_hopleg.reproduce.builtins diagram --out DIR [--quick]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from drake_hopleg.reproduce.stages import DIAGRAMS_DIR
from drake_hopleg.results import atomic_write_bytes, atomic_write_text


def playback(argv: Sequence[str]) -> int:
    """Writes <case>.html (and <case>_reflex.html when a best reflex is given) into --out."""
    from drake_hopleg.landing.reflex import Reflex
    from drake_hopleg.scenario import load_scenario
    from drake_hopleg.viz.playback import record_drop_html

    parser = argparse.ArgumentParser(prog="reproduce playback")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--reflex-file", action="append", default=[], metavar="CASE=FILE")
    args = parser.parse_args(argv)
    reflexes = dict(item.split("=", 1) for item in args.reflex_file)
    fps = 100.0 if args.quick else 250.0
    for case in ("compliant", "rigid"):
        config = load_scenario(case)
        path = record_drop_html(config, path=args.out / f"{case}.html",
                                label=f"{case}, no reflex", frames_per_second=fps)
        print(f"wrote {path}")
        if case in reflexes:
            source = Path(reflexes[case])
            reflex = Reflex.read(source)
            path = record_drop_html(config, reflex, path=args.out / f"{case}_reflex.html",
                                    label=f"{case}, best reflex ({source.parent.name}/"
                                          f"{source.name})",
                                    frames_per_second=fps)
            print(f"wrote {path}")
    return 0


# The overview of the drop diagram: the paper's four blocks and the plant (bold), the small
# algebraic blocks between them (plain); {system name: caption}.  Pure routing (the selectors) is
# drawn as the edge it routes; SceneGraph and the logger are left out (the full graph has them).
OVERVIEW_BLOCKS = {
    "reflex": "retraction reflex (Fig. 6)",
    "impedance_controller": "impedance controller (Fig. 2)",
    "dc_motor": "DC motor (eq. 3)",
    "series_elastic_transmission": "series-elastic transmission (eq. 2)",
    "plant": "MultibodyPlant: leg on its slider, ground contact",
}
OVERVIEW_HELPERS = {
    "motor_torque": "N K_t i, current limit",
    "transmission_torques": "spring-damper torques (eq. 4)",
    "ground_reaction_sensor": "foot force",
}
OVERVIEW_ROUTING = ("knee_state_selector", "hip_angle_selector", "motor_speed_selector")
# Left to right, the signal path of the paper's Fig. 2; each column holds a block and its helper.
OVERVIEW_COLUMNS = (("reflex",), ("impedance_controller",), ("dc_motor", "motor_torque"),
                    ("series_elastic_transmission", "transmission_torques"),
                    ("plant", "ground_reaction_sensor"))


def overview_dot(drop_diagram) -> str:
    """Graphviz text of a readable overview of `drop_diagram` (`make_drop_diagram`): the blocks
    of OVERVIEW_BLOCKS and OVERVIEW_HELPERS with their named input (left) and output (right)
    ports and every connection between them, a selector's edge labelled with what it selects
    (e.g. plant.state -> knee_state)."""
    import html

    systems = {system.get_name(): system for system in drop_diagram.GetSystems()}
    shown = {name: caption for name, caption in {**OVERVIEW_BLOCKS, **OVERVIEW_HELPERS}.items()
             if name in systems}
    routing = {systems[name]: name.removesuffix("_selector") for name in OVERVIEW_ROUTING
               if name in systems}
    sources = drop_diagram.connection_map()  # (system, input) -> (system, output)
    # The connections between shown blocks, a selector traced back to what it selects:
    # (source, output index, destination, input index, label).
    links = []
    for (dst, i), (src, o) in sources.items():
        label = ""
        if src in routing:
            label = routing[src]
            src, o = sources[(src, src.get_input_port(0).get_index())]
        if dst.get_name() in shown and src.get_name() in shown:
            links.append((src, int(o), dst, int(i), label))
    column = {name: k for k, names in enumerate(OVERVIEW_COLUMNS) for name in names}

    def used(system, outputs: bool) -> list[str]:
        ports = {o if outputs else i for src, o, dst, i, _ in links
                 if (src if outputs else dst) is system}
        get = system.get_output_port if outputs else system.get_input_port
        return [get(k).get_name() for k in sorted(ports)]

    lines = ["digraph drop_overview {",
             "  rankdir=LR; nodesep=0.25; ranksep=0.6; newrank=true;",
             '  node [shape=plaintext, fontname="Helvetica", fontsize=11];',
             '  edge [fontname="Helvetica", fontsize=9, color="#555555"];']
    for name, caption in shown.items():
        system = systems[name]
        bold = name in OVERVIEW_BLOCKS
        inputs = "".join(f'<TR><TD PORT="in_{port}" ALIGN="LEFT">{html.escape(port)}</TD></TR>'
                         for port in used(system, outputs=False)) or "<TR><TD></TD></TR>"
        outputs = "".join(f'<TR><TD PORT="out_{port}" ALIGN="RIGHT">{html.escape(port)}</TD>'
                          f"</TR>" for port in used(system, outputs=True)) or \
            "<TR><TD></TD></TR>"
        title = f"<B>{html.escape(name)}</B>" if bold else html.escape(name)
        colour = "#dbe9f6" if bold else "#f2f2f2"
        lines.append(
            f'  {name} [label=<<TABLE BORDER="{2 if bold else 1}" CELLBORDER="0" '
            f'CELLSPACING="0" BGCOLOR="{colour}"><TR><TD COLSPAN="2">{title}<BR/>'
            f'<FONT POINT-SIZE="9">{html.escape(caption)}</FONT></TD></TR><TR>'
            f'<TD><TABLE BORDER="0" CELLSPACING="0">{inputs}</TABLE></TD>'
            f'<TD><TABLE BORDER="0" CELLSPACING="0">{outputs}</TABLE></TD></TR></TABLE>>];')
    edges = set()
    for src, o, dst, i, label in links:
        out_port = src.get_output_port(o).get_name()
        in_port = dst.get_input_port(i).get_name()
        if not label and out_port != in_port:
            label = out_port
        forward = column.get(src.get_name(), 0) < column.get(dst.get_name(), 0)
        style = [f'label="{label}"'] if label else []
        if not forward:  # feedback: drawn dashed, and it does not set the columns
            style += ["constraint=false", "style=dashed"]
        edges.add(f"  {src.get_name()}:out_{out_port}:e -> {dst.get_name()}:in_{in_port}:w"
                  + (f" [{', '.join(style)}]" if style else "") + ";")
    for names in OVERVIEW_COLUMNS:
        present = [name for name in names if name in shown]
        if len(present) > 1:
            lines.append("  { rank=same; " + "; ".join(present) + "; }")
    lines += sorted(edges)
    lines.append("}")
    return "\n".join(lines) + "\n"


def _render_svg(dot_text: str) -> bytes | None:
    dot = shutil.which("dot")
    if dot is None:
        return None
    return subprocess.run([dot, "-Tsvg"], input=dot_text.encode("utf-8"), capture_output=True,
                          check=True, timeout=120).stdout


def write_overview(out: Path) -> list[Path]:
    """Writes drop_overview.dot and (with Graphviz) drop_overview.svg into `out`."""
    from drake_hopleg.diagram import make_drop_diagram
    from drake_hopleg.scenario import load_scenario

    drop_diagram, _ = make_drop_diagram(load_scenario("compliant"))
    text = overview_dot(drop_diagram)
    written = [out / "drop_overview.dot"]
    atomic_write_text(written[0], text)
    rendered = _render_svg(text)
    if rendered is not None:
        written.append(out / "drop_overview.svg")
        atomic_write_bytes(written[1], rendered)
    return written


def diagram(argv: Sequence[str]) -> int:
    """Writes the overview (`write_overview`) and copies diagrams/drop_diagram.svg (and .dot),
    the full graph; renders that with Graphviz when it is absent."""
    parser = argparse.ArgumentParser(prog="reproduce diagram")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    write_overview(args.out)
    svg = DIAGRAMS_DIR / "drop_diagram.svg"
    if svg.is_file():
        for suffix in (".svg", ".dot"):
            source = svg.with_suffix(suffix)
            if source.is_file():
                shutil.copyfile(source, args.out / source.name)
        atomic_write_text(args.out / "source.md", "Copied from `diagrams/drop_diagram.svg` "
                          "(written by `hopleg diagram`).\n")
        return 0
    from drake_hopleg.diagram import make_drop_diagram
    from drake_hopleg.scenario import load_scenario

    drop_diagram, _ = make_drop_diagram(load_scenario("compliant"))
    dot_text = drop_diagram.GetGraphvizString(max_depth=1)
    atomic_write_text(args.out / "drop_diagram.dot", dot_text)
    dot = shutil.which("dot")
    if dot is None:
        print("diagram: diagrams/drop_diagram.svg is absent and Graphviz `dot` is not installed",
              file=sys.stderr)
        return 1
    rendered = subprocess.run([dot, "-Tsvg"], input=dot_text.encode("utf-8"),
                              capture_output=True, check=True, timeout=120).stdout
    atomic_write_bytes(args.out / "drop_diagram.svg", rendered)
    atomic_write_text(args.out / "source.md", "Rendered by `hopleg reproduce` from "
                      "`GetGraphvizString()` because `diagrams/drop_diagram.svg` is absent "
                      "(run `hopleg diagram` to write it).\n")
    return 0


BUILTINS = {"playback": playback, "diagram": diagram}


def main(argv: Sequence[str] | None = None) -> int:
    """``NAME args...``: runs the built-in stage NAME."""
    name, *rest = list(sys.argv[1:] if argv is None else argv) or [""]
    if name not in BUILTINS:
        print(f"reproduce builtins: unknown built-in {name!r}; known: {', '.join(BUILTINS)}",
              file=sys.stderr)
        return 2
    return BUILTINS[name](rest)


if __name__ == "__main__":
    sys.exit(main())
