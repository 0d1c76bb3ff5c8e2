"""The benchmark harness on a tiny stand-in area: schema, medians, ratios, accuracy, outputs."""

from __future__ import annotations

import io
import json
import time
import types

import numpy as np
import pytest

from benchmarks import AREAS
from benchmarks import __main__ as cli
from benchmarks import harness
from benchmarks.harness import (
    SCHEMA,
    Case,
    Config,
    Contestant,
    Reference,
    lab_metric,
    max_abs_metric,
    run_area,
)


def _have_matplotlib() -> bool:
    # a real import: colour-science puts mock modules in sys.modules when matplotlib is missing
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    except ImportError:
        return False
    return True


HAVE_MPL = _have_matplotlib()

ROW_KEYS = {
    "case", "contestant", "role", "library", "version", "status", "note", "megapixels", "timed_on_mp",
    "scaled_from_crop", "median_s", "min_s", "max_s", "spread", "first_call_s", "cpu_utilisation", "repeat",
    "times_s",
    "mp_per_s", "ref_peer", "ratio_to_ref", "accuracy",
}


def _slow_double(x):
    time.sleep(0.003)
    return x * 2


def _broken(x):
    raise RuntimeError("boom")


def _standin_area():
    def build_cases(config):
        def src():
            return np.random.default_rng(config.seed).random(config.size + (3,), dtype=np.float32)

        ref = Reference("float64 doubling", lambda s: np.asarray(s, dtype=np.float64) * 2)
        yield Case(
            name="double",
            make_input=src,
            reference=ref,
            reference_peer="slow peer",
            contestants=[
                Contestant("ours", "printkit", lambda x: x * 2, role="ours"),
                Contestant("slow peer", "numpy", _slow_double),
                Contestant("half precision", "numpy", lambda x: (x * 2).astype(np.float16), slow=True),
                Contestant("missing", "printkit", None, role="ours", unavailable="not written yet"),
                Contestant("broken", "numpy", _broken),
            ],
        )
        yield Case(
            name="hue",
            make_input=src,
            reference=Reference("identity with a periodic first channel", lambda s: s.astype(np.float64),
                                max_abs_metric({0: 1.0})),
            reference_peer="wrap",
            contestants=[
                # 0.999 against 0.001 is 0.002 apart on a circle, not 0.998
                Contestant("wrap", "numpy", lambda x: np.concatenate([(x[..., :1] + 0.999) % 1, x[..., 1:]], -1)),
            ],
        )

    return types.SimpleNamespace(TITLE="stand-in", build_cases=build_cases)


@pytest.fixture(scope="module")
def standin_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    config = Config.make(quick=True, size=24, repeat=4, crop=16)
    stream = io.StringIO()
    result = run_area("standin", _standin_area(), config, out, stream=stream)
    return out, result, stream.getvalue()


def test_json_schema(standin_result):
    out, result, _ = standin_result
    data = json.loads((out / "standin.json").read_text(encoding="utf-8"))
    assert data["schema"] == SCHEMA
    assert data["area"] == "standin" and data["mode"] == "quick"
    for key in ("cpu_count", "numpy", "numba", "cv2", "cv2_threads", "numba_threads", "thread_env"):
        assert key in data["machine"], key
    for key in ("numpy", "numba", "cv2", "skimage", "colour"):
        assert isinstance(data["machine"][key], str), key
    assert data["machine"]["cv2_threads"] >= 1 and data["machine"]["numba_threads"] >= 1
    assert all(isinstance(r["version"], str) for r in data["rows"] if r["library"] != "printkit")
    assert data["date"][:2] == "20"
    assert data["settings"]["size"] == [24, 24] and data["settings"]["repeat"] == 4
    assert [c["name"] for c in data["cases"]] == ["double", "hue"]
    for row in data["rows"]:
        assert set(row) == ROW_KEYS, set(row) ^ ROW_KEYS
    names = [r["contestant"] for r in data["rows"] if r["case"] == "double"]
    assert names[-2:] == ["numpy copyto (out bytes)", "numpy copyto (in+out bytes)"]
    # no temp files are left behind by the atomic writes
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["standin.json"] + (["standin.png"] if HAVE_MPL else [])
    )


def _rows(result, case):
    return {r["contestant"]: r for r in result["rows"] if r["case"] == case}


