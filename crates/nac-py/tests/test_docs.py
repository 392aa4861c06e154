"""The Python code of README.md, docs/python.md and the PyPI page (crates/nac-py/README.md)
runs as written (each file's blocks in order, in one namespace), and the package's doctests pass."""

import doctest
import os
import re

import pytest

import nac
from conftest import ROOT


def blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


@pytest.mark.parametrize("name", ["README.md", "docs/python.md", "crates/nac-py/README.md"])
def test_the_python_blocks_run(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    code = blocks(ROOT / name)
    assert code, f"no python block in {name}"
    ns = {}
    for block in code:
        exec(compile(block, name, "exec"), ns)


@pytest.mark.parametrize("module", [nac.oracles, nac.vector])
def test_doctests(module):
    failures, tried = doctest.testmod(module)
    assert tried > 0 and failures == 0
