"""Prognostics: from indicator values to a bearing's health, onset and remaining useful life.

Pure maths (numpy, scipy, stdlib): no IO, no transport, and of the project outside this
package only the health types of :mod:`schemas.health` (the rule :class:`HealthParams`, which
a machine's ``[health]`` section is, and the answer :class:`BearingHealth`, which the tracker
returns). The service layer (:mod:`service.health`) builds the priors from the section and
feeds the trackers window by window.

| module | what it holds |
|---|---|
| ``params`` | frozen prior dataclasses (SI units: seconds); names the rule ``HealthParams`` |
| ``baseline`` | robust learned baseline (median and MAD of log indicators) |
| ``fusion`` | per-indicator deviations and the fused health index |
| ``states`` | the ok / watch / alarm state machine (confirmation, hysteresis) |
| ``life`` | Weibull life prior: remaining life of a bearing that has survived its age |
| ``degradation`` | exponential degradation model with Bayesian updating, time to threshold |
| ``signal_check`` | sensor faults (flatline, clipping, spikes, lost signal) from raw samples |
| ``tracker`` | streaming health of one bearing: baseline, state, onset and RUL per window |
| ``fit`` | priors learned from runs to failure (life, failure level, degradation) |
| ``metrics`` | evaluation: alarm lead, nuisance episodes, RUL percent error, PHM 2012 score |
| ``detectors`` | MCD baseline, Hotelling T^2, CUSUM (docs/health.md; not in the tracker) |
"""
