"""Map merging: Carpin's Hough-spectrum search with evidence, n maps, and its evaluation.

The steps of a pair merge, in the order :func:`collabslam.merge.pair.merge_pair` runs them:

- :mod:`~collabslam.merge.types`      records, enums, SearchConfig, Thresholds
- :mod:`~collabslam.merge.prepare`    class images, crop, resampling, walls, distance fields
- :mod:`~collabslam.merge.frames`     cell-frame transforms <-> world ``T_ab``
- :mod:`~collabslam.merge.hough`      Hough spectra and their correlation
- :mod:`~collabslam.merge.candidates` rotation peaks, coarse translation peaks, rendezvous starts
- :mod:`~collabslam.merge.search`     score tables, pattern search, rotation sweep
- :mod:`~collabslam.merge.evidence`   omega (equation 1), overlap, wall agreement, score
- :mod:`~collabslam.merge.decision`   ranking, margins, the confidence decision
- :mod:`~collabslam.merge.fit`        final least-squares fit
- :mod:`~collabslam.merge.pair`       merge_pair: the orchestrator of the steps above

and around it: :mod:`~collabslam.merge.features` (the m-explore-style ORB baseline),
:mod:`~collabslam.merge.methods` and :mod:`~collabslam.merge.registry` (methods by name),
:mod:`~collabslam.merge.fusion` (n maps, fused grid, overlay),
:mod:`~collabslam.merge.evaluation` (partial-map pairs with known truth, the metric).
"""
