"""`relplan` (the console entry point) on Ctrl-C: "interrupted", exit 130, no traceback."""

from __future__ import annotations

import pytest

import relplan.cli as cli


def _raise(exc: BaseException):  # noqa: ANN202 - stands in for the typer app
    def app() -> None:
        raise exc

    return app


def _wrapped_by_numba() -> SystemError:
    # what numba's dispatcher raises when Ctrl-C lands in one of its calls back into Python
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as exc:
        try:
            raise SystemError("returned a result with an exception set") from exc
        except SystemError as wrapped:
            return wrapped


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), _wrapped_by_numba()])
def test_an_interrupt_exits_130(
    exc: BaseException, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(cli, "app", _raise(exc))
    with pytest.raises(SystemExit) as done:
        cli.main()
    assert done.value.code == 130
    assert capsys.readouterr().err == "interrupted\n"


def test_another_system_error_is_not_an_interrupt(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "app", _raise(SystemError("a real bug")))
    with pytest.raises(SystemError, match="a real bug"):
        cli.main()
    assert cli.is_interrupt(_wrapped_by_numba())
    assert not cli.is_interrupt(SystemError("a real bug"))
