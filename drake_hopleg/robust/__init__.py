"""Robustness to what we do not know about the robot.

- `drake_hopleg.robust.uncertainty`: the uncertainty model, a distribution over the uncertain
  numbers of a `Scenario` (``uncertainty.yaml`` ships the default), sampled from a seed;
- `drake_hopleg.robust.indices`: SALib's Morris and Sobol' designs and indices of any model
  function over that model, every trial on an executor, stored per chunk (resumable);
- `drake_hopleg.robust.sensitivity`: the leg's model function and the sensitivity stage
  (`run_sensitivity`), its files written by `drake_hopleg.robust.sensitivity_report`;
- `drake_hopleg.robust.learn`: robust reflex learning (CVaR or the mean of the reward over K
  sampled models per round, common random numbers), Drake-free;
- `drake_hopleg.robust.samples`, `drake_hopleg.robust.drops`: seed streams, per-chunk records,
  and reflexes simulated on one sampled model;
- `drake_hopleg.robust.heldout`, `drake_hopleg.robust.envelope`: the comparison on held-out
  models and the safe height under uncertainty (the height safe with 95 % probability);
- `drake_hopleg.robust.stage`: the whole study (`run_robust_study`, `hopleg robust`, the
  reproduce stage ``robust``); `drake_hopleg.robust.scaling`: trials/s and parallel efficiency.
"""
