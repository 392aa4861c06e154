"""The package under test is the installed wheel, with no Rust toolchain in reach (what
``cargo xtask test`` sets up: ``NAC_WHEEL_TEST=1``; elsewhere these tests are skipped)."""

import os
import pathlib
import shutil
import sysconfig

import pytest

import nac
import nac._native

pytestmark = pytest.mark.skipif(os.environ.get("NAC_WHEEL_TEST") != "1",
                                reason="only in cargo xtask test's wheel environment")


def test_no_rust_toolchain_is_on_path():
    assert shutil.which("cargo") is None and shutil.which("rustc") is None, os.environ["PATH"]


def test_the_package_is_the_installed_abi3_wheel_not_the_source_tree():
    site = pathlib.Path(sysconfig.get_paths()["purelib"]).resolve()
    native = pathlib.Path(nac._native.__file__).resolve()
    assert pathlib.Path(nac.__file__).resolve().parent == site / "nac"
    assert native.parent == site / "nac" and native.name.endswith(".abi3.so"), native
    dist = next(site.glob("nac_rl-*.dist-info"))
    assert "Tag: cp310-abi3-" in (dist / "WHEEL").read_text()
    record = (dist / "RECORD").read_text()
    assert "nac/py.typed" in record and "nac/_native.pyi" in record
    assert nac.__version__ == dist.name.removeprefix("nac_rl-").removesuffix(".dist-info")
