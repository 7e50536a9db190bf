"""The configuration reference shows the defaults the code really has (docs/configuration.md)."""

import pathlib

from tercap_drake.run_config import default_config_yaml

DOC = pathlib.Path(__file__).resolve().parents[1] / "docs" / "configuration.md"


def test_configuration_reference_lists_the_current_defaults():
    text = DOC.read_text()
    start = text.index("```yaml", text.index("## Defaults")) + len("```yaml\n")
    block = text[start:text.index("```", start)]
    assert block == default_config_yaml(), (
        "docs/configuration.md is stale: paste `python -m tercap_drake.run_config` under ## Defaults")
