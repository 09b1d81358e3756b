"""`relplan info` and `relplan warmup`, and the library's notices on the CLI's stderr."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from testsupport import TOOLBOX, runner

from relplan import about
from relplan.cli import app
from relplan.sim import kernel


def invoke(*args: str, **kwargs):
    return runner.invoke(app, list(args), catch_exceptions=False, **kwargs)


def test_info_reports_engine_blas_and_caches(tmp_path: Path) -> None:
    result = invoke("info", env={"RELPLAN_CACHE": str(tmp_path / "c")})
    assert result.exit_code == 0
    lines = dict(line.split(": ", 1) for line in result.stdout.splitlines()[1:])
    assert result.stdout.startswith("relplan 0.1.0 (")
    numba = pytest.importorskip("numba")
    assert lines["engine"] == f"numba {numba.__version__}"
    assert "BLAS: " in lines["numpy"] and "unknown" not in lines["numpy"]
    assert lines["relplan cache"] == str(tmp_path / "c")
    assert lines["numba cache"].startswith(about.numba_cache()[0] or "?")


def test_info_json_says_numpy_fallback_when_numba_cannot_be_imported(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` raises ImportError
    result = invoke("info", "--format", "json")
    assert result.exit_code == 0
    facts = json.loads(result.stdout)
    assert facts["engine"] == "numpy fallback"
    assert facts["numba_missing_reason"].startswith("ModuleNotFoundError: import of numba")
    assert facts["numba_cache"] is None
    text = invoke("info").stdout
    assert "engine: numpy fallback (numba cannot be imported: ModuleNotFoundError" in text
    assert "numba cache: none (no numba)" in text


def test_warmup_compiles_the_kernel_into_the_cache() -> None:
    pytest.importorskip("numba")
    result = invoke("warmup")
    assert result.exit_code == 0
    first, second = result.stdout.splitlines()[:2]
    assert first.startswith("compiling relplan's kernels into numba's cache")
    assert second.startswith("rollout kernel ready in ")
    cache, entries = about.numba_cache()
    assert cache is not None and entries > 0
    assert f"numba cache: {cache}, {entries} functions" in result.stdout


def test_warmup_does_not_tell_its_user_to_run_warmup(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("numba")
    monkeypatch.setattr(kernel, "_NOTICED", set())
    monkeypatch.setattr(kernel.os.path, "exists", lambda path: False)  # as if nothing cached
    result = invoke("warmup")
    assert result.exit_code == 0
    assert "compiling relplan's kernels" in result.stdout
    assert "compiling the" not in result.stderr  # the per-part notices, hint included


def test_warmup_without_numba_says_there_is_nothing_to_compile(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(kernel, "HAVE_NUMBA", False)
    result = invoke("warmup")
    assert result.exit_code == 0
    assert result.stdout.strip() == (
        "numba is not installed: relplan uses the numpy engine, nothing to compile"
    )


def test_a_library_notice_is_printed_on_stderr(tmp_path: Path) -> None:
    """relplan.learn.heuristic says what it fitted through logging; the CLI prints it."""
    data = tmp_path / "d.jsonl"
    r = invoke("collect", TOOLBOX, "-o", str(data), "--rollouts", "20", "--episodes", "1", "-q")
    assert r.exit_code == 0, r.output
    args = ["run", TOOLBOX, "--heuristic", "ridge-F", "--data", str(data), "--depth", "3"]
    r = invoke(*args, "--rollouts", "10", "--episodes", "1")
    assert r.exit_code == 0, r.output
    assert "ridge-F: fitted on" in r.stderr and "fitted on" not in r.stdout
    quiet = invoke(*args, "--rollouts", "10", "--episodes", "1", "-q")
    assert "fitted on" not in quiet.stderr
