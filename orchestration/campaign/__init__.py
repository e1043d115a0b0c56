"""The campaign runner, a one-way pipeline (docs/campaigns.md, "The pipeline"): the file and its
criteria (spec) expand into resolved, hashed runs (expand), each run in a worker process of its
own (supervisor, executors; worker, launcher) whose record (results) is judged (judged) and
reported (report, report_page; the studies: claims, analyses_*, figures, studies), driven by the
runner. The names below are its Python API."""

from forklift_cosim.orchestration.campaign.executors import CampaignProgress, run_dask, run_local
from forklift_cosim.orchestration.campaign.expand import expand, resolve, resolve_all, run_hash, select
from forklift_cosim.orchestration.campaign.runner import list_runs, make_tasks, prepare, run_campaign
from forklift_cosim.orchestration.campaign.spec import (Campaign, Criterion, Run, RunPoint, default_out, judge,
                                                        load_campaign, parse_campaign)
from forklift_cosim.orchestration.campaign.protocol import RunTask
from forklift_cosim.orchestration.campaign.worker import worker_main

__all__ = ["Campaign", "CampaignProgress", "Criterion", "Run", "RunPoint", "RunTask", "default_out",
           "expand", "judge", "list_runs", "load_campaign", "make_tasks", "parse_campaign", "prepare", "resolve",
           "resolve_all", "run_campaign", "run_dask", "run_hash", "run_local", "select", "worker_main"]
