"""Every figure the suite draws, in one package that reads records only.

The analyses (:mod:`windrower_verify.analysis`) and the reference implementation
(:mod:`windrower_verify.sim`) compute and return frozen records; the modules here draw
them and import matplotlib (inside the drawing functions, so that importing a module of
this package stays cheap).  Every figure is drawn in :func:`.style.context` and written
with :func:`.style.save` (deterministic bytes, written atomically).

Modules
-------
style
    The one style of every figure (fonts, sizes, colours, legend and label placement).
rootlocus
    Root loci in the style of Figs. 5 and 10 (:class:`~windrower_verify.analysis.rootlocus.Locus`).
sweep
    Stability maps (:class:`~windrower_verify.analysis.sweep.SweepResult`).
montecarlo
    The Monte-Carlo campaign (:class:`~windrower_verify.analysis.montecarlo.CampaignResult`).
scenarios
    The reference cascade's scenarios (:class:`~windrower_verify.sim.scenarios.ScenarioResult`).
falsify
    A falsification's search and a replayed counterexample.
step
    A loop's linear step response (the results document's ``figure_data.step``).
"""
