"""Analysis of ensemble stores: lazy dask statistics, reference curves, figures.

    ds = storage.open_results("fig4.zarr")
    summary = statistics.summarize(ds)                 # per case and overall, dask reductions
    curve = reference.full_model_curve(reference.eps_grid_for(summary), reference.store_numerics(ds))
    fig = figures.fig4_h_inf(summary, curve)           # plots take reduced data, return a Figure
    figures.save_figure(fig, "out/fig4")               # out/fig4.png and out/fig4.pdf

``statistics`` and ``profiles`` compute (never plot); ``figures`` plots (never
computes from the store). ``posterior``: the summaries and figures of a posterior store
(``slumpwarp calibrate``), from the arrays that ``calibration.read_posterior`` returns (it does
not import ``calibration``; docs/calibration.md). See docs/analysis.md.

May import ``slumpwarp.core``, ``slumpwarp.theory`` and ``slumpwarp.ensemble``; never ``cli``.
"""
