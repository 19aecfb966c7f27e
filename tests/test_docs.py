"""The README's config examples are valid configs: every ```yaml block with a ``pipeline:``
loads and its steps validate (a renamed option cannot leave the README behind)."""

from __future__ import annotations

import re

import pytest
import yaml

from vehest_cli.config import config_from_dict
from vehest_cli.jobs.configs import validate_pipeline

from .conftest import REPO

BLOCKS = [b for b in re.findall(r"```yaml\n(.*?)```", (REPO / "README.md").read_text(), re.S)
          if "pipeline:" in b]


def test_the_readme_has_pipeline_examples():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("block", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_every_readme_pipeline_example_validates(block):
    raw = yaml.safe_load(block)
    raw.get("sources", {}).pop("dbc", None)  # relative to a config file the example does not have
    validate_pipeline(config_from_dict(raw))
