"""Design-space sweeps: many configurations of one scenario on the batched kernel, in chunks, to Parquet.

Not the saturation sweep (:mod:`smr_viz.sweep`, ``smr-viz saturation-sweep``), which runs one scenario
for a few input bounds. Here a spec (:mod:`.spec`) names axes over any parameter ``--set`` accepts; the
configurations are cut into chunks (:mod:`.chunks`) that local threads or a Dask cluster run
(:mod:`.execute`); finished chunks are kept so that a rerun resumes (:mod:`.store`); the result is one
Parquet row per configuration, which :mod:`.heatmap` draws as a heat map (``smr-viz sweep-plot``). The
command line (``smr-viz sweep``, ``smr-viz sweep-plot``) is in :mod:`smr_viz.cli`.

This file imports nothing: the command line offers the subcommands without loading pyarrow or dask.
"""
