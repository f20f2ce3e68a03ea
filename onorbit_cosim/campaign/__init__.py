"""Campaigns: Monte Carlo dispersions and parameter sweeps of a scenario, run on Dask.

``onorbit_cosim.campaign("my-campaign.yaml")`` runs every member on a local Dask cluster
(one worker process per core) or on any Dask cluster (``client=`` / ``scheduler=``), writes
one results folder per run and one metrics table (``metrics.parquet``), and resumes where a
previous call stopped. File format: :mod:`onorbit_cosim.campaign.spec`; seeds and run IDs:
:mod:`onorbit_cosim.campaign.plan`; execution: :mod:`onorbit_cosim.campaign.run`;
statistics: :mod:`onorbit_cosim.campaign.report`.
"""

import sys as _sys
import types as _types

from .plan import RunPlan, plan
from .report import mean_interval, ranking, summarize
from .run import CampaignResult, campaign, close_local_cluster, read_table
from .spec import Campaign, CampaignError, load_campaign


class _CallableModule(_types.ModuleType):
    """``onorbit_cosim.campaign(...)`` runs a campaign, while ``onorbit_cosim.campaign.X``
    stays this package's namespace (the package and the function share one name)."""

    def __call__(self, *args, **kwargs):
        return campaign(*args, **kwargs)


_sys.modules[__name__].__class__ = _CallableModule

__all__ = ["Campaign", "CampaignError", "CampaignResult", "RunPlan", "campaign",
           "close_local_cluster", "load_campaign", "mean_interval", "plan", "ranking",
           "read_table", "summarize"]
