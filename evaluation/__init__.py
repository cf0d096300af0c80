"""Evaluation harness: paired episode manifests, a crash-safe results store, parallel runs,
the paper's tables with intervals, ``navkit compare`` and ``make reports``.

Modules: :mod:`~navkit.evaluation.stats` (intervals, paired tests),
:mod:`~navkit.evaluation.manifest`, :mod:`~navkit.evaluation.store`,
:mod:`~navkit.evaluation.provenance`, :mod:`~navkit.evaluation.harness`,
:mod:`~navkit.evaluation.tables`, :mod:`~navkit.evaluation.compare_cli`,
:mod:`~navkit.evaluation.reports`, :mod:`~navkit.evaluation.testing` (fake runners).
"""
