"""Robustness campaigns: grids of closed loops over model mismatch, payloads, wind, noise and rotor faults,
run on Dask with common random numbers, content-addressed run ids, resumable output and a statistical
report (see ``docs/campaigns.md``)."""

from aeromanip.campaigns.execute import ERROR, REFUSED, CampaignOptions, CampaignResult, run_campaign
from aeromanip.campaigns.grid import RunSpec, expand
from aeromanip.campaigns.spec import Axis, CampaignSpec, campaign_from_dict, load_campaign

__all__ = [
    "Axis",
    "CampaignSpec",
    "CampaignOptions",
    "CampaignResult",
    "RunSpec",
    "ERROR",
    "REFUSED",
    "campaign_from_dict",
    "expand",
    "load_campaign",
    "run_campaign",
]
