"""Robustness to what we do not know about the robot.

- `drake_hopleg.robust.uncertainty`: the uncertainty model, a distribution over the uncertain
  numbers of a `Scenario` (``uncertainty.yaml`` ships the default), sampled from a seed;
- `drake_hopleg.robust.sensitivity`: Morris screening and Sobol' indices (SALib) of the landing
  metrics over that model.
"""
