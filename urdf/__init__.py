"""Model resources (URDF, package.xml) of drake_hopleg; shipped in the wheel."""
