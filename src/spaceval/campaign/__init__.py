"""Soundness campaigns: how often is the underwater verdict right? (``spaceval campaign``; docs/campaigns.md)

* :mod:`~spaceval.campaign.sampling` — :class:`CampaignOptions` and the scenario of run ``i``, drawn from a seed
  derived from (campaign seed, i) alone;
* :mod:`~spaceval.campaign.execute` — one run on both robots through the stage API (``underwater_scenario`` /
  ``space_scenario`` + ``fly`` + ``judge``) -> one flat table row (errors recorded, never raised);
* :mod:`~spaceval.campaign.store` — the campaign directory: manifest, one atomically written row per run,
  ``runs.parquet``, resume;
* :mod:`~spaceval.campaign.summary` — confusion matrix, false-evidence and miss rates with Clopper–Pearson
  intervals, fault detection, figures, ``index.html``;
* :mod:`~spaceval.campaign.fault_match` — faults of equal difficulty by α under the fault;
* :mod:`~spaceval.campaign.misses` — the misses broken down by cause;
* :mod:`~spaceval.campaign.cluster` — an existing Dask cluster checked before any run (reachable, the same
  spaceval on the scheduler and every worker, workers connected);
* :mod:`~spaceval.campaign.driver` — :func:`run_campaign` on Dask distributed (a LocalCluster or a scheduler's
  address) and :func:`rerun` (one run's full report).
"""
