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


@pytest.fixture(scope="session")
def load_benchmark():
    """``load_benchmark(name)``: the script benchmarks/NAME.py as a module (benchmarks/ is a
    folder of scripts, not a package)."""
    import importlib.util

    def load(name: str):
        spec = importlib.util.spec_from_file_location(f"benchmark_{name}", ROOT / "benchmarks" / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    return load


@pytest.fixture(autouse=True, scope="session")
def _private_data_dir(tmp_path_factory):
    """Tests never read or write the user's installed stiffness scale (tercap calibrate --install)."""
    os.environ["TERCAP_DATA_DIR"] = str(tmp_path_factory.mktemp("tercap_data"))


# hebi-py releases its groups in an atexit handler that can deadlock joining one of its own
# threads (seen once in CI on this machine: all tests passed, then the interpreter hung in
# hebiGroupRelease). When the hardware tests imported hebi, leave without running atexit
# handlers once pytest has finished and reported.
_EXIT_STATUS = {}


def pytest_sessionfinish(session, exitstatus):
    _EXIT_STATUS["status"] = int(exitstatus)


def pytest_unconfigure(config):
    if "hebi" in sys.modules and "status" in _EXIT_STATUS:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS["status"])
