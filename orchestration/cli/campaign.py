"""`forklift-cosim campaign FILE`: run a campaign of scenarios and judge each run (orchestration/campaign/)."""

from __future__ import annotations

import argparse
from pathlib import Path

from forklift_cosim.orchestration.cli.parsing import Subparsers, positive_int
from forklift_cosim.orchestration.cli.run import FMU_DIR_HELP
from forklift_cosim.orchestration.engine.exit_codes import EPILOG_EXIT_CODES


def cmd_campaign(args: argparse.Namespace) -> int:
    # imported here: building the parser for another command (`run`) should not import the campaign package
    from forklift_cosim.orchestration.campaign.runner import list_runs, run_campaign

    if args.list:
        return list_runs(args.file, args.filter or [], args.fmu_dir)
    return run_campaign(args.file, out=args.out, workers=args.workers, dask=args.dask, filters=args.filter or [],
                        resume=args.resume, fmu_dir=args.fmu_dir, plots=not args.no_plots)


CAMPAIGN_EPILOG = f"""\
{EPILOG_EXIT_CODES}

examples:
  forklift-cosim campaign campaigns/smoke.toml
  forklift-cosim campaign campaigns/loads_and_slopes.toml --workers 2 --out runs/loads
  forklift-cosim campaign campaigns/rates.toml --dask local --filter rates.steer_current=20000
  forklift-cosim campaign campaigns/smoke.toml --resume
  forklift-cosim campaign campaigns/smoke.toml --no-plots     the reports without their figures
"""


def add_campaign_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    """Add the `campaign` command to the forklift-cosim command line."""
    parser = subparsers.add_parser(
        "campaign", help="run a campaign of scenarios and judge each run",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=CAMPAIGN_EPILOG,
        description="Expand a campaign file into runs, run each in its own process (locally or on Dask), "
                    "judge them against the criteria, and write summary.csv, summary.json, junit.xml, "
                    "report.html and runs/<id>/{trace.mcap,metrics.json} to DIR.")
    parser.add_argument("file", metavar="FILE", help="campaign file (.toml, format in campaigns/README.md)")
    parser.add_argument("--workers", type=positive_int, metavar="N",
                        help="runs at once (default: the number of CPUs; with --dask local, the cluster's workers)")
    parser.add_argument("--dask", metavar="ADDRESS|local",
                        help="run on a Dask cluster: a scheduler address (tcp://host:8786) or 'local' for a "
                             "LocalCluster")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="output directory (default: the campaign's 'out', or runs/campaigns/<name>)")
    parser.add_argument("--filter", action="append", metavar="TEXT|KEY=VALUE",
                        help="only runs whose id contains TEXT, or whose setting KEY equals VALUE "
                             "(e.g. payload=1500, scenario=paths, seed=2); repeatable, all must match")
    parser.add_argument("--resume", action="store_true",
                        help="run only the runs without a completed metrics.json of the same hash")
    parser.add_argument("--no-plots", action="store_true",
                        help="write report.html (and a study's studies.html) without figures: drawing them is "
                             "most of the reports' time (matplotlib)")
    parser.add_argument("--list", action="store_true", help="print the runs (id, hash, settings) and exit")
    parser.add_argument("--fmu-dir", type=Path, help=FMU_DIR_HELP)
    parser.set_defaults(handler=cmd_campaign)
    return parser

