"""colorproc._memory: NumPy's huge-page advice is off inside small_pages() and restored after."""

import numpy as np
import pytest

from colorproc._memory import _setter, small_pages, with_small_pages

setter = _setter()
pytestmark = pytest.mark.skipif(setter is None, reason="this NumPy has no huge-page switch")


def _current():
    now = setter(False)
    setter(now)
    return bool(now)


def test_small_pages_turns_the_advice_off_and_restores_it(monkeypatch):
    monkeypatch.delenv("PRINTKIT_HUGEPAGES", raising=False)
    before = setter(True)
    try:
        with small_pages():
            assert _current() is False
            with small_pages():  # nested: still off, and the inner exit does not restore
                assert _current() is False
            assert _current() is False
            np.ones(1 << 20)  # allocations work as usual
        assert _current() is True
        with pytest.raises(RuntimeError):
            with small_pages():
                raise RuntimeError("boom")
        assert _current() is True  # restored on errors too
        monkeypatch.setenv("PRINTKIT_HUGEPAGES", "1")
        with small_pages():
            assert _current() is True  # the user keeps NumPy's default
    finally:
        setter(before)


def test_print_preview_runs_with_small_pages(tmp_path, monkeypatch):
    from halftone.pipeline import print_preview

    monkeypatch.delenv("PRINTKIT_HUGEPAGES", raising=False)
    seen = []
    before = setter(True)
    try:
        print_preview(np.full((16, 16, 3), 0.5, np.float32), tmp_path / "o", progress=lambda s: seen.append(_current()))
        assert seen and not any(seen)
        assert _current() is True
    finally:
        setter(before)
    assert with_small_pages(lambda x: x + 1)(1) == 2
