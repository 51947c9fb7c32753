"""The twin learns its machine: identification, online estimation, adaptive control
(docs/learning.md). Pure NumPy and SciPy, no transport, no files:

- :mod:`twin.learn.regressor`: the equations of motion linear in the parameters, per sample
  and integrated over sampling periods (momentum form);
- :mod:`twin.learn.data`: a run's periods from the recorded state or from the board's counts;
- :mod:`twin.learn.batch`: least squares on a whole run, what it refuses, standard errors;
- :mod:`twin.learn.rls`: recursive least squares with forgetting, the twin-vs-machine residual;
- :mod:`twin.learn.adaptive`: the resolved acceleration controller on the online estimate;
- :mod:`twin.learn.report`: nominal, matched and adaptive control of one machine compared.

It sits above the hardware layer (the board's model turns counts and voltages into rates and
torques) and below the server, which runs the online estimator.
"""
