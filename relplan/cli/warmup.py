"""`relplan warmup`: compile the rollout kernel and the relaxation heuristics into numba's cache."""

from __future__ import annotations

from relplan.cli.app import app, out


@app.command("warmup")
def warmup_command() -> None:
    """Compile the rollout kernel and the relaxation heuristics into numba's on-disk cache
    (or load them from there), so that the first planning run does not wait for the
    compiler. Needed once per installation (and after an upgrade); without numba there is
    nothing to compile."""
    from relplan.about import numba_cache
    from relplan.plan import relaxation
    from relplan.sim.kernel import HAVE_NUMBA, silence_compile_notices, warmup

    if not HAVE_NUMBA:
        out.print("numba is not installed: relplan uses the numpy engine, nothing to compile")
        return
    silence_compile_notices()
    # 119-186 s of CPU measured from an empty cache on the 2-core machine (2026-12-21)
    out.print(
        "compiling relplan's kernels into numba's cache: about 2 minutes of CPU the first "
        "time, seconds once they are cached",
        markup=False,
    )
    seconds = warmup()
    relaxed = relaxation.warmup()
    cache, entries = numba_cache()
    out.print(
        f"rollout kernel ready in {seconds:.1f} s, relaxation heuristics in {relaxed:.1f} s "
        f"(numba cache: {cache}, {entries} functions)",
        markup=False,
    )
    from relplan.plan.thts import warmup as thts_warmup

    out.print(f"thts tree search ready in {thts_warmup():.1f} s", markup=False)
