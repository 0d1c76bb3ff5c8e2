"""The kernels' first use (colorproc.jit): where they are cached, what compiling costs, the notice."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numba
import pytest
from numba import njit

from colorproc import jit

ROOT = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------- CompileLog, compile_notice


def _fresh_pair():
    """Two new (uncached) kernels, the outer calling the inner: each call of this compiles both."""

    @njit
    def inner(x):
        return x * 2.0 + 1.0

    @njit
    def outer(x):
        return inner(x) - 1.0

    return inner, outer


def test_compile_log_counts_each_kernel_and_excludes_its_callees():
    inner, outer = _fresh_pair()
    with jit.CompileLog() as log:
        assert outer(1.5) == 3.0
        assert outer(2) == 4.0  # a second signature of both
    mine = {k: v for k, v in log.kernels.items() if k.endswith(("_fresh_pair.<locals>.inner",
                                                                 "_fresh_pair.<locals>.outer"))}
    assert len(mine) == 2
    out = next(v for k, v in mine.items() if k.endswith("outer"))
    inn = next(v for k, v in mine.items() if k.endswith("inner"))
    assert out["compiles"] == 2 and inn["compiles"] == 2
    assert 0 < out["seconds"] < out["seconds_inclusive"]
    assert out["seconds_inclusive"] >= out["seconds"] + inn["seconds"] * 0.99
    assert log.total_s >= out["seconds_inclusive"] * 0.99
    # nothing is recorded once the log is closed
    inner2, outer2 = _fresh_pair()
    outer2(1.0)
    assert not any("outer" in k for k in log.kernels if k not in mine)


# --------------------------------------------------------------------------- njit: one signature per type


def test_a_kernel_called_with_constants_and_a_loop_from_0_compiles_once():
    """numba types a constant argument, and a loop variable that starts at a constant, as a literal
    while it infers the caller; colorproc.jit.njit compiles the callee for the plain type only."""

    @jit.njit
    def step(img, y, d, flag):
        return img[y] * d if flag else img[y]

    @jit.njit
    def band(img):
        total, y = 0.0, 0
        while y < img.shape[0]:
            total += step(img, y, 1, True) + step(img, y, -1, False)
            y += 2
        return total

    import numpy as np

    img = np.arange(6.0)
    assert band(img) == 2.0 * (0 + 2 + 4)  # rows 0, 2 and 4, each twice
    assert isinstance(band, jit.Kernel) and isinstance(step, numba.core.registry.CPUDispatcher)
    assert len(step.signatures) == 1
    assert not any(isinstance(t, numba.types.Literal) for t in step.signatures[0])
    assert [str(t) for t in step.signatures[0][1:]] == ["int64", "int64", "bool"]


def test_a_kernel_may_name_the_parameters_whose_constants_each_compile_a_variant():
    @jit.njit(literal=("d",))
    def step(x, d, k):
        return x * d + k

    @jit.njit
    def both(x):
        return step(x, 1, 2) + step(x, -1, 3)

    assert both(5.0) == (5.0 + 2) + (-5.0 + 3)
    kinds = sorted(str(sig[1]) for sig in step.signatures)
    assert kinds == ["Literal[int](-1)", "Literal[int](1)"]  # one variant per direction
    assert {str(sig[2]) for sig in step.signatures} == {"int64"}  # k: plain, though a constant too
    with pytest.raises(TypeError, match="no positional parameter 'e'"):
        jit.njit(literal=("e",))(lambda x, d: x)
    with pytest.raises(TypeError, match="no positional parameter 'k'"):  # keyword-only: no position
        jit.njit(literal=("k",))(lambda x, *rest, k=1: x)


def test_njit_keeps_numbas_options_and_refuses_signatures():
    @jit.njit(nogil=True, error_model="numpy")
    def div(a, b):
        return a / b

    assert div(1.0, 0.0) == float("inf")  # error_model numpy: no ZeroDivisionError
    assert div.targetoptions["nogil"] is True
    with pytest.raises(TypeError, match="no signatures"):
        jit.njit("float64(float64)")


def test_njit_gives_the_python_function_when_numba_is_disabled(monkeypatch):
    monkeypatch.setattr(numba.config, "DISABLE_JIT", True)

    def twice(x):
        return 2 * x

    assert jit.njit(cache=True)(twice) is twice


def test_compile_notice_says_it_once_and_only_when_compiling():
    said = []
    _, outer = _fresh_pair()
    outer(1.0)  # compiled before the notice is on
    with jit.compile_notice("tool", None, said.append):
        outer(2.0)  # already compiled for float64: nothing to say
        assert said == []
        outer(3)  # a new signature: compiles
        outer(True)  # and another: still said once
    assert said == ["tool: compiling kernels for first use; later runs skip this"]
    said.clear()
    _, outer = _fresh_pair()
    with jit.compile_notice("print-preview", 23.4, said.append):
        outer(1.0)
    assert said == ["print-preview: compiling kernels for first use, about 23 s; later runs skip this"]
    _, outer = _fresh_pair()
    outer(1.0)  # the listener is gone
    assert len(said) == 1


# --------------------------------------------------------------------------- ensure_cache


@pytest.fixture
def no_cache_dir(monkeypatch):
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    yield


def test_ensure_cache_leaves_a_writable_install_to_numba(no_cache_dir, tmp_path, monkeypatch):
    for p in jit.PACKAGES:
        (tmp_path / p).mkdir()
    monkeypatch.setattr(jit, "_ROOT", tmp_path)
    assert jit.ensure_cache() is None
    assert numba.config.CACHE_DIR == ""
    assert jit.cache_folder() == "__pycache__ beside the sources"


def test_ensure_cache_respects_the_users_choice(monkeypatch, tmp_path):
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(jit, "_ROOT", Path("/nonexistent-printkit-root"))
    assert jit.ensure_cache() is None
    assert jit.cache_folder() == str(tmp_path)


def _read_only_install(tmp_path, monkeypatch):
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        pytest.skip("root can write into read-only folders (the subprocess test below makes the install immutable, or runs it as another user)")
    for p in jit.PACKAGES:
        (tmp_path / "site" / p).mkdir(parents=True)
    for p in jit.PACKAGES:
        (tmp_path / "site" / p).chmod(0o555)
    monkeypatch.setattr(jit, "_ROOT", tmp_path / "site")


def test_ensure_cache_falls_back_to_a_private_temporary_folder(no_cache_dir, tmp_path, monkeypatch):
    _read_only_install(tmp_path, monkeypatch)
    home = tmp_path / "home"
    home.mkdir(mode=0o555)
    monkeypatch.setattr(jit, "_user_cache_root", lambda: home / ".cache" / "numba")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    try:
        chosen = jit.ensure_cache()
        assert chosen == str(tmp_path / "tmp" / f"printkit-numba-{os.getuid()}")
        assert numba.config.CACHE_DIR == chosen
        assert (os.stat(chosen).st_mode & 0o777) == 0o700
        # a folder of that name that others may write to is never used: a fresh one instead
        os.chmod(chosen, 0o777)
        monkeypatch.setattr(numba.config, "CACHE_DIR", "")
        other = jit.ensure_cache()
        assert other != chosen and Path(other).parent == tmp_path / "tmp"
        assert (os.stat(other).st_mode & 0o777) == 0o700
    finally:
        for p in jit.PACKAGES:
            (tmp_path / "site" / p).chmod(0o755)
        home.chmod(0o755)


_CHILD = """
import json, numpy as np
import colorproc, colorproc.jit, numba
from colorproc import _kernels as K
colorproc.convert(np.random.default_rng(0).random((8, 8, 3)), "rgb", "yiq")  # runs K.matrix3
print(json.dumps({"cache": colorproc.jit.cache_folder(), "config": numba.config.CACHE_DIR,
                  "hits": sum(K.matrix3.stats.cache_hits.values()),
                  "misses": sum(K.matrix3.stats.cache_misses.values())}))
