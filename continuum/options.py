"""Names and defaults shared by the solvers and the command line, in a module that imports
nothing: ``python -m continuum <subcommand> --help`` and its argument errors build the parsers
from here without importing numpy, scipy or pandas (tests/test_cli_startup.py). Each name is
defined here once and imported by the module that uses it (:mod:`continuum.steady`,
:mod:`continuum.dynamic`, :mod:`continuum.calibration`), which re-exports it."""

MODELS = ("nonlocal", "local", "plasticity")  # steady models (continuum.steady.solve)
DEFAULT_NODES = 1001  # grid nodes of a steady or dynamic solution
FORMS = ("kh2015", "steady_ngf")  # forms of the dynamic fluidity (continuum.dynamic)

# calibration (continuum.calibration): each law's parameters, the --fix keys beside them (A:
# measured by the nonlocal step) and the ways A is measured
LAWS: dict[str, tuple[str, ...]] = {"linear": ("mu_s", "b"), "jop": ("mu_s", "mu_2", "I_0")}
NOT_FITTED = ("A",)
METHODS = ("direct", "inverse", "both")
DEFAULT_LAW = "linear"  # calibrate(law), --law
DEFAULT_METHOD = "both"  # calibrate(method), --method
DEFAULT_FORM = "kh2015"  # the dynamic fluidity's form (continuum.dynamic), evolve's --form

# calibration defaults, each written here once and used by the library and by `calibrate`'s
# options (tests/test_continuum_options.py checks the parsers against the library)
BULK_WALL_MARGIN = 5.0  # calibrate(wall_margin), --wall-margin: the local law's bulk (grain d)
XI_WINDOW = 3.0  # DirectOptions.window, --xi-window: half-width of a local fit (kernel widths)
XI_WALL_MARGIN = 2.0  # DirectOptions/InverseOptions.wall_margin, --xi-wall-margin (kernel widths)
XI_SIGNIFICANCE = 2.0  # DirectOptions.z, --xi-significance (standard errors)
XI_KERNEL_CORRECTION = True  # DirectOptions.kernel_correction, --no-xi-kernel-correction
XI_NOISE_REPLICAS = 32  # DirectOptions.noise_replicas, --xi-noise-replicas (0: no noise-bias step)
A_BOUNDS = (0.02, 3.0)  # InverseOptions.A_bounds, --A-bounds: the inverse fit's search interval
RATE_FLOOR = 1.0  # InverseOptions.rate_floor, --rate-floor (median shear-rate errors)
INVERSE_DRIVE = "fitted"  # InverseOptions.drive, --inverse-drive (one of __main__.INVERSE_DRIVES)

# the dynamic fluidity's relaxation (continuum.dynamic.relax; evolve's --t0, --dt, --growth, --tol,
# --max-steps)
RELAX_T0 = 1.0  # the model's time scale t0
RELAX_DT = 1e-2  # first time step (units of t0)
RELAX_GROWTH = 1.5  # step growth factor
RELAX_TOL = 1e-13  # steady residual tolerance
RELAX_MAX_STEPS = 2000

HSTOP_NODES = 401  # grid nodes of the stopping-height eigenproblem (continuum.hstop, hstop)
