"""The suite tests the checkout it lives in, not an installed copy (issue 11).

The README installs editable (`pip install -e`) and pytest puts the checkout's root first
on `sys.path`; either one is enough for the tests below. A plain `pip install .` without
the root on the path would test the copy in `site-packages`: an edit would go untested.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import relplan

ROOT = Path(__file__).resolve().parents[1]


def test_relplan_is_imported_from_this_checkout() -> None:
    assert Path(relplan.__file__).resolve() == ROOT / "relplan" / "__init__.py"


def test_the_installed_command_runs_this_checkout(tmp_path: Path) -> None:
    """The subprocess tests go through the environment's `relplan`: outside pytest's path
    (another working directory, no PYTHONPATH) it must import this checkout too, which
    only an editable install gives."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run(
        [sys.executable, "-c", "import relplan; print(relplan.__file__)"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(out.stdout.strip()).resolve() == ROOT / "relplan" / "__init__.py", (
        "install the checkout editable: pip install -e '.[test,interop]'"
    )


def test_pytest_tests_an_edit_of_the_checkout(tmp_path: Path) -> None:
    """Edit the checkout (a new module in the package), run pytest with the project's
    settings on a test that imports it: the edit is what runs. An installed copy has no
    such module, and the test would fail with ModuleNotFoundError."""
    token = uuid.uuid4().hex
    probe = ROOT / "relplan" / f"_edit_probe_{token}.py"
    test = tmp_path / "test_probe.py"
    test.write_text(
        textwrap.dedent(
            f"""
            from pathlib import Path

            import relplan
            from relplan._edit_probe_{token} import TOKEN


            def test_probe():
                assert TOKEN == "{token}"
                assert Path(relplan.__file__).resolve().parent == Path({str(probe.parent)!r})
            """
        )
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    try:
        probe.write_text(f'TOKEN = "{token}"\n')
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "-p",
                "no:cacheprovider",
                "-c",
                str(ROOT / "pyproject.toml"),
                "--rootdir",
                str(ROOT),
                str(test),
            ],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
    finally:
        probe.unlink(missing_ok=True)
        cache = ROOT / "relplan" / "__pycache__"
        for stale in cache.glob(f"_edit_probe_{token}.*"):
            stale.unlink()
    assert run.returncode == 0, run.stdout + run.stderr
    assert "1 passed" in run.stdout