"""


def _runnable_by(uid, gid) -> bool:
    try:
        return subprocess.run([sys.executable, "-c", "pass"], user=uid, group=gid, extra_groups=[],
                              capture_output=True, timeout=60).returncode == 0
    except OSError:
        return False


def _read_only(site: Path, home: Path):
    """Make the copied install ``site`` read-only for the child and return the keyword arguments that
    run it: as another user when this process is root and that user can run this interpreter, else
    (root) with every folder of the install immutable (``chattr +i``: not even root may create a
    file in it), else (not root) with the folders' write bits cleared. None: no way here."""
    for dirpath, _, filenames in os.walk(site):
        os.chmod(dirpath, 0o755)
        for f in filenames:
            os.chmod(os.path.join(dirpath, f), 0o644)
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        for dirpath, _, _ in os.walk(site):
            os.chmod(dirpath, 0o555)
        return {}
    import pwd

    try:
        nobody = pwd.getpwnam("nobody")
    except KeyError:
        nobody = None
    if nobody is not None and _runnable_by(nobody.pw_uid, nobody.pw_gid):
        os.chown(home, nobody.pw_uid, nobody.pw_gid)
        return {"user": nobody.pw_uid, "group": nobody.pw_gid, "extra_groups": []}
    chattr = shutil.which("chattr")
    if chattr is None:
        return None
    dirs = [dirpath for dirpath, _, _ in os.walk(site)]
    if subprocess.run([chattr, "+i", *dirs], capture_output=True).returncode != 0:
        return None
    probe = site / jit.PACKAGES[0] / "probe"
    try:
        probe.write_text("")
    except OSError:
        return {}
    probe.unlink()
    return None


