"""The campaign runner: a TOML file (spec) expands into resolved, hashed runs (expand), each run
in a worker process of its own (worker) on local processes or Dask (executors), judged and
reported (runner, report, studies). The names below are its Python API."""

from forklift_cosim.orchestration.campaign.executors import CampaignProgress, run_dask, run_local
from forklift_cosim.orchestration.campaign.expand import expand, resolve, resolve_all, run_hash, select
from forklift_cosim.orchestration.campaign.runner import default_out, list_runs, make_tasks, prepare, run_campaign
from forklift_cosim.orchestration.campaign.spec import (Campaign, Criterion, Run, RunPoint, judge, load_campaign,
                                                        parse_campaign)
from forklift_cosim.orchestration.campaign.protocol import RunTask
from forklift_cosim.orchestration.campaign.worker import worker_main

__all__ = ["Campaign", "CampaignProgress", "Criterion", "Run", "RunPoint", "RunTask", "default_out",
           "expand", "judge", "list_runs", "load_campaign", "make_tasks", "parse_campaign", "prepare", "resolve",
           "resolve_all", "run_campaign", "run_dask", "run_hash", "run_local", "select", "worker_main"]
