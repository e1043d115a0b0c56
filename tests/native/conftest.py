"""The native tests need the native build: fmu_dir built as --kind python (make test-python) skips them."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _native_build(request):
    from forklift_cosim.fmus.builder import built_kind

    if "fmu_dir" in request.fixturenames and built_kind(request.getfixturevalue("fmu_dir")) == "python":
        pytest.skip("FORKLIFT_COSIM_FMU_DIR holds Python FMUs (make test-python): these tests need the native build")
