"""colorproc.memory: NumPy's huge-page advice is off inside small_pages() and restored after."""

import numpy as np
import pytest

from colorproc.memory import _setter, small_pages, with_small_pages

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
    from halftone.press.pipeline import print_preview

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


def test_command_lines_run_with_small_pages(tmp_path, monkeypatch):
    # every whole-image command runs without the advice (measured: colorproc equalize of a 12 MP PNG
    # 2.6-4.4 s with it, 1.3 s without)
    import colorproc.cli
    import halftone.cli
    import render3d.cli

    for mod in (colorproc.cli, halftone.cli, render3d.cli):
        assert mod.main.__wrapped__ is not None
    monkeypatch.delenv("PRINTKIT_HUGEPAGES", raising=False)
    import colorproc.io as cio

    seen = []
    real = cio.read_image

    def spy(*a, **k):  # the command reads its input inside the block
        seen.append(_current())
        return real(*a, **k)

    cio.write_image(tmp_path / "in.png", np.full((8, 8, 3), 0.5, np.float32))
    monkeypatch.setattr(cio, "read_image", spy)
    before = setter(True)
    try:
        assert colorproc.cli.main(["convert", str(tmp_path / "in.png"), str(tmp_path / "out.png"),
                                   "--to", "rgb", "--quiet"]) == 0
        assert seen == [False] and _current() is True
    finally:
        setter(before)


def test_byte_counts_and_the_memory_check(monkeypatch):
    from colorproc.memory import MemoryLimitError, check_memory, memory_limit, parse_bytes

    assert parse_bytes("512M") == 512 << 20 and parse_bytes("2.5 GiB") == int(2.5 * (1 << 30))
    assert parse_bytes(4096) == 4096 and parse_bytes("1t") == 1 << 40
    for bad in ("lots", "-1G", "5Q", 0, True, "G"):
        with pytest.raises(ValueError, match="max_memory: expected a positive number of bytes"):
            parse_bytes(bad)
    monkeypatch.setenv("PRINTKIT_MAX_MEMORY", "3G")
    assert memory_limit() == 3 << 30
    check_memory(3 << 30, None, "a job")  # at the limit: taken
    with pytest.raises(MemoryLimitError, match=r"a job needs about 3\.0 GiB of memory, more than the limit of "
                                               r"512 MiB; use less \(or raise the limit"):
        check_memory(3 << 30, 512 << 20, "a job", "use less")
    monkeypatch.delenv("PRINTKIT_MAX_MEMORY")
    assert (1 << 30) < memory_limit()


def test_a_palette_image_is_counted_as_the_colours_it_decodes_to(tmp_path):
    """One palette index a pixel decodes to RGB(A) floats: 1 + 2 x 4 x 4 bytes a pixel, not 1 + 2 x 4."""
    import numpy as np
    from PIL import Image

    from colorproc.io import read_image
    from colorproc.memory import MemoryLimitError

    path = tmp_path / "palette.png"
    Image.fromarray(np.arange(100 * 100, dtype=np.uint8).reshape(100, 100) % 7).convert("P").save(path)
    with pytest.raises(MemoryLimitError, match="palette.png: decoding its 100 x 100 pixels of 1 sample of 8 bits"):
        read_image(path, max_memory=100 * 100 * 20)
    assert read_image(path, max_memory=100 * 100 * 40).pixels.shape[:2] == (100, 100)


def test_free_memory_goes_back_to_the_system_where_the_allocator_allows():
    import platform

    from colorproc.memory import release_free_memory

    blocks = [bytearray(100_000) for _ in range(200)]  # freed into the allocator's arena
    del blocks
    done = release_free_memory()
    assert done is (platform.system() == "Linux" and platform.libc_ver()[0] == "glibc")
    assert release_free_memory() is done  # safe to call again, any time