def _thaw(site: Path) -> None:
    chattr = shutil.which("chattr")
    if chattr is not None and hasattr(os, "geteuid") and os.geteuid() == 0:
        subprocess.run([chattr, "-R", "-i", str(site)], capture_output=True)
    for dirpath, _, _ in os.walk(site):
        try:
            os.chmod(dirpath, 0o755)
        except OSError:
            pass


def test_a_read_only_install_caches_its_kernels_in_the_users_cache_folder():
    """The packages copied into a folder the running user cannot write (another user's install, or
    an immutable one), run by a user with a home of their own: the kernels are cached in the user's
    cache folder, nothing is written into the install, and the second run loads them from there."""
    import json

    base = Path(tempfile.mkdtemp(prefix="printkit-ro-"))
    site = base / "site"
    try:
        os.chmod(base, 0o755)
        for p in jit.PACKAGES:
            shutil.copytree(ROOT / p, site / p, ignore=shutil.ignore_patterns("__pycache__"))
        home = base / "home"
        home.mkdir()
        how = _read_only(site, home)
        if how is None:
            pytest.skip("cannot make a read-only install here (root without chattr, and no other user "
                        "that can run this interpreter)")
        env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "XDG_"))}
        env.update(HOME=str(home), PYTHONPATH=str(site), PYTHONDONTWRITEBYTECODE="1")
        runs = []
        for _ in range(2):
            out = subprocess.run([sys.executable, "-c", _CHILD], env=env, cwd=str(base), capture_output=True,
                                 text=True, timeout=600, **how)
            assert out.returncode == 0, out.stderr[-2000:]
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        first, second = runs
        cache_root = home / ".cache" / "numba"
        assert first["cache"] == str(cache_root) and first["config"] == ""
        assert list(cache_root.rglob("*.nbi")), "no index files in the user's cache folder"
        assert not [p for p in site.rglob("*") if p.suffix in (".nbi", ".nbc")], "the install was written to"
        assert first["misses"] >= 1 and first["hits"] == 0
        assert second["hits"] >= 1 and second["misses"] == 0
    finally:
        _thaw(site)
        shutil.rmtree(base, ignore_errors=True)


@pytest.mark.parametrize("quiet", [False, True])
def test_commands_say_once_that_they_compile_unless_quiet(capsys, quiet):
    from colorproc import commands

    parser = commands.Parser(prog="tool")
    parser.add_argument("--quiet", action="store_true")

    def body(args):
        _, outer = _fresh_pair()
        outer(1.0)
        outer(2)
        return 0

    rc = commands.run("tool", parser, body, ["--quiet"] if quiet else [], compile_estimate=lambda args: 12.2)
    err = capsys.readouterr().err
    assert rc == 0
    if quiet:
        assert err == ""
    else:
        assert err.splitlines() == ["tool: compiling kernels for first use, about 12 s; later runs skip this"]
