"""forcealign: find a screw by feel.

Layers import downward only:
geometry, models -> sim, control -> data -> learn -> fasten, evaluate -> cli, reports.
"""

__version__ = "0.1.0"
