"""pytest for the egoflow module (run by ctest as python_pytest; PYTHONPATH, EGOFLOW_TOOL and
EGOFLOW_SAMPLE come from CMake)."""
import csv
import os
import subprocess
import threading
import time

import numpy as np
import pytest

import egoflow

SAMPLE = os.environ["EGOFLOW_SAMPLE"]
TOOL = os.environ["EGOFLOW_TOOL"]


def cli_csv(tmp_path, source):
    out = tmp_path / f"{source}.csv"
    subprocess.run([TOOL, "replay", SAMPLE, "--source", source, "-q", "-o", str(out)], check=True, capture_output=True)
    with open(out) as f:
        rows = list(csv.DictReader(f))
    return rows


@pytest.mark.parametrize("source", ["vectors", "h264", "frames"])
def test_replay_equals_the_cli_csv_bit_for_bit(tmp_path, source):
    d = egoflow.replay(SAMPLE, source=source)
    rows = cli_csv(tmp_path, source)
    assert len(d["t_s"]) == len(rows) == 599
    for name in rows[0]:
        if name == "status":
            assert list(d["status"]) == [r["status"] for r in rows]
        elif name == "valid":
            assert d["valid"].dtype == np.bool_
            assert list(d["valid"]) == [r["valid"] == "1" for r in rows]
        else:
            want = np.array([float(r[name]) for r in rows])
            assert d[name].dtype == np.float64
            assert np.array_equal(d[name], want), name  # same text, same double


def test_score_equals_the_cli_table():
    s = egoflow.score(SAMPLE, egoflow.replay(SAMPLE))
    out = subprocess.run([TOOL, "replay", SAMPLE, "-q"], check=True, capture_output=True, text=True).stdout
    row = [l for l in out.splitlines() if l.startswith("| sample |")][0].split("|")
    assert s["pairs"] == int(row[2]) and s["valid"] == int(row[3])
    assert f"{s['mean_velocity_error_mps']:.4f}" == row[4].strip()
    assert f"{s['yaw_rate_rms_dps']:.3f}" == row[6].strip()


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fit_field_recovers_the_motion_despite_outliers(dtype):
    rng = np.random.default_rng(7)
    cur = rng.uniform(0, 480, (300, 2))
    a, t = 0.04, np.array([3.5, -2.25])
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    prev = cur @ R.T + t + rng.normal(0, 0.1, cur.shape)
    bad = rng.choice(300, 90, replace=False)
    prev[bad] += rng.uniform(-40, 40, (90, 2))
    f = egoflow.fit_field_se2(cur.astype(dtype), prev.astype(dtype))
    assert f["ok"] and f["status"] == "ok"
    # 0.1 px noise over ~210 inliers: σ(t) ≈ 0.1/√210 ≈ 0.007 px; bounds ~10σ.
    assert abs(f["translation"][0] - 3.5) < 0.07 and abs(f["translation"][1] + 2.25) < 0.07
    assert abs(f["angle_rad"] - a) < 3e-4
    assert f["inliers"].dtype == np.bool_ and f["inliers"].shape == (300,)
    assert not f["inliers"][bad[np.linalg.norm(prev[bad] - (cur[bad] @ R.T + t), axis=1) > 5]].any()
    assert f["covariance"].shape == (3, 3) and np.all(np.isfinite(f["covariance"]))
    s = egoflow.fit_field_sim2(cur, prev * 1.0)
    assert s["ok"] and abs(s["scale"] - 1.0) < 1e-3


def test_fit_takes_any_layout_and_refuses_wrong_shapes():
    cur = np.asfortranarray(np.random.default_rng(1).uniform(0, 100, (50, 2)))
    assert egoflow.fit_field_se2(cur, cur + [1.0, 2.0])["ok"]  # Fortran order: copied
    assert egoflow.fit_field_se2(cur[::2], cur[::2] + 1.0)["ok"]  # a strided view: copied
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        egoflow.fit_field_se2(np.zeros((5, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="different numbers"):
        egoflow.fit_field_se2(np.zeros((5, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="weights"):
        egoflow.fit_field_se2(cur, cur, weights=np.ones(3))


def test_errors_carry_the_cpp_message(tmp_path):
    with pytest.raises(ValueError, match="camera.yaml: cannot open"):
        egoflow.replay(str(tmp_path / "missing"))
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in ("camera.yaml", "frames.pts", "gyro.csv", "range.csv"):
        (bad / f).write_bytes(open(os.path.join(SAMPLE, f), "rb").read())
    (bad / "vectors.bin").write_bytes(b"\x00" * 1000)
    with pytest.raises(ValueError, match="vectors.bin"):
        egoflow.replay(str(bad))
    with pytest.raises(ValueError, match="expected vectors, h264 or frames"):
        egoflow.replay(SAMPLE, source="lidar")
    with pytest.raises(KeyError):
        egoflow.score(SAMPLE, {"t_s": np.zeros(3)})


def test_read_recording():
    r = egoflow.read_recording(SAMPLE)
    assert r["camera"]["width_px"] == 480 and len(r["frame_t_s"]) == 600
    assert set(r["gyro"]) == {"t_s", "wx_rps", "wy_rps", "wz_rps"}
    assert np.all(np.diff(r["gyro"]["t_s"]) > 0)
    assert r["truth"] is not None and len(r["truth"]["t_s"]) == 600


def test_the_gil_is_released_during_a_replay():
    done = threading.Event()
    ticks = 0

    def work():
        egoflow.replay(SAMPLE, source="frames")  # ~1 s of C++
        done.set()

    th = threading.Thread(target=work)
    t0 = time.perf_counter()
    th.start()
    while not done.is_set():
        ticks += 1  # Python runs while the replay does
        time.sleep(0.001)
    th.join()
    elapsed = time.perf_counter() - t0
    assert elapsed > 0.1
    assert ticks > 0.3 * elapsed / 0.001 * 0.5  # far more than a held GIL would allow (~0)


def test_to_pandas_or_a_clear_import_error():
    d = egoflow.replay(SAMPLE)
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError):
            egoflow.to_pandas(d)
        return
    df = egoflow.to_pandas(d)
    assert df.shape[0] == 599 and "vx_mps" in df.columns and "_warnings" not in df.columns
