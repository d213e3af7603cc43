"""The package under test is the installed wheel, used without Rust.

scripts/test builds the wheel once, installs it with the Rust toolchain
removed from PATH and sets ATX_EXPECT_WHEEL=1; elsewhere (a development
install) these tests are skipped."""

import os
import shutil
from pathlib import Path

import pytest

import action_transfer as at

pytestmark = pytest.mark.skipif(not os.environ.get("ATX_EXPECT_WHEEL"), reason="not testing an installed wheel")


def test_the_package_is_installed_not_imported_from_the_source_tree():
    package = Path(at.__file__).resolve().parent
    assert "site-packages" in package.parts, package
    source = Path(__file__).resolve().parents[1] / "action_transfer"
    assert package != source.resolve()
    assert any(p.name.startswith("_core") and p.suffix in (".so", ".pyd") for p in package.iterdir())


def test_no_rust_toolchain_is_needed():
    assert shutil.which("cargo") is None and shutil.which("rustc") is None
    # The compiled core works: a transferred set from a shipped map.
    import gymnasium as gym

    rtp = at.transfer(gym.make("action_transfer/GridWorld-v0", map="aux_a"), solver="exact", seed=1)
    assert set(rtp.groups) == {"N", "S", "E", "W"}
