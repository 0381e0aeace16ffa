"""torchnav: evolving rule-based navigation policies in partially observable grid worlds.

A PyTorch reproduction of Borisyak & Ustyuzhanin, "A genetic algorithm for autonomous navigation in
partially observable domain". ``shared/SPEC.md`` fixes the model; the README records every choice
made where the SPEC is silent.

Glossary of dimensions (used in every docstring of the package)
-----------------------------------------------------------------
``B``      robots / episodes in a batch (each robot lives in its own domain)
``P``      independent gene pools trained side by side
``G``      gene slots per pool (fixed capacity, masked)
``n``      predicates in a predicate set
``A = 3``  actions: ``0 = forward``, ``1 = turn left``, ``2 = turn right``
``H, W``   grid rows and columns (row 0 at the top; the paper's ``(x, y)`` is ``(col, row)``)
``K``      cells in the vision stencil
``T``      time steps

Cells: ``occupied [H, W] bool`` (True = obstacle) for true maps; memory maps are
``[B, H, W] int8`` with ``-1 free / 0 unknown / +1 occupied``. Headings are ``0 = north (row - 1),
1 = east, 2 = south, 3 = west``; a state is ``(row, col, heading)``.

Import direction: domain/io/office -> env -> planning -> predicates -> genes/fusion -> learning ->
logging -> cli.
"""

from torchnav.errors import ConfigError, MapFormatError, TorchnavError
from torchnav.world.domain import Domain

__version__ = "0.1.0"

__all__ = ["ConfigError", "Domain", "MapFormatError", "TorchnavError", "__version__"]
