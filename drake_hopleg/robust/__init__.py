"""Robustness to what we do not know about the robot.

- `drake_hopleg.robust.uncertainty`: the uncertainty model, a distribution over the uncertain
  numbers of a `Scenario` (``uncertainty.yaml`` ships the default), sampled from a seed;
- `drake_hopleg.robust.indices`: SALib's Morris and Sobol' designs and indices of any model
  function over that model, every trial on an executor, stored per chunk (resumable);
- `drake_hopleg.robust.sensitivity`: the leg's model function and the sensitivity stage
  (`run_sensitivity`), its files written by `drake_hopleg.robust.sensitivity_report`.
"""
