"""The simulator: gearbox physics, dataset synthesis and publishers.

Room map:

===================== =================================================================
``physics``           the paper's 14-DOF gear-shaft-bearing-housing model (pure maths:
                      numpy/scipy/numba only, no IO); ``simulate()`` gives housing
                      accelerations for one operating point (``docs/physics.md``)
``physics_run``       one run of ``physics`` for a named machine (paper-spur, a stage model or
                      the coupled model): the work of ``clearmon physics``
``signature``         the clearance signature table, its reading, paper-spur's sweep and the
                      golden files (``python -m simulator.signature`` regenerates them)
``machine_model``     a machine as physics models: one stage seen from a bearing, the
                      coupled gear train
``machine_signature`` each bearing's signatures of a machine, fitted on those models
``data``              golden files (the stored clearance signatures)
``synth``             run-to-failure dataset synthesis built on the signature
``synth_params``      its settings, the honest variant and the C3 clearance ranges
``evaluate``          Table 11 on a dataset with ground truth
``publisher``         replay / live publishers of records (dataset, recording, physics)
===================== =================================================================

Dependencies point one way: ``physics`` imports nothing of the project; the other rooms may
import ``physics``.
"""
