"""Fixtures of the dac_rs tests. `DAC_PY_REFERENCE` (what Rust computed,
written by dac-cli/tests/python_package.rs) and `DAC_BIN` (the `dac`
binary) come from that test, which runs this suite; run alone, the tests
that need them are skipped, and that test fails on any skip."""

import json
import os
import pathlib

import pytest


def _env_path(name):
    value = os.environ.get(name)
    if not value:
        pytest.skip(f"{name} is not set: run `cargo test --release -p dac-cli --test python_package`")
    return pathlib.Path(value)


@pytest.fixture(scope="session")
def reference():
    return _env_path("DAC_PY_REFERENCE")


@pytest.fixture(scope="session")
def dac_bin():
    return str(_env_path("DAC_BIN"))


def load_json(path):
    with open(path) as f:
        return json.load(f)