def test_medians_min_and_scaling(standin_result):
    _, result, _ = standin_result
    rows = _rows(result, "double")
    for name in ("ours", "slow peer", "numpy copyto (out bytes)"):
        r = rows[name]
        assert r["status"] == "ok" and r["repeat"] == 4 and len(r["times_s"]) == 4
        assert r["median_s"] == pytest.approx(float(np.median(r["times_s"])))
        assert r["min_s"] == pytest.approx(min(r["times_s"]))
        assert r["min_s"] <= r["median_s"] <= r["max_s"]
        assert r["mp_per_s"] == pytest.approx(24 * 24 / 1e6 / r["median_s"])
        assert r["first_call_s"] > 0 and not r["scaled_from_crop"]
    # the slow contestant is timed on the 16x16 crop and scaled per megapixel, and says so
    half = rows["half precision"]
    assert half["scaled_from_crop"] and half["timed_on_mp"] == pytest.approx(16 * 16 / 1e6)
    assert half["median_s"] == pytest.approx(np.median(half["times_s"]) * (24 * 24) / (16 * 16))
    assert "timed on" in half["note"]


def test_ratios_to_the_reference_peer(standin_result):
    _, result, _ = standin_result
    rows = _rows(result, "double")
    peer = rows["slow peer"]
    assert peer["ratio_to_ref"] == pytest.approx(1.0)
    for r in rows.values():
        if r["median_s"] is not None:
            assert r["ratio_to_ref"] == pytest.approx(r["median_s"] / peer["median_s"])
    assert rows["ours"]["ratio_to_ref"] < 0.5  # a multiply against a 3 ms sleep


def test_accuracy_and_unavailable(standin_result):
    _, result, _ = standin_result
    rows = _rows(result, "double")
    assert rows["ours"]["accuracy"]["max_abs_error"] == 0.0
    assert rows["ours"]["accuracy"]["reference"] == "float64 doubling"
    assert 1e-5 < rows["half precision"]["accuracy"]["max_abs_error"] < 2e-3
    assert rows["missing"]["status"] == "not available" and rows["missing"]["median_s"] is None
    assert rows["missing"]["note"] == "not written yet"
    assert rows["broken"]["status"] == "error" and "boom" in rows["broken"]["note"]
    assert rows["numpy copyto (out bytes)"]["accuracy"] is None
    wrap = _rows(result, "hue")["wrap"]["accuracy"]
    assert wrap["max_abs_error"] == pytest.approx(0.001, abs=1e-6)


def test_markdown_table(standin_result):
    _, _, text = standin_result
    assert "| case | contestant | median ms | MP/s | ratio to peer | max error |" in text
    assert "| double | missing | – | – | – | not available |" in text
    assert "slow peer (peer)" in text


@pytest.mark.skipif(not HAVE_MPL, reason="matplotlib (the optional 'bench' extra) is not installed")
def test_chart_written(standin_result):
    out, result, _ = standin_result
    png = out / "standin.png"
    assert result["chart"] == "standin.png" and result["chart_skipped"] is None
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_chart_skipped_without_matplotlib(tmp_path, monkeypatch):
    import sys

    for mod in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import now raises ImportError
    stream = io.StringIO()
    result = run_area("standin", _standin_area(), Config.make(quick=True, size=8, repeat=1), tmp_path,
                      stream=stream)
    assert result["chart"] is None and "matplotlib" in result["chart_skipped"]
    assert (tmp_path / "standin.json").exists() and not (tmp_path / "standin.png").exists()
    assert "chart skipped" in stream.getvalue()


def test_lab_metric_delta_e():
    ref = np.zeros((2, 2, 3))
    got = ref.copy()
    got[0, 0] = [3.0, 4.0, 0.0]
    m = lab_metric()(got, ref)
    assert m["max_abs_error"] == 4.0 and m["delta_e76_max"] == pytest.approx(5.0)


def test_nan_is_counted():
    ref = np.zeros((4, 3))
    got = ref.copy()
    got[1, 2] = np.nan
    got[2, 0] = 0.5
    m = max_abs_metric()(got, ref)
    assert m["nan_count"] == 1 and m["max_abs_error"] == 0.5


def test_cli_list_and_unknown_area(capsys):
    assert cli.main(["--list"]) == 0
    assert "colorproc" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        cli.main(["no-such-area"])
    assert exc.value.code == 2
    assert "valid areas: " + ", ".join(AREAS) in capsys.readouterr().err


def test_colorproc_area_builds_its_cases():
    import importlib

    area = importlib.import_module(AREAS["colorproc"])
    cases = list(area.build_cases(Config.make(quick=True, size=8)))
    assert len(cases) >= 11
    for case in cases:
        names = [c.name for c in case.contestants]
        assert case.reference_peer in names and len(set(names)) == len(names)
        assert any(c.role == "ours" for c in case.contestants)


