"""relplan.sim.jit: numba's on-disk cache is keyed on the compiled sources, so a cache left by
other sources is cleared and recompiled (with a notice) instead of failing or running stale
code."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

from relplan.sim import jit  # noqa: E402

REPO = Path(__file__).resolve().parents[2]

MODULE = """
from typing import NamedTuple

import numpy as np

from relplan.sim.jit import njit


class KernelTask(NamedTuple):
    a: np.ndarray


@njit(cache=True)
def total(t):
    return t.a.sum()
"""
RUN = "import numpy as np, mod; print(mod.total(mod.{cls}(np.ones(3))))"


def _run(where: Path, cls: str, code: str = RUN) -> subprocess.CompletedProcess[str]:
    """``code`` (a template of ``cls``) in a fresh Python with ``where`` on its path."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(where), str(REPO)]))
    env.pop("NUMBA_CACHE_DIR", None)
    return subprocess.run(
        [sys.executable, "-c", code.format(cls=cls)],
        cwd=where,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_a_cache_naming_a_class_that_is_gone_is_recompiled(tmp_path: Path) -> None:
    # the reported failure: the kernel's NamedTuple renamed, numba's old index kept
    (tmp_path / "mod.py").write_text(MODULE)
    first = _run(tmp_path, "KernelTask")
    assert first.returncode == 0 and first.stdout.strip() == "3.0", first.stderr
    assert list((tmp_path / "__pycache__").glob("mod.total-*.nbi"))
    (tmp_path / "mod.py").write_text(MODULE.replace("KernelTask", "StepTask"))
    second = _run(tmp_path, "StepTask")
    assert second.returncode == 0, second.stderr  # was: AttributeError: ... 'KernelTask'
    assert second.stdout.strip() == "3.0"
    assert "numba's cache of mod.py was written by other relplan sources" in second.stderr
    third = _run(tmp_path, "StepTask")  # the fresh cache is kept: no notice
    assert third.returncode == 0 and "numba's cache" not in third.stderr


def test_the_stale_cache_notice_is_given_once_per_process(tmp_path: Path) -> None:
    # after an upgrade every compiled module is stale: one line, not one per module
    for name in ("mod", "mod2"):
        (tmp_path / f"{name}.py").write_text(MODULE)
    both = (
        "import numpy as np, mod, mod2; "
        "print(mod.total(mod.{cls}(np.ones(3))) + mod2.total(mod2.{cls}(np.ones(3))))"
    )
    assert _run(tmp_path, "KernelTask", both).returncode == 0
    for name in ("mod", "mod2"):
        (tmp_path / f"{name}.py").write_text(MODULE.replace("KernelTask", "StepTask"))
    second = _run(tmp_path, "StepTask", both)
    assert second.returncode == 0 and second.stdout.strip() == "6.0", second.stderr
    assert second.stderr.count("numba's cache of") == 1, second.stderr


def test_a_change_in_an_imported_module_clears_the_cache(tmp_path, monkeypatch) -> None:
    # numba itself only looks at the function's own file: a caller that inlined step.py
    # would keep running the old step
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    source = str(tmp_path / "mod.py")
    (tmp_path / "mod.py").write_text(MODULE)
    mine = [cache / "mod.total-14.py311.nbi", cache / "mod.total-14.py311.1.nbc"]
    other = cache / "modx.total-3.py311.nbi"
    for f in [*mine, other]:
        f.write_bytes(b"")
    assert jit.refresh_cache(str(cache), source)  # no marker beside cache files: stale
    assert not any(f.exists() for f in mine) and other.exists()
    for f in mine:
        f.write_bytes(b"")
    assert not jit.refresh_cache(str(cache), source)  # same sources: kept
    assert all(f.exists() for f in mine)
    # mod.py imports relplan.sim.jit: as if that file had changed
    deps = jit.compiled_sources(Path(source))
    assert jit.PACKAGE / "sim" / "jit.py" in deps
    real = jit.fingerprint
    monkeypatch.setattr(jit, "fingerprint", lambda files: real(files) + "-edited")
    assert jit.refresh_cache(str(cache), source)
    assert not any(f.exists() for f in mine) and other.exists()


def test_a_module_s_sources_are_what_it_imports_transitively() -> None:
    def names(path: str) -> set[str]:
        found = jit.compiled_sources(jit.PACKAGE / path)
        return {str(p.relative_to(jit.PACKAGE)) for p in found}

    kernel = names("sim/kernel.py")
    # step.py compiles into the kernel; streams.py holds the constants step.py compiles in
    assert {"sim/kernel.py", "sim/step.py", "sim/streams.py", "sim/jit.py"} <= kernel
    assert not any(n.startswith(("plan/", "cli/")) for n in kernel)
    search = names("plan/thts/search.py")  # `from relplan.sim import step as S` counts
    assert {"plan/thts/select.py", "sim/step.py", "sim/kernel.py"} <= search


def test_an_internal_function_has_no_python_entry_point_and_still_serves_python() -> None:
    import numpy as np

    @jit.njit(internal=True)
    def inner(a):
        return a.sum() + 1.0

    @jit.njit
    def outer(a):
        return inner(a) * 2.0

    a = np.ones(3)
    assert outer(a) == 8.0  # compiled code calls it
    (sig,) = inner.dispatcher.signatures
    wrapper = inner.dispatcher.overloads[sig].fndesc.llvm_cpython_wrapper_name
    assert wrapper not in inner.dispatcher.inspect_llvm(sig)  # not generated
    (outer_sig,) = outer.signatures
    assert outer.overloads[outer_sig].fndesc.llvm_cpython_wrapper_name in outer.inspect_llvm(
        outer_sig
    )
    assert inner(a) == 4.0  # a Python caller gets the twin with a wrapper, not a crash
    assert inner.__name__ == "inner" and inner.py_func(a) == 4.0
