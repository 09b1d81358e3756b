"""Completion without a server: the families of a random duration after a literal's `=`."""

from __future__ import annotations

from relplan.lsp.complete import complete


def test_after_a_literals_equals_sign_the_duration_families_are_offered() -> None:
    items = complete(None, "  { (grasping X Y)=", 3)
    assert [i.label for i in items] == ["discrete", "uniform", "exponential"]
    assert items[1].detail == "random duration, e.g. =uniform(1.0 3.0)"
    assert [i.label for i in complete(None, "  { (grasping X Y)=uni", 3)][1] == "uniform"
    # elsewhere an `=` is a setting's or p's: no families there
    assert "uniform" not in [i.label for i in complete(None, "  wait = ", 3)]
    assert "uniform" not in [i.label for i in complete(None, "  p=", 3)]
