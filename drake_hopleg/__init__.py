"""drake_hopleg: can active impedance protect a robot leg from landing impact?

A Drake model of the compliant hopping leg of Dallali et al. (Humanoids 2014), with the paper's
impedance controller, a learned landing reflex (RLPF), closed-form transmissibility analysis and
the studies that regenerate every figure of the paper.
"""

__version__ = "0.1.0"
