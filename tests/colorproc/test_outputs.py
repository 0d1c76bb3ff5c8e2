"""A folder's set of files goes in whole (colorproc.outputs.staged_folder): the old set or the new one,
never a mix, under an exception, a failure at the swap and SIGKILL; stale staging folders are cleaned."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from colorproc import ImageFileError
from colorproc import outputs
from colorproc.outputs import STAGING_MARK, exchange_paths, staged_folder

NAMES = ["a.txt", "b.txt", "report.json"]


def _write_set(folder, text):
    for n in NAMES:
        (folder / n).write_text(f"{text} {n}")


def _contents(folder):
    return {p.name: p.read_text() for p in sorted(folder.iterdir())}


def _siblings(tmp_path, folder):
    return sorted(p.name for p in tmp_path.iterdir() if p.name != folder.name)


def test_a_new_folder_is_the_staging_folder_renamed(tmp_path):
    out = tmp_path / "out"
    with staged_folder(out, NAMES) as stage:
        assert os.path.basename(stage).startswith(".out" + STAGING_MARK)
        _write_set(type(out)(stage), "new")
        assert not out.exists()  # nothing is there until the block succeeds
    assert _contents(out) == {n: f"new {n}" for n in NAMES}
    assert _siblings(tmp_path, out) == []


def test_an_earlier_set_is_swapped_whole(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    _write_set(out, "old")
    inode = os.stat(out).st_ino
    with staged_folder(out, NAMES) as stage:
        _write_set(type(out)(stage), "new")
        assert _contents(out) == {n: f"old {n}" for n in NAMES}
    assert _contents(out) == {n: f"new {n}" for n in NAMES}
    assert os.stat(out).st_ino != inode  # the folder itself was exchanged, not its files
    assert _siblings(tmp_path, out) == []


def test_an_exception_in_the_block_leaves_the_old_set(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    _write_set(out, "old")
    with pytest.raises(RuntimeError):
        with staged_folder(out, NAMES) as stage:
            (type(out)(stage) / "a.txt").write_text("new")
            raise RuntimeError("the job failed")
    assert _contents(out) == {n: f"old {n}" for n in NAMES}
    assert _siblings(tmp_path, out) == []


def test_a_missing_output_is_refused_before_the_swap(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ImageFileError, match="did not write b.txt, report.json"):
        with staged_folder(out, NAMES) as stage:
            (type(out)(stage) / "a.txt").write_text("new")
    assert not out.exists() and _siblings(tmp_path, out) == []


def test_a_failing_exchange_leaves_the_old_set(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    _write_set(out, "old")

    def no_space(a, b):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(outputs, "exchange_paths", no_space)
    with pytest.raises(OSError, match="No space"):
        with staged_folder(out, NAMES) as stage:
            _write_set(type(out)(stage), "new")
    assert _contents(out) == {n: f"old {n}" for n in NAMES}
    assert _siblings(tmp_path, out) == []


def test_without_the_atomic_exchange_two_renames_do_it(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    _write_set(out, "old")
    monkeypatch.setattr(outputs, "exchange_paths", lambda a, b: False)
    with staged_folder(out, NAMES) as stage:
        _write_set(type(out)(stage), "new")
    assert _contents(out) == {n: f"new {n}" for n in NAMES}
    assert _siblings(tmp_path, out) == []


def test_a_folder_with_other_files_keeps_them_and_gets_the_new_set(tmp_path, monkeypatch):
    out = tmp_path / "work"
    out.mkdir()
    _write_set(out, "old")
    (out / "notes.md").write_text("mine")
    with staged_folder(out, NAMES) as stage:
        _write_set(type(out)(stage), "new")
    assert _contents(out) == {**{n: f"new {n}" for n in NAMES}, "notes.md": "mine"}
    # a rename failing part-way puts back the files already replaced
    real, moved = os.replace, []

    def failing_second(src, dst):
        if STAGING_MARK in str(src):
            moved.append(dst)
            if len(moved) == 2:
                raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", failing_second)
    with pytest.raises(ImageFileError, match="b.txt: could not be written"):
        with staged_folder(out, NAMES) as stage:
            _write_set(type(out)(stage), "newer")
    assert _contents(out) == {**{n: f"new {n}" for n in NAMES}, "notes.md": "mine"}
    assert _siblings(tmp_path, out) == []


def test_inputs_are_protected(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    _write_set(out, "old")
    with pytest.raises(ImageFileError, match="protected"):
        with staged_folder(out, NAMES, protect=[out / "b.txt"]):
            raise AssertionError("the block must not run")
    assert _contents(out) == {n: f"old {n}" for n in NAMES}


def test_exchange_paths_swaps_two_folders(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("in a")
    if not exchange_paths(a, b):
        pytest.skip("this system or file system has no atomic exchange (renameat2 RENAME_EXCHANGE)")
    assert (b / "x").read_text() == "in a" and not (a / "x").exists()


_KILLED_RUN = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from colorproc.outputs import staged_folder
    out = Path(sys.argv[1])
    with staged_folder(out, ["a.txt", "b.txt", "report.json"]) as stage:
        for n in ["a.txt", "b.txt", "report.json"]:
            (Path(stage) / n).write_text("new " + n)
        print("staged", flush=True)
        time.sleep(60)
""")


