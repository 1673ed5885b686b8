"""The physics and controllers as scalar code, compiled by numba (plain Python without it).

Modules, each standing only on those before it:

  record     KernelParams: the one typed record of everything the kernels read; option codes
  trig       branch-free sin, cos, atan (fdlibm), so that batched loops vectorize
  dynamics   eq. 31 (corrected) and eq. 20; the energies (eqs. 16, 29); the shaped mass (eq. 10)
  balance    the controlled-Lagrangian law: eqs. 15, 18, 19 (or the LQR baseline)
  posture    the SE(2) logarithmic law and its backstepping: eqs. 21-23, 28
  bounded    the saturation-aware motion layer (docs/bounded.md)
  control    which law runs, how the blocks combine, the bound on the inputs (sec. 5.2), the wheel torques
  metrics    a run's summary (peaks, effort, time at the bound, settling), folded in at every step
  integrate  the fixed-step RK4 (with substeps for a stiff loop), the run's checks, the recorded rows
  batch      many robots at once, vectorized across robots

The record is built from the parameter dataclasses by :func:`smr_viz.model.kernel_params`.
Where the paper is misprinted or ambiguous the reading used is the one recorded in
docs/paper-notes.md; each such place is marked ``READING:``.
"""
