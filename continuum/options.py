"""Names and defaults shared by the solvers and the command line, in a module that imports
nothing: ``python -m continuum <subcommand> --help`` and its argument errors build the parsers
from here without importing numpy, scipy or pandas (tests/test_startup_imports.py). Each name is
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