def test_rounds_interleave_contestants():
    from benchmarks.harness import run_case

    calls: list[str] = []

    def recorder(name):
        def fn(x):
            calls.append(name)
            return x

        return fn

    case = Case(
        name="order",
        make_input=lambda: np.zeros((4, 4, 3), np.float32),
        reference_peer="b",
        contestants=[Contestant(n, "numpy", recorder(n)) for n in "abc"],
        copy_floors=False,
    )
    _, rows = run_case(case, Config.make(quick=True, size=4, repeat=3))
    assert calls[:3] == ["a", "b", "c"]  # warm-ups
    assert calls[3:] == ["a", "b", "c", "b", "c", "a", "c", "a", "b"]  # rounds, rotating
    assert all(r["repeat"] == 3 and r["first_call_s"] is not None for r in rows)


def test_quality_scores_are_shown_and_charted(tmp_path):
    """A metric that returns a score (halftone quality) is printed as such and drawn on a linear axis."""
    row = {"status": "ok", "accuracy": {"score": 38.9312, "score_name": "HVS-PSNR dB"}}
    assert harness._err_text(row) == "HVS-PSNR dB 38.93"
    if HAVE_MPL:
        result = {
            "area": "q", "mode": "quick", "date": "2026-01-01T00:00:00", "settings": {"size": [8, 8]},
            "cases": [{"name": "c"}],
            "rows": [
                {"case": "c", "contestant": "ours", "library": "printkit", "role": "ours", "mp_per_s": 10.0,
                 "scaled_from_crop": False, "accuracy": {"score": 38.0, "score_name": "HVS-PSNR dB"}},
                {"case": "c", "contestant": "peer", "library": "Pillow", "role": "peer", "mp_per_s": 5.0,
                 "scaled_from_crop": False, "accuracy": {"score": 37.0, "score_name": "HVS-PSNR dB"}},
            ],
        }
        harness.write_chart(result, tmp_path / "q.png")
        assert (tmp_path / "q.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_render_area_squeezes_depth_but_not_the_picture():
    import render3d
    from benchmarks.render_bench import _squeezed
    from render3d.camera import project

    scene = render3d.scenes.load("random-triangles", n=50, seed=2)
    flat = render3d.flatten(_squeezed(scene, 0.02))
    cam = scene.camera
    d = (flat.tri_vertices.reshape(-1, 3) - cam.eye) @ cam.forward
    assert d.max() - d.min() <= 0.02 + 1e-9
    # every vertex projects where it did: the same picture, crowded in depth
    orig = render3d.flatten(scene).tri_vertices.reshape(-1, 3)
    np.testing.assert_allclose(project(cam, flat.tri_vertices.reshape(-1, 3), 64, 64)[:, :2],
                               project(cam, orig, 64, 64)[:, :2], atol=1e-9)


def test_render_area_is_registered_with_its_own_runner():
    import importlib

    from benchmarks import AREAS

    mod = importlib.import_module(AREAS["render"])
    assert callable(mod.run) and mod.TITLE


def test_gi_area_error_metric_and_registration(tmp_path):
    import importlib

    from benchmarks import AREAS
    from benchmarks.mitsuba_ref import rel_rmse as _err

    mod = importlib.import_module(AREAS["gi"])
    assert callable(mod.run) and mod.TITLE
    ref = np.ones((4, 4, 3))
    mask = np.ones((4, 4), bool)
    assert _err(ref, ref, mask) == 0.0
    assert _err(ref * 1.1, ref, mask) == pytest.approx(0.1)


def test_the_readme_tables_are_the_committed_results():
    """benchmarks/README.md's measured tables are generated from benchmarks/results (python -m
    benchmarks.tables): each block equals its area's table of the committed file, and every area
    has one, so a table cannot drift from the results it shows."""
    from benchmarks import tables

    text = tables.README.read_text(encoding="utf-8")
    assert sorted(tables.blocks(text)) == sorted(tables.TABLES)
    refreshed, changed = tables.refresh(text)
    assert changed == [], f"out of date: {changed}; run python -m benchmarks.tables"
    assert refreshed == text


def test_a_table_block_that_names_the_wrong_file_is_refused():
    from benchmarks import tables

    bad = ("<!-- table gi: generated from results/halftone.json by python -m benchmarks.tables; do not edit -->\n"
           "<!-- end table gi -->")
    with pytest.raises(ValueError, match="does not pair"):
        tables.refresh(bad)
