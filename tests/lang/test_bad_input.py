"""Any input ends in diagnostics: never a traceback, never a hang."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from relplan.lang import RulesError, load_file, load_text, parse_file, parse_text

ROOT = Path(__file__).resolve().parents[2]
DOMAINS = ROOT / "domains"
DOMAIN_TEXTS = {p.name: p.read_text("utf-8") for p in sorted(DOMAINS.glob("*.rules"))}


def _codes(result) -> list[str]:
    return [d.code for d in result.errors]


def test_empty_and_blank_files() -> None:
    for text in ("", "\n\n  \t\n", "# nothing but a comment\n"):
        assert _codes(load_text(text, "e.rules")) == ["RP004"]
    with pytest.raises(RulesError):
        parse_text("")


def test_binary_garbage(tmp_path: Path) -> None:
    junk = tmp_path / "junk.rules"
    junk.write_bytes(bytes(range(256)) * 8)
    assert _codes(load_file(junk)) == ["RP002"]
    assert _codes(load_text("domain d\x00\x01\x02", "j.rules")) == ["RP002"]


def test_non_utf8(tmp_path: Path) -> None:
    f = tmp_path / "latin1.rules"
    f.write_bytes("domain café\n".encode("latin-1"))
    (d,) = load_file(f).errors
    assert (d.code, d.span.line, d.span.column) == ("RP002", 1, 11)


def test_fifty_megabyte_file(tmp_path: Path) -> None:
    f = tmp_path / "big.rules"
    with f.open("wb") as fh:
        fh.truncate(50 * 2**20)
    assert _codes(load_file(f)) == ["RP003"]
    with pytest.raises(RulesError) as info:
        parse_file(f)
    assert info.value.diagnostics[0].code == "RP003"


def test_ten_thousand_nested_braces() -> None:
    for text in ("{" * 10_000, "domain d\nstart " + "{" * 10_000 + "}" * 10_000, "(" * 10_000):
        result = load_text(text, "n.rules")
        assert result.errors and all(d.code.startswith("RP01") for d in result.errors)


def test_file_that_includes_itself(tmp_path: Path) -> None:
    f = tmp_path / "self.rules"
    f.write_text('domain d\ninclude "self.rules"\n')
    assert _codes(load_file(f)) == ["RP021"]


def test_devices_and_directories_are_refused(tmp_path: Path) -> None:
    f = tmp_path / "dev.rules"
    f.write_text('domain d\ninclude "/dev/zero"\ninclude "."\n')
    assert _codes(load_file(f)) == ["RP001", "RP001"]


def test_many_syntax_errors_stop_at_a_limit() -> None:
    text = "".join(f"Rule r{i} {{ (\n" for i in range(100))
    errors = load_text(text, "many.rules").errors
    assert 1 <= len(errors) <= 20


# --- fuzzing: only RulesError may escape ------------------------------------------------------


def _only_rules_error(text: str) -> None:
    try:
        parse_text(text, "fuzz.rules", base_dir=DOMAINS)
    except RulesError as exc:
        assert exc.diagnostics, "a RulesError always carries diagnostics"
        for d in exc.diagnostics:
            assert d.code.startswith("RP") and d.message


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=400))
def test_random_bytes(data: bytes) -> None:
    _only_rules_error(data.decode("utf-8", errors="replace"))


TOKENS = ["{", "}", "(", ")", "!", "=1.0", "=", "[", "]", ",", ":", "p=[.5 .5]", "ANY",
          "Terminate", "Rule", "DecisionRule", "X", "#", '"', "include", "\n", "-1",
          "1e999"]  # fmt: skip


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(DOMAIN_TEXTS)), st.randoms(use_true_random=False))
def test_mutated_domain_files(name: str, rnd: random.Random) -> None:
    text = DOMAIN_TEXTS[name]
    for _ in range(rnd.randint(1, 6)):
        i = rnd.randrange(len(text))
        j = min(len(text), i + rnd.randint(0, 40))
        op = rnd.randrange(4)
        if op == 0:
            text = text[:i] + text[j:]  # delete a slice
        elif op == 1:
            text = text[:i] + rnd.choice(TOKENS) + text[i:]  # insert a token
        elif op == 2:
            text = text[:i] + text[i:j] * 2 + text[j:]  # duplicate a slice
        else:
            k = rnd.randrange(len(text))
            text = text[:i] + text[k : k + (j - i)] + text[j:]  # copy from elsewhere
    _only_rules_error(text)
