"""pytest for the egoflow module (run by ctest as python_pytest; PYTHONPATH, EGOFLOW_TOOL and
EGOFLOW_SAMPLE come from CMake)."""
import csv
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import egoflow

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "examples", "python"))
from frame_by_frame import feed_like_replay, raspivid_fields  # noqa: E402  (the example is the helper)

SAMPLE = os.environ["EGOFLOW_SAMPLE"]
TOOL = os.environ["EGOFLOW_TOOL"]


def cli_csv(tmp_path, source, *flags):
    out = tmp_path / f"{source}.csv"
    subprocess.run([TOOL, "replay", SAMPLE, "--source", source, "-q", "-o", str(out), *flags], check=True, capture_output=True)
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
    with pytest.raises(ValueError, match=r"motion source .lidar.: expected vectors\[:FILE\], h264"):
        egoflow.replay(SAMPLE, source="lidar")
    with pytest.raises(KeyError):
        egoflow.score(SAMPLE, {"t_s": np.zeros(3)})


def test_options_are_the_table_the_cli_and_the_stub_use(tmp_path):
    """replay()'s keywords are egoflow replay's flags (the same table): the same rows, bit for bit."""
    d = egoflow.replay(SAMPLE, dequantise=False, vector_sigma_px=0.4, gyro_time_offset_s=0.002, slope_sigma_deg=0.5)
    rows = cli_csv(tmp_path, "vectors", "--no-dequantise", "--vector-sigma", "0.4", "--gyro-time-offset-ms", "2",
                   "--slope-sigma-deg", "0.5")
    assert np.array_equal(d["vx_mps"], np.array([float(r["vx_mps"]) for r in rows]))
    assert not np.array_equal(d["vx_mps"], egoflow.replay(SAMPLE)["vx_mps"])  # the options did something
    names = [o["name"] for o in egoflow.estimator_options()]
    assert "vector_sigma_px" in names and "use_gyro" in names
    # The stub lists exactly the table's keywords (replay: all; the estimator: all but replay's own).
    import ast
    with open(os.path.join(os.path.dirname(egoflow.__file__), "egoflow.pyi")) as f:  # beside the module, as installed
        stub = ast.parse(f.read())
    fns = {n.name: n for n in ast.walk(stub) if isinstance(n, ast.FunctionDef)}
    init = next(n for n in ast.walk(stub) if isinstance(n, ast.ClassDef) and n.name == "EgoMotionEstimator").body
    init = next(n for n in init if isinstance(n, ast.FunctionDef) and n.name == "__init__")
    assert [a.arg for a in fns["replay"].args.kwonlyargs] == names
    assert [a.arg for a in init.args.kwonlyargs] == [o["name"] for o in egoflow.estimator_options() if not o["replay_only"]]
    cam = egoflow.Camera(480, 480, 500.0, 500.0, 239.5, 239.5, 30.0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'use_gyro'.*options: model, single_precision"):
        egoflow.EgoMotionEstimator(cam, use_gyro=False)
    with pytest.raises(TypeError, match="vector_sigma_px: expected a number, found str"):
        egoflow.replay(SAMPLE, vector_sigma_px="0.4")
    with pytest.raises(ValueError, match="vector_sigma_px: expected a positive number, found -1"):
        egoflow.replay(SAMPLE, vector_sigma_px=-1)
    with pytest.raises(ValueError, match="gyro calibration needs both"):
        egoflow.replay(SAMPLE, gyro_bias_dps=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="camera_R_gyro: expected 9 numbers, found 3"):
        egoflow.EgoMotionEstimator(cam, camera_R_gyro=np.eye(3)[0])


def test_read_recording():
    r = egoflow.read_recording(SAMPLE)
    assert r["camera"]["width_px"] == 480 and len(r["frame_t_s"]) == 600
    assert set(r["gyro"]) == {"t_s", "wx_rps", "wy_rps", "wz_rps"}
    assert np.all(np.diff(r["gyro"]["t_s"]) > 0)
    assert r["truth"] is not None and len(r["truth"]["t_s"]) == 600
    assert r["gyro_calibration"] is None


def test_the_gil_is_released_during_a_replay():
    done = threading.Event()
    failed = []
    ticks = 0

    def work():
        try:
            egoflow.replay(SAMPLE, source="frames")  # ~1 s of C++
        except Exception as e:  # a build without OpenCV: reported below, not waited out
            failed.append(e)
        finally:
            done.set()

    th = threading.Thread(target=work)
    t0 = time.perf_counter()
    th.start()
    while not done.is_set():
        ticks += 1  # Python runs while the replay does
        time.sleep(0.001)
    th.join()
    assert not failed, failed
    elapsed = time.perf_counter() - t0
    assert elapsed > 0.1
    assert ticks > 0.3 * elapsed / 0.001 * 0.5  # far more than a held GIL would allow (~0)


def cut_copy(tmp_path, vectors_cut_bytes, gyro_cut_chars):
    d = tmp_path / "cut"
    d.mkdir()
    for f in os.listdir(SAMPLE):
        (d / f).write_bytes(open(os.path.join(SAMPLE, f), "rb").read())
    v = (d / "vectors.bin").read_bytes()
    (d / "vectors.bin").write_bytes(v[: len(v) - vectors_cut_bytes])
    g = (d / "gyro.csv").read_bytes()
    (d / "gyro.csv").write_bytes(g[: len(g) - gyro_cut_chars])
    return d


def test_a_cut_recording_replays_with_a_warning(tmp_path):
    # Cut as a power loss cuts: vectors.bin 1880 bytes into its last frame, gyro.csv mid-line.
    d = cut_copy(tmp_path, 3720 - 1880, 20)
    with pytest.warns(egoflow.RecordingCutWarning, match=r"recording cut: .*599 frames.*vectors.bin: byte offset 2224560.*gyro.csv"):
        est = egoflow.replay(str(d))
    assert len(est["t_s"]) == 598 and est["valid"].all()
    with pytest.warns(egoflow.RecordingCutWarning, match="recording cut"):
        r = egoflow.read_recording(str(d))
    assert len(r["frame_t_s"]) == 599 and r["gyro"]["t_s"][-1] < 20.465
    # Damage in the middle is still an error, naming the line.
    lines = (d / "gyro.csv").read_text().split("\n")
    lines[100] = "1.0,x,2,3"
    (d / "gyro.csv").write_text("\n".join(lines))
    with pytest.raises(egoflow.FormatError, match="gyro.csv:101"):
        egoflow.replay(str(d))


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


def sample_fields():
    return raspivid_fields(SAMPLE)


run_like_replay = feed_like_replay


@pytest.mark.parametrize("single", [False, True])
def test_the_estimator_frame_by_frame_equals_replay(single):
    cam, fields = sample_fields()
    rec = egoflow.read_recording(SAMPLE)
    est = egoflow.EgoMotionEstimator(cam, single_precision=single)
    assert est.single_precision == single
    got = run_like_replay(est, rec, fields)
    want = egoflow.replay(SAMPLE, single_precision=single)
    assert len(got) == len(want["t_s"]) == 599
    # replay's arrays hold the CSV's printed digits: equal to half a unit of the last one.
    for key, ulp in [("vx_mps", 1e-6), ("vy_mps", 1e-6), ("yaw_rate_rps", 1e-7), ("x_m", 1e-5), ("y_m", 1e-5)]:
        v = np.array([e[key] for e in got])
        assert np.max(np.abs(v - want[key])) <= 0.5 * ulp + 1e-12, key
    assert [e["status"] for e in got] == list(want["status"])
    assert np.array_equal(np.array([e["valid"] for e in got]), want["valid"])
    est.reset()  # a new flight: the same again
    again = run_like_replay(est, rec, fields)
    assert [e["x_m"] for e in again] == [e["x_m"] for e in got]


def test_the_estimator_takes_bytes_and_any_layout_and_refuses_the_wrong_field():
    cam, fields = sample_fields()
    rec = egoflow.read_recording(SAMPLE)
    ref = run_like_replay(egoflow.EgoMotionEstimator(cam), rec, fields[:60])
    as_bytes = run_like_replay(egoflow.EgoMotionEstimator(cam), rec, fields[:60], lambda f: f.view(np.uint8).ravel())
    strided = np.zeros((fields.shape[0], fields.shape[1] * 2, fields.shape[2]), dtype=egoflow.raspivid_dtype)
    strided[:, ::2] = fields
    as_view = run_like_replay(egoflow.EgoMotionEstimator(cam), rec, strided[:60, ::2])  # copied
    for e in (as_bytes, as_view):
        assert [x["vx_mps"] for x in e[:59]] == [x["vx_mps"] for x in ref[:59]]
    est = egoflow.EgoMotionEstimator(cam)
    est.update(0.0, None, reason="first_frame")
    with pytest.raises(ValueError, match="raspivid_dtype"):
        est.update(0.033, np.zeros((30, 31), dtype=np.int16))
    with pytest.raises(ValueError, match=r"expected \(30, 31\) raspivid records for a 480x480 camera"):
        est.update(0.033, np.zeros((30, 30), dtype=egoflow.raspivid_dtype))
    with pytest.raises(ValueError, match="expected 3720 bytes"):
        est.update(0.033, np.zeros(100, dtype=np.uint8))
    with pytest.raises(ValueError, match="not a status name"):
        est.update(0.033, None, reason="sunny")
    with pytest.raises(ValueError, match="different lengths"):
        est.add_gyro(np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="expected se2 or similarity"):
        egoflow.EgoMotionEstimator(cam, model="affine")


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_the_estimator_on_partition_arrays_recovers_a_translation(dtype):
    cam = egoflow.Camera(480, 480, 500.0, 500.0, 239.5, 239.5, 30.0)
    est = egoflow.EgoMotionEstimator(cam, fixed_height_m=1.0)
    unguarded_est = egoflow.EgoMotionEstimator(cam, fixed_height_m=1.0, plain_fit_guard=False)
    t_g = np.arange(-0.5, 2.0, 0.005)
    for x in (est, unguarded_est):
        assert x.add_gyro(t_g, 0 * t_g, 0 * t_g, 0 * t_g) == len(t_g)
        x.update(0.0, None, reason="first_frame")
    ys, xs = np.mgrid[8:480:16, 8:480:16]
    centre = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(dtype)
    rng = np.random.default_rng(3)
    v, flags, unguarded = [], [], []
    for k in range(1, 31):
        d = np.tile(np.array([-3.0, 1.5]), (len(centre), 1)) + rng.normal(0, 0.05, centre.shape)
        e = est.update_vectors(k / 30.0, centre, d.astype(dtype), weights=np.ones(len(centre), dtype=dtype))
        v.append((e["vx_mps"], e["vy_mps"], e["yaw_rate_rps"], e["valid"]))
        flags.append(e["flags"])
        u = unguarded_est.update_vectors(k / 30.0, centre, d.astype(dtype), weights=np.ones(len(centre), dtype=dtype))
        unguarded.append(u["flags"])
    v = np.array(v[5:])
    # Current -> previous (-3, 1.5) px per frame: the ground's image moves right and up, so the camera
    # moves left and down the image: (-0.18, 0.09) m/s at f = 500 px, h = 1 m, 30 fps. 900 vectors of
    # 0.05 px noise: σ(v) ≈ 0.05/30 px per frame → 0.0001 m/s; bounds 20x that.
    assert v[:, 3].all()
    assert np.all(np.abs(v[:, 0] + 0.18) < 0.002) and np.all(np.abs(v[:, 1] - 0.09) < 0.002)
    assert np.all(np.abs(v[:, 2]) < 0.002)
    # Level ground: no evidence for a tilt, so the plain fit (flag 256 plain_fit, not 128 ground_tilt;
    # docs/recording-format.md) on all but the few frames whose pooled chi2 passes its 95 % point by
    # chance; without the guard the tilt fit on every frame.
    flags, unguarded = np.array(flags[5:]), np.array(unguarded[5:])
    assert np.mean(flags & 256 != 0) > 0.8 and not np.any((flags & 256 != 0) & (flags & 128 != 0))
    assert np.all(unguarded & 128 != 0) and not np.any(unguarded & 256 != 0)


def test_camera_from_yaml_and_its_errors(tmp_path):
    cam = egoflow.Camera.from_yaml(os.path.join(SAMPLE, "camera.yaml"))
    assert (cam.width_px, cam.height_px, cam.fx, cam.fy, cam.cx, cam.fps) == (480, 480, 530.0, 530.0, 239.5, 30.0)
    assert "480x480" in repr(cam)
    bad = tmp_path / "camera.yaml"
    bad.write_text("%YAML:1.0\n---\nimage_width: wide\n")
    with pytest.raises(egoflow.FormatError, match="camera.yaml"):
        egoflow.Camera.from_yaml(str(bad))
    with pytest.raises(ValueError, match="positive"):
        egoflow.Camera(0, 480, 500.0, 500.0, 0.0, 0.0)


@pytest.mark.skipif(not hasattr(egoflow, "BlockMatcher"), reason="this build has no opencv component")
def test_the_block_matcher_on_numpy_images():
    rng = np.random.default_rng(11)
    base = rng.integers(0, 256, (512, 512)).astype(np.float32)
    k = np.array([1, 4, 6, 4, 1], np.float32) / 16  # a smooth texture: something to match sub-pixel
    for axis in (0, 1):
        base = np.apply_along_axis(lambda r: np.convolve(r, k, mode="same"), axis, base)
    prev = np.clip(base[:480, :480], 0, 255).astype(np.uint8)
    curr = np.clip(np.roll(base, (2, -3), axis=(0, 1))[:480, :480], 0, 255).astype(np.uint8)  # content moved (-3, +2)
    bm = egoflow.BlockMatcher()
    m = bm.match(prev, curr)
    assert m["displacement_xy"].shape == (m["rows"] * m["cols"], 2) == (900, 2)
    ok = m["valid"]
    assert ok.sum() > 600
    # Current -> previous: a point of curr was 3 px right and 2 px up in prev.
    med = np.median(m["displacement_xy"][ok], axis=0)
    assert abs(med[0] - 3.0) < 0.05 and abs(med[1] + 2.0) < 0.05
    wide = np.zeros((480, 640), np.uint8)
    wide[:, :480] = curr
    m2 = bm.match(prev, wide[:, :480])  # a strided view (rows 640 bytes apart): read in place
    assert np.array_equal(m2["displacement_xy"], m["displacement_xy"])
    with pytest.raises(ValueError, match="2-D uint8"):
        bm.match(prev.astype(np.float32), curr)
    with pytest.raises(ValueError, match="different sizes"):
        bm.match(prev, curr[:240])
