"""coarsegrain package: coarse-grained continuum fields (phi, v, stress, mu, I, ...) from DEM dumps.

Pieces (composed as coordinates x kernel x fields, see docs/coarsegrain.md):
``readers`` (LAMMPS text/gzip/binary/local dumps), ``kernels`` (Gaussian, Lucy, Heaviside),
``geometry`` (profile axis per flow geometry), ``profile`` (deposits and fields), ``averaging``
(time blocks and errors), ``pipeline`` (dumps -> fields.csv/.json), ``cli``.
"""

from .kernels import KERNELS, make_kernel
from .pipeline import coarse_grain, coarse_grain_widths, write_fields
from .readers import DumpError, iter_dump, iter_run_frames

__all__ = ["KERNELS", "DumpError", "coarse_grain", "coarse_grain_widths", "iter_dump",
           "iter_run_frames", "make_kernel", "write_fields"]
