"""Export a tuned fuzzy controller to the text formats fuzzy toolboxes read (SPEC §8).

* :func:`to_fis` / :func:`write_fis`: MATLAB Fuzzy Logic Toolbox ``.fis`` (Sugeno).
* :func:`to_fcl` / :func:`write_fcl`: IEC 61131-7 FCL, fuzzylite dialect (Gaussian terms).

Both export the function ``G · y`` of the raw inputs (input scaling and output gain folded
into the sets): the thesis-convention force of a ``sign="thesis"`` controller, whose SPEC
force is ``u = −G · y``. See :mod:`suspjax.export.fis` for ranges, saturation and how
readers (MATLAB, fuzzylite, fuzzylab) differ.
"""

from suspjax.export.fcl import to_fcl, write_fcl
from suspjax.export.fis import ExportedInput, ExportedSystem, exported_system, to_fis, write_fis

__all__ = [
    "ExportedInput",
    "ExportedSystem",
    "exported_system",
    "to_fcl",
    "to_fis",
    "write_fcl",
    "write_fis",
]
