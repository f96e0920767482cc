"""clearmon: streaming condition monitoring of ball-bearing radial clearance in gearboxes.

This package holds only the command-line front end; the system lives in four packages:

============== ==============================================================
``schemas``    pydantic models and wire formats shared by every process
``service``    the monitor: DSP indicators, windows, Zenoh and MCAP edges
``simulator``  the 14-DOF gearbox physics, dataset synthesis and publishers
``dashboard_api`` the FastAPI service and web dashboard
============== ==============================================================

Modules here:

- ``cli``: the ``clearmon`` entry point; builds the argument parser from ``commands``.
- ``commands``: one module per subcommand (argument parsing only, then a call into the
  package that does the work).
- ``progress``: a dependency-free progress bar for long work (synthesis, replay).
- ``demo``: ``clearmon demo``'s options, setup and orchestration (:func:`~clearmon.demo.run_demo`);
  ``demo_watch`` its child processes and status watch, ``demo_summary`` its end-of-run
  summaries (Table 11, health, alarms and deliveries).
- ``processes``: stopping a child process (a signal, then a kill on timeout), for the demo,
  the tests and the benchmarks.
"""

from schemas.version import software_version

__version__ = software_version()
