import os
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SHARED_DAISY = ROOT.parent / "shared" / "reference" / "daisy"

#: Long closed-loop runs use full lengths only with TERCAP_FULL=1; CI runs their short form.
FULL = os.environ.get("TERCAP_FULL", "") == "1"


@pytest.fixture(scope="session")
def full_length() -> bool:
    return FULL
