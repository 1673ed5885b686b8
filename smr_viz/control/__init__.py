"""Controllers: CL balance (eqs. 15, 18, 19), SE(2) posture (eqs. 21-22, 28), bounded inputs."""

# kernels imports control.bounded at its end (the saturation-aware hook of kernels.control),
# and bounded uses the kernels: importing kernels first keeps that cycle in the one order
# that works, whichever module a user imports first.
from .. import kernels as _kernels  # noqa: F401
