"""Model files: round trip, and clear errors for truncated, edited or mismatched files."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from relplan.learn.errors import LearnError
from relplan.learn.features import FeatureKind
from relplan.learn.model import check_domain, load_model, model_paths, save_model
from relplan.learn.train import fit_model


@pytest.fixture()
def saved(tmp_path: Path, toolbox_dataset) -> tuple[Path, object]:
    model = fit_model(toolbox_dataset, FeatureKind.FA).model
    base = tmp_path / "m"
    save_model(model, base)
    return base, model


def test_round_trip(saved, toolbox_dataset) -> None:
    base, model = saved
    npz, js = model_paths(base)
    assert npz.name == "m.npz" and js.name == "m.json"
    meta = json.loads(js.read_text())
    assert meta["kind"] == "FA" and meta["target"] == "Q" and "lambda" in meta
    assert meta["domain"] == "toolbox" and meta["domain_hash"] == toolbox_dataset.domain_hash
    assert meta["relplan_version"] and meta["facts"] and meta["actions"]
    for p in (base, npz, js):  # any of the three spellings loads the pair
        loaded = load_model(p)
        assert np.array_equal(loaded.coef, model.coef) and loaded.intercept == model.intercept
        assert loaded.space == model.space
    pred = load_model(base).predict_records(toolbox_dataset.records)
    assert pred.shape == (toolbox_dataset.n_pairs,)
    umask = os.umask(0)
    os.umask(umask)
    for p in (npz, js):  # ordinary permissions, not mkstemp's owner-only 0600
        assert p.stat().st_mode & 0o777 == 0o666 & ~umask


def test_truncated_npz(saved) -> None:
    base, _ = saved
    npz, _ = model_paths(base)
    npz.write_bytes(npz.read_bytes()[:40])
    with pytest.raises(LearnError, match="cannot read the coefficient array"):
        load_model(base)


def test_garbage_npz_and_pickled_array(saved) -> None:
    base, _ = saved
    npz, _ = model_paths(base)
    npz.write_bytes(b"definitely not a zip file")
    with pytest.raises(LearnError, match=r"m\.npz"):
        load_model(base)
    np.savez(npz, coef=np.array([{"evil": 1}], dtype=object))  # needs pickle to load
    with pytest.raises(LearnError, match=r"m\.npz"):
        load_model(base)


def test_edited_coefficients_fail_the_checksum(saved) -> None:
    base, model = saved
    npz, _ = model_paths(base)
    coef = model.coef.copy()
    coef[0] += 1.0
    np.savez(npz, coef=coef)
    with pytest.raises(LearnError, match="checksum"):
        load_model(base)
    np.savez(npz, coef=coef[:-1])
    with pytest.raises(LearnError, match="do not belong together"):
        load_model(base)


def _edit_json(text: str, **edits) -> str:  # noqa: ANN003 - key -> function of the value
    meta = json.loads(text)
    for key, fn in edits.items():
        meta[key] = fn(meta[key])
    return json.dumps(meta, indent=2)


@pytest.mark.parametrize(
    ("edit", "expect"),
    [
        (lambda t: t[: len(t) // 2], "not valid JSON"),
        (lambda t: t.replace('"kind": "FA"', '"kind": "FB"'), "invalid model metadata: kind"),
        (
            lambda t: t.replace('"format": "relplan-ridge-model"', '"format": "x"'),
            "not a relplan model",
        ),
        (lambda t: t.replace('"format_version": 1', '"format_version": 9'), "version 9"),
        (lambda t: t.replace('"kind": "FA"', '"kind": "F"'), "does not fit features F"),
        (
            lambda t: t.replace('"kind": "FA"', '"kind": "F"').replace(
                '"target": "Q"', '"target": "V"'
            ),
            "do not belong together",
        ),
        (lambda t: _edit_json(t, facts=lambda f: [f[0], *f[:-1]]), "names a fact twice"),
        (lambda t: _edit_json(t, actions=lambda a: [a[0], *a[:-1]]), "names a action twice"),
    ],
)
def test_edited_json(saved, edit, expect: str) -> None:
    base, _ = saved
    _, js = model_paths(base)
    js.write_text(edit(js.read_text()))
    with pytest.raises(LearnError, match=expect):
        load_model(base)


def test_missing_half(saved) -> None:
    base, _ = saved
    model_paths(base)[0].unlink()
    with pytest.raises(LearnError, match="no such file"):
        load_model(base)


def test_domain_hash_mismatch_and_force(saved) -> None:
    base, _ = saved
    model = load_model(base)
    with pytest.raises(LearnError, match="--force"):
        check_domain(model, "other", "0" * 16)
    check_domain(model, "other", "0" * 16, force=True)
    check_domain(model, "toolbox", model.meta.domain_hash)
