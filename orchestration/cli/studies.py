"""`forklift-cosim studies [FILE]`: run the article's claims as campaigns and write studies.html."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from forklift_cosim.orchestration.cli.parsing import Subparsers, positive_int
from forklift_cosim.orchestration.cli.run import FMU_DIR_HELP
from forklift_cosim.orchestration.engine.exit_codes import EPILOG_EXIT_CODES, ExitCode

EPILOG = f"""\
{EPILOG_EXIT_CODES}

examples:
  forklift-cosim studies --workers 2                      every claim (the shipped studies/all.toml)
  forklift-cosim studies --claim c02_derivative_kick --out runs/c02
  forklift-cosim studies --report-only --out runs/campaigns/studies
  forklift-cosim studies --report-only --out runs/campaigns/studies --envelope runs/envelope
  forklift-cosim studies --write-all all.toml             regenerate all.toml from the claim files
"""


def add_studies_parser(subparsers: Subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "studies", help="run the article's claims as campaigns and write studies.html",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG,
        description="Run a study campaign (default: every claim, the shipped studies/all.toml) and write "
                    "DIR/studies.html: per claim the setup, a figure, the numbers and whether it held.")
    parser.add_argument("file", nargs="?", type=Path, help="a study campaign file (default: the shipped all.toml)")
    parser.add_argument("--claim", metavar="KEY", help="one shipped claim's campaign, e.g. c02_derivative_kick")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output directory (default: runs/campaigns/<name>)")
    parser.add_argument("--workers", type=positive_int, metavar="N", help="runs at once (default: the number of CPUs)")
    parser.add_argument("--fmu-dir", type=Path, help=FMU_DIR_HELP)
    parser.add_argument("--filter", action="append", default=[], metavar="TEXT|KEY=VALUE", help="as for campaign")
    parser.add_argument("--resume", action="store_true", help="as for campaign")
    parser.add_argument("--report-only", action="store_true", help="only write studies.html from --out")
    parser.add_argument("--envelope", type=Path, metavar="DIR",
                        help="the envelope campaign's output, judged on the page too (default: where `forklift-cosim "
                             "campaign envelope` writes, runs/campaigns/envelope)")
    parser.add_argument("--write-all", type=Path, metavar="FILE",
                        help="write all.toml (every claim file combined) to FILE and exit")
    parser.set_defaults(handler=cmd_studies)
    return parser


def cmd_studies(args: argparse.Namespace) -> int:
    from forklift_cosim.orchestration.campaign import studies
    from forklift_cosim.orchestration.campaign.claims import ENVELOPE_CLAIM
    from forklift_cosim.orchestration.campaign.results import SUMMARY_FILE
    from forklift_cosim.orchestration.campaign.runner import run_campaign
    from forklift_cosim.orchestration.campaign.spec import default_out, load_campaign
    from forklift_cosim.orchestration.engine.errors import BadInput

    if args.write_all is not None:
        args.write_all.write_text(studies.combine(studies.claim_files()))
        print(args.write_all)
        return ExitCode.OK
    if args.file is not None and args.claim is not None:
        raise BadInput("studies: give a FILE or --claim, not both")
    file = studies.study_file(args.claim) if args.file is None else args.file
    out = args.out or default_out(load_campaign(file))
    outputs = None
    if args.envelope is not None:
        if not (args.envelope / SUMMARY_FILE).is_file():  # a mistyped folder would show the claim as not run
            raise BadInput(f"studies: --envelope {args.envelope}: no {SUMMARY_FILE} there (`forklift-cosim "
                           f"campaign envelope --out {args.envelope}` writes one)")
        outputs = {**studies.campaign_outputs(), ENVELOPE_CLAIM: args.envelope}
    if args.report_only:
        print(f"studies: {studies.write_studies(Path(out).resolve(), file, outputs)}", file=sys.stderr)
        return ExitCode.OK
    # run_campaign writes studies.html itself, as a study campaign's report
    return ExitCode(run_campaign(file, out=out, workers=args.workers, fmu_dir=args.fmu_dir,
                                 filters=args.filter, resume=args.resume, study_outputs=outputs))
