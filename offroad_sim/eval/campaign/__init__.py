"""Campaigns: stacks x scenarios x seeds, run in a worker pool (local or Ray), one Parquet row per
episode, resumable. See :mod:`.spec` (the campaign file), :mod:`.runner` and :mod:`offroad_sim.rollout.pool`."""

from offroad_sim.eval.campaign.runner import run_campaign_dir
from offroad_sim.eval.campaign.spec import CampaignSpec, Stack, load_campaign  # Stack: rollout.stack

__all__ = ["CampaignSpec", "Stack", "load_campaign", "run_campaign_dir"]