def test_a_killed_run_leaves_the_old_set_and_the_next_run_cleans_up(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    _write_set(out, "old")
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_RUN, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "staged"
        left = [p for p in tmp_path.iterdir() if p.name.startswith(".out" + STAGING_MARK)]
        assert len(left) == 1
        # a second run meanwhile does not take the live run's staging folder for stale
        monkeypatch.setattr(outputs, "STALE_AFTER_S", 0.0)
        assert outputs._remove_stale(str(out)) == []
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        proc.kill()
        proc.stdout.close()
    assert _contents(out) == {n: f"old {n}" for n in NAMES}
    assert left[0].exists()  # what the killed run left
    # a young staging folder is kept (its run may just have started); an old, unlocked one goes
    monkeypatch.setattr(outputs, "STALE_AFTER_S", 3600.0)
    assert outputs._remove_stale(str(out)) == []
    old = time.time() - 7200
    os.utime(left[0], (old, old))
    with staged_folder(out, NAMES) as stage:
        _write_set(type(out)(stage), "new")
    assert _contents(out) == {n: f"new {n}" for n in NAMES}
    assert _siblings(tmp_path, out) == []


def test_an_input_inside_the_folder_is_never_swapped_away(tmp_path):
    out = tmp_path / "proofs"
    out.mkdir()
    (out / "soft-proof.png").write_text("the user's input")
    with staged_folder(out, NAMES, protect=[out / "soft-proof.png"], owned=NAMES + ["soft-proof.png"]) as stage:
        _write_set(type(out)(stage), "new")
    assert (out / "soft-proof.png").read_text() == "the user's input"
    assert _contents(out) == {**{n: f"new {n}" for n in NAMES}, "soft-proof.png": "the user's input"}


def test_the_working_directory_a_link_and_the_folders_mode_are_kept(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    monkeypatch.chdir(out)
    with staged_folder(".", NAMES) as stage:  # the working directory: its processes stay in it
        _write_set(type(out)(stage), "new")
    assert sorted(os.listdir(".")) == sorted(NAMES)
    monkeypatch.chdir(tmp_path)
    target = tmp_path / "real"
    target.mkdir()
    _write_set(target, "old")
    (tmp_path / "link").symlink_to(target)
    with staged_folder(tmp_path / "link", NAMES) as stage:
        _write_set(type(out)(stage), "new")
    assert (tmp_path / "link").is_symlink() and _contents(target) == {n: f"new {n}" for n in NAMES}
    private = tmp_path / "private"
    private.mkdir()
    _write_set(private, "old")
    private.chmod(0o700)
    with staged_folder(private, NAMES) as stage:
        _write_set(type(out)(stage), "new")
    assert (private.stat().st_mode & 0o777) == 0o700 and _contents(private) == {n: f"new {n}" for n in NAMES}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "out", "private", "real"]


def test_only_staging_folders_of_this_module_count_as_stale(tmp_path):
    out = tmp_path / "out"
    keep = [tmp_path / ".out.partial-keep", tmp_path / f".out{STAGING_MARK}0123456789ab", tmp_path / ".out.old-2024"]
    for k in keep:  # a user's folders named alike, the second without the marker a staging folder holds
        k.mkdir()
        (k / "thesis.tex").write_text("mine")
        os.utime(k, (time.time() - 7200,) * 2)
    with staged_folder(out, NAMES) as stage:
        _write_set(type(out)(stage), "new")
    assert all((k / "thesis.tex").read_text() == "mine" for k in keep)


def test_an_empty_staging_folder_without_its_marker_is_removed_once_stale(tmp_path):
    """A run killed between making its staging folder and writing the marker leaves it empty; a
    fresh one may be a run starting now, so only a stale one goes, and only while empty."""
    out = tmp_path / "out"
    empty_old = tmp_path / f".out{STAGING_MARK}0123456789aa"
    empty_new = tmp_path / f".out{STAGING_MARK}0123456789bb"
    for k in (empty_old, empty_new):
        k.mkdir()
    os.utime(empty_old, (time.time() - 7200,) * 2)
    with staged_folder(out, NAMES) as stage:
        _write_set(type(out)(stage), "new")
    assert not empty_old.exists() and empty_new.is_dir()


def test_a_folder_whose_parent_is_not_writable_stages_inside_itself(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    _write_set(out, "old")
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if os.fspath(p) == str(tmp_path) else real(p, mode, **kw))
    with staged_folder(out, NAMES) as stage:
        assert os.path.dirname(stage) == str(out)
        _write_set(type(out)(stage), "new")
    assert _contents(out) == {n: f"new {n}" for n in NAMES}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
