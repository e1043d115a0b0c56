"""The campaign as a one-way pipeline (issue 26, step 2): spec (the file, its criteria and their
judging) -> expansion -> execution -> results -> reports and studies, driven by the runner. Every
module of orchestration/campaign/ imports, wherever the import stands (inside functions too), only
modules of its own stage or of earlier ones; and within execution the campaign's side (supervisor,
executors) and the worker processes' side (worker, launcher) import nothing of each other: they
share protocol.py and results.py. (test_layers.py checks the layers around the campaign and loops.)
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

CAMPAIGN = Path(__file__).resolve().parents[2] / "orchestration" / "campaign"
PACKAGE = "forklift_cosim.orchestration.campaign"
# In order; each stage may import its own modules and those of the stages before it.
PIPELINE: tuple[tuple[str, frozenset[str]], ...] = (
    ("spec", frozenset({"spec"})),
    ("expansion", frozenset({"expand"})),
    ("what execution hands on: tasks and run records", frozenset({"protocol", "results"})),
    ("execution", frozenset({"capacity", "worker", "launcher", "supervisor", "executors"})),
    ("results, judged", frozenset({"judged"})),
    ("reports and studies", frozenset({"report_page", "report", "analysis", "analyses_loops", "analyses_trackers",
                                       "figures", "claims", "studies"})),
    ("the runner", frozenset({"runner"})),
)
WORKER_SIDE = frozenset({"worker", "launcher"})
CAMPAIGN_SIDE = frozenset({"supervisor", "executors"})
STAGE = {module: i for i, (_, modules) in enumerate(PIPELINE) for module in modules}


@functools.cache  # each module is parsed once: the checks below read it several times
def _nodes(source: str) -> tuple[ast.AST, ...]:
    return tuple(ast.walk(ast.parse(source)))


def campaign_imports(source: str) -> set[str]:
    """The campaign modules a module's import statements name (absolute or relative, at any depth)."""
    found = set()
    for node in _nodes(source):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: within orchestration/campaign
                base = f"{PACKAGE}.{base}" if base else PACKAGE
            names = [base] + [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        found |= {name[len(PACKAGE) + 1:].split(".")[0] for name in names if name.startswith(PACKAGE + ".")}
    return found & set(STAGE)


MODULES = sorted(path.stem for path in CAMPAIGN.glob("*.py") if path.stem != "__init__")


def test_every_module_of_the_campaign_has_its_stage():
    assert [m for m in MODULES if m not in STAGE] == [] and [m for m in STAGE if m not in MODULES] == []


# One test per check over all modules, naming every offender (a case per module repeated pytest's
# per-test work on one path, as in test_layers.py).
def test_a_stage_imports_only_itself_and_the_stages_before_it():
    failures = []
    for module in MODULES:
        later = {name for name in campaign_imports((CAMPAIGN / f"{module}.py").read_text())
                 if STAGE[name] > STAGE[module]}
        if later:
            failures.append(f"{module} ({PIPELINE[STAGE[module]][0]}) imports a later stage: " + ", ".join(
                f"{name} ({PIPELINE[STAGE[name]][0]})" for name in sorted(later)))
    assert not failures, "\n".join(failures)


def test_the_parents_and_the_childs_sides_of_execution_stand_apart():
    failures = []
    for module in sorted(WORKER_SIDE | CAMPAIGN_SIDE):
        other = CAMPAIGN_SIDE if module in WORKER_SIDE else WORKER_SIDE
        if crossing := campaign_imports((CAMPAIGN / f"{module}.py").read_text()) & other:
            failures.append(f"{module} imports the other side of execution: {', '.join(sorted(crossing))}")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("source, found", [
    ("from forklift_cosim.orchestration.campaign.report import write_reports", {"report"}),
    ("def f():\n    from .studies import write_if_study", {"studies"}),
    ("from . import supervisor", {"supervisor"}),
    ("import forklift_cosim.orchestration.campaign.runner as runner", {"runner"}),
    ("COMMAND = 'from forklift_cosim.orchestration.campaign.worker import worker_main'", set()),  # a command: no import
    ("from forklift_cosim.orchestration.engine.system import BadInput", set()),
])
def test_the_check_sees_every_kind_of_import_statement(source, found):
    assert campaign_imports(source) == found


def _all_imports(source: str) -> set[str]:
    found = set()
    for node in _nodes(source):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level:
            found.add(node.module or "")
    return found


@pytest.mark.parametrize("module", ["analysis", "analyses_loops", "analyses_trackers", "claims"])
def test_the_analyses_draw_nothing_the_figures_judge_nothing(module):
    """As python-control's timeresp and timeplot: the claims and their analyses import no plotting
    (their figures are data), and figures.py draws a Plot without any analysis."""
    drawing = {name for name in _all_imports((CAMPAIGN / f"{module}.py").read_text())
               if name.split(".")[0] == "matplotlib"} | (campaign_imports((CAMPAIGN / f"{module}.py").read_text())
                                                         & {"figures", "studies"})
    assert not drawing, f"{module} draws: {sorted(drawing)}"
    assert campaign_imports((CAMPAIGN / "figures.py").read_text()) == {"analysis"}
