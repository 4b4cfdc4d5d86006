"""Identification from recorded drop tests: make the model agree with a real leg.

A user with a real leg has recordings of drop tests, not parameters.  ``hopleg identify
DATA_DIR`` reads them (`recordings`: the folder format and its checks), simulates every
recorded drop with the model under the same height, reflex, gains and drive (`model`: the
residual model, one picklable value whose drops run on any executor of `learning.parallel`),
fits the uncertain parameters by weighted least squares over every recorded channel (`fit`:
``scipy.optimize.least_squares``, weights 1/sigma^2 from the stated sensor noise and the
encoders' quantization q^2/12, the Jacobian's columns simulated in parallel), gives the
Gauss-Newton covariance with a profile check, the correlations and the directions the data
cannot pin down (`uncertainty`), predicts the highest safe drop of the identified and of the
nominal leg with and without the learned reflex (`predict`, the envelope's search), and writes
identified.yaml, identification.json and report.md (`report`).  `synthetic` makes recordings
of a known scenario with the stated noise, for validation; `pipeline.identify` is the one front
door.

The default parameters (`model.DEFAULT_PARAMETERS`) are the uncertain numbers the recorded
channels respond to: the ground's stiffness, damping and friction (the force plate's normal
and tangential force, the touchdown spike D v and the slip), the transmission's stiffness and
damping (the torque sensor against the motor encoder), the rotor's damping (the current in
flight and at the reflex's edges), and the knee's and hip's joint damping (the encoders after
the landing).

The slider's damping is left out: fitted together with the other eight on the shipped
recordings, its estimate and the hip's are correlated -1.00 (the data see only their
combination: both set how far the passive hip swings while the slider's drag slows the fall),
so one of the two must be fixed, and the slider's rail drag is the one a user can measure on
the bench.  Inertias, centres of mass, the reflex filter, the rotor inertia and the winding
inductance were screened too (a score test at the estimate: each would remove at most 3 % of
the remaining cost) and are left at their nominal values.
"""
