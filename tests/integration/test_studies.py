"""The article's claims as campaigns (campaigns/studies/): a smoke subset runs through FMI and
must hold (c02 fast, c07 slow: 3 runs, 18 s simulated); the full study (every claim, 86 runs, about 10
minutes on 2 idle cores) is marked slow."""

from __future__ import annotations

import pytest

from forklift_cosim.orchestration.campaign import studies
from forklift_cosim.orchestration.campaign.results import read_results
from forklift_cosim.orchestration.cli import main

SMOKE_CLAIMS = (pytest.param("c02_derivative_kick", id="c02"),  # 2 x 2 s simulated
                pytest.param("c07_nonminimum_phase", id="c07", marks=pytest.mark.slow))


@pytest.mark.parametrize("key", SMOKE_CLAIMS)
def test_smoke_claim_holds_and_page_has_its_section(key, fmu_dir, tmp_path):
    out = tmp_path / key
    code = main(["studies", "--claim", key, "--out", str(out), "--workers", "2", "--fmu-dir", str(fmu_dir)])
    assert code == 0
    [(claim, runs, finding)] = studies.study_findings(read_results(out))
    from forklift_cosim.orchestration.campaign.expand import expand
    from forklift_cosim.orchestration.campaign.spec import load_campaign

    assert claim.key == key and len(runs) == len(expand(load_campaign(studies.study_file(key))))
    assert finding.held is True, finding.verdict
    page = (out / "studies.html").read_text()
    assert f"id='{key}'" in page and "data:image/png;base64," in page and "Measured and verdict" in page


@pytest.mark.slow
def test_every_claim_is_judged(fmu_dir, tmp_path):
    out = tmp_path / "studies"
    main(["studies", "--out", str(out), "--workers", "2", "--fmu-dir", str(fmu_dir)])
    found = studies.study_findings(read_results(out))
    assert [claim.key for claim, _, _ in found] == [claim.key for claim in studies.CLAIMS]
    assert all(finding.held is not None for _, _, finding in found), [f.verdict for _, _, f in found]
