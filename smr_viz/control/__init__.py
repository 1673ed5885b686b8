"""Controller design on the host side: the linearized balance loop, the LQR baseline, the budget of the
saturation-aware layer. The control laws themselves run as compiled code in :mod:`smr_viz.kernels`."""
