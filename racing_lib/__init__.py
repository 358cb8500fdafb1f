"""racing_lib: the models and planner of "Local NMPC on Global Optimised Path for
Autonomous Racing" (Kalaria, Maheshwari, Jha, Issar, Chakravarty, Anwar, Tovar).

Modules, one idea each, following the paper's sections:

- :mod:`racing_lib.params`     vehicle, tyre and drafting parameters (SI units, sources)
- :mod:`racing_lib.tire`       load-dependent Pacejka lateral force (Eq. 2)
- :mod:`racing_lib.drafting`   drafting drag factor alpha_cd (Sec. III-C)
- :mod:`racing_lib.vehicle`    dynamic bicycle model with lift and drag (Eq. 1), RK4
- :mod:`racing_lib.track`      tracks: centreline, widths, boundaries, loaders
- :mod:`racing_lib.raceline`   the time-optimal global raceline (Eq. 4), projection P (Eq. 5)
- :mod:`racing_lib.costs`      the NMPC cost terms (Eqs. 6 to 9) and the contouring baseline
- :mod:`racing_lib.nmpc`       the local NMPC (Eq. 10), built once, solved warm-started
- :mod:`racing_lib.tracking`   pure pursuit and a speed controller (the opponents' driver)
- :mod:`racing_lib.overtaking` Algorithm 1: vicinity check, left/right candidates, memory
- :mod:`racing_lib.forecast`   the opponents forecast with their own drivers (ours)
- :mod:`racing_lib.sides`      the racecraft rows: side, follow, terminal set (ours, opt-in)
- :mod:`racing_lib.racecraft`  Algorithm 1 with the racecraft rows (ours, opt-in)
- :mod:`racing_lib.safety`     a check of each plan against the opponents (ours, opt-in)
- :mod:`racing_lib.rti`        the real-time iteration: one QP per control step
- :mod:`racing_lib.simulation` closed-loop laps and the multi-car race
- :mod:`racing_lib.sweep`      seeded scenario sweeps on Dask, stored as they finish
- :mod:`racing_lib.cache`      the on-disk cache of racelines
- :mod:`racing_lib.plotting`   one look for every figure
- :mod:`racing_lib.bench`      solve-time figures of the solver configurations
- :mod:`racing_lib.cli`        the ``racing-lib`` command
"""

from racing_lib.params import DraftingParams, TireParams, VehicleParams, av21

__all__ = ["DraftingParams", "TireParams", "VehicleParams", "av21", "__version__"]
__version__ = "0.1.0"
