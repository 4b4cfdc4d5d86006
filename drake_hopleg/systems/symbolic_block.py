"""The one way a paper block is built: its equations as one `SymbolicVectorSystem` in a named
`Diagram` that exports the block's named ports.

A `SymbolicVectorSystem` has one vector input and one vector output; the block's named inputs
are multiplexed into it and its output split into the named outputs (C++ `Multiplexer` /
`Demultiplexer`), so a drop steps the block without a Python call and the exported diagram still
shows the block with its port names.  The block's numbers are the law's numeric parameter (one
vector, in the Context): one built diagram serves every trial.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, Multiplexer, SymbolicVectorSystem


class SymbolicBlock(Diagram):
    """A `SymbolicVectorSystem` "law" with named input and output ports.

    Subclasses write their equations with `pydrake.symbolic` and call `_build`.

    The law's parameters in a Context made by `CreateDefaultContext` of the block itself are the
    block's defaults; in a Context made by an enclosing diagram they start as NaN (what
    `SymbolicVectorSystem` declares, and any evaluation then raises), so the owner sets them
    (`set_parameter_vector`, or `set_default_parameters`), as the drop sets every block's for
    every trial.
    """

    def _build(self, law: SymbolicVectorSystem, inputs: Sequence[tuple[str, int]],
               outputs: Sequence[tuple[str, int]], *, default_parameters) -> None:
        """Wraps `law`: `inputs` / `outputs` are (port name, size) in the order of its input
        and output vectors; `default_parameters` is its parameter vector by default."""
        self._default_parameters = np.asarray(default_parameters, dtype=float).copy()
        builder = DiagramBuilder()
        self._law = builder.AddNamedSystem("law", law)
        if len(inputs) == 1:
            builder.ExportInput(law.get_input_port(), inputs[0][0])
        elif inputs:
            mux = builder.AddNamedSystem("inputs", Multiplexer([size for _, size in inputs]))
            builder.Connect(mux.get_output_port(), law.get_input_port())
            for index, (name, _) in enumerate(inputs):
                builder.ExportInput(mux.get_input_port(index), name)
        if len(outputs) == 1:
            builder.ExportOutput(law.get_output_port(), outputs[0][0])
        else:
            split = builder.AddNamedSystem("outputs",
                                           Demultiplexer([size for _, size in outputs]))
            builder.Connect(law.get_output_port(), split.get_input_port())
            for index, (name, _) in enumerate(outputs):
                builder.ExportOutput(split.get_output_port(index), name)
        builder.BuildInto(self)

    def CreateDefaultContext(self):  # noqa: N802 (Drake's name)
        """A Context of this block alone, with its default parameters."""
        context = super().CreateDefaultContext()
        self.set_default_parameters(context)
        return context

    def set_default_parameters(self, root_context) -> None:
        """Sets the block's default parameters (those of the configuration it was built with)
        in the root Context of the diagram holding it: a Context made by an enclosing diagram
        starts with NaN parameters."""
        self.set_parameter_vector(root_context, self._default_parameters)

    def law(self) -> SymbolicVectorSystem:
        """The `SymbolicVectorSystem` holding the block's equations."""
        return self._law

    def set_parameter_vector(self, root_context, vector) -> None:
        """Sets the law's numeric parameter in the root Context of the diagram holding this
        block (or in the block's own Context)."""
        self._law.GetMyMutableContextFromRoot(root_context).get_mutable_numeric_parameter(
            0).SetFromVector(np.asarray(vector, dtype=float))

    def parameter_vector(self, root_context) -> np.ndarray:
        """The law's numeric parameter in `root_context` (a copy)."""
        return self._law.GetMyContextFromRoot(root_context).get_numeric_parameter(
            0).value().copy()
