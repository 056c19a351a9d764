"""Solution writers: content, round trip, atomicity."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from terranav.core.exceptions import InputError
from terranav.io import atomic_open, writers
from terranav.core.types import Trajectory


@pytest.fixture
def traj():
    n = 50
    t = 1000.0 + 0.1 * np.arange(n)
    lla = np.column_stack([np.radians(49.0 + 1e-5 * np.arange(n)), np.radians(np.full(n, 8.4)), np.full(n, 116.0)])
    v = np.tile([10.0, 1.0, -0.1], (n, 1))
    rpy = np.column_stack([np.full(n, 0.01), np.full(n, -0.02), np.linspace(-3.1, 3.1, n)])
    return Trajectory(t, lla, v, rpy, source="test", time_base="test seconds",
                      std={"pos_ned": np.full((n, 3), 0.5), "rpy": np.full((n, 3), np.radians(0.1)),
                           "pos_horizontal": np.full(n, 0.03)}, extra={"numsats": np.full(n, 9.0)})


def test_csv_columns_and_roundtrip(traj, tmp_path):
    p = tmp_path / "sol.csv"
    writers.write_csv(p, traj)
    header = p.read_text().splitlines()[0].split(",")
    assert tuple(header[:10]) == writers.BASE_COLUMNS
    assert header[10:] == ["std_pos_n_m", "std_pos_e_m", "std_pos_d_m", "std_roll_deg", "std_pitch_deg",
                           "std_yaw_deg", "std_pos_horizontal_m"]
    back = writers.read_csv(p)
    assert np.allclose(back.lla[:, :2], traj.lla[:, :2], atol=1e-12) and np.allclose(back.v_n, traj.v_n)
    assert np.allclose(back.rpy, traj.rpy, atol=1e-9)
    assert np.allclose(back.std["rpy"], np.radians(0.1))
    first = p.read_text().splitlines()[1].split(",")
    assert float(first[1]) == pytest.approx(49.0) and float(first[13]) == pytest.approx(0.1)
    writers.write_csv(p, traj, include_extra=True)
    assert p.read_text().splitlines()[0].endswith(",numsats")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["sol.csv"]


def test_parquet(traj, tmp_path):
    import pyarrow.parquet as pq
    p = tmp_path / "sol.parquet"
    writers.write_parquet(p, traj)
    tab = pq.read_table(p)
    assert tab.column_names[:10] == list(writers.BASE_COLUMNS)
    assert np.allclose(tab.column("lat_deg").to_numpy(), np.degrees(traj.lla[:, 0]))
    assert tab.schema.metadata[b"terranav.time_base"] == b"test seconds"


def test_kml_and_geojson(traj, tmp_path):
    k = tmp_path / "sol.kml"
    writers.write_kml(k, traj, name="a & b")
    root = ET.parse(k).getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2", "gx": "http://www.google.com/kml/ext/2.2"}
    assert root.find("k:Document/k:name", ns).text == "a & b"
    track = root.find(".//gx:Track", ns)
    coords = [c.text for c in track.findall("gx:coord", ns)]
    assert len(coords) == len(track.findall("k:when", ns)) == 50
    lon, lat, h = map(float, coords[0].split())
    assert (lon, lat, h) == pytest.approx((8.4, 49.0, 116.0))
    g = tmp_path / "sol.geojson"
    writers.write_geojson(g, traj, points=True, max_points=10)
    doc = json.loads(g.read_text())
    assert doc["type"] == "FeatureCollection"
    line = doc["features"][0]["geometry"]
    assert line["type"] == "LineString" and len(line["coordinates"]) == 10
    assert line["coordinates"][0] == pytest.approx([8.4, 49.0, 116.0])
    assert len(doc["features"]) == 11
    writers.write_solution(tmp_path / "x.json", traj)
    with pytest.raises(InputError):
        writers.write_solution(tmp_path / "x.txt", traj)


def test_atomic_no_partial_file(traj, tmp_path):
    p = tmp_path / "sol.csv"
    p.write_text("old content\n")
    with pytest.raises(RuntimeError):
        with atomic_open(p) as f:
            f.write("half")
            raise RuntimeError("disk full")
    assert p.read_text() == "old content\n"
    assert [x.name for x in tmp_path.iterdir()] == ["sol.csv"]
    bad = traj.slice(slice(None))
    bad.lla[5, 0] = np.nan
    for fn in (writers.write_csv, writers.write_parquet, writers.write_kml, writers.write_geojson):
        with pytest.raises(InputError) as e:
            fn(p, bad)
        assert e.value.line == 6
    assert p.read_text() == "old content\n"
    assert [x.name for x in tmp_path.iterdir()] == ["sol.csv"]
    # a bad std column is rejected before any file is created
    bad2 = traj.slice(slice(None))
    bad2.std["pos_ned"] = np.ones((3, 3))
    with pytest.raises(InputError):
        writers.write_parquet(tmp_path / "n.parquet", bad2)
    assert [x.name for x in tmp_path.iterdir()] == ["sol.csv"]
    with pytest.raises(InputError):
        writers.write_csv(tmp_path / "missing_dir" / "a.csv", traj)


# ------------------------------------------------------------------ block formatting (_numfmt)
def _hard_values(rng, n=4000):
    """Values that stress decimal rounding: every magnitude, exact binary ties, decimal-looking
    numbers, values just below a power of ten, powers of ten, zeros, non-finite, extremes."""
    edge = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 1e300, -1e-310, 5e-324, 2.0 ** 62, 1e22, 0.5, 1.5, 2.5,
                     1.03125, -1.03125, 456250.005, 1.7e9 + 0.123456789, 9.9999999995, 99999.99995, 1e-5, 1e-4,
                     9.99999999995e-5, 1e9, 999999999.95, 123456789012345.6, 0.1, 0.3, 1 / 3])
    parts = [edge,
             rng.standard_normal(n) * 10.0 ** rng.integers(-25, 25, n),
             np.round(rng.standard_normal(n) * 1e4) / 2.0 ** rng.integers(0, 14, n),
             np.array([round(v, int(k)) for v, k in zip(rng.standard_normal(n), rng.integers(0, 13, n))]),
             (1 - 1e-11) * 10.0 ** rng.integers(-10, 12, n) * (1 + rng.integers(-3, 4, n) * 2.2e-16),
             10.0 ** rng.integers(-25, 25, n).astype(float)]
    return np.concatenate(parts)


@pytest.mark.parametrize("spec", ["%.9f", "%.11f", "%.4f", "%.1f", "%.15f", "%.10g", "%.1g", "%.6g", "%.15g",
                                  "%.12e", "%.0e", "%.14e", "%.17g"])
def test_block_formatting_is_percent_operator(spec):
    from terranav.io._numfmt import format_rows

    x = _hard_values(np.random.default_rng(abs(hash(spec)) % 2 ** 32))
    got = format_rows([x], [spec]).decode("ascii").split("\n")
    assert got[-1] == ""
    want = [spec % float(v) for v in x]
    bad = [(float(v), g, w) for v, g, w in zip(x, got[:-1], want) if g != w]
    assert not bad, bad[:5]


def test_block_formatting_rows_and_separator():
    from terranav.io._numfmt import format_rows, write_rows
    import io

    a, b = np.array([1.5, -0.0, np.nan]), np.array([2e-7, 123.25, -np.inf])
    assert format_rows([a, b], ["%.3f", "%.4g"], " ") == b"1.500 2e-07\n-0.000 123.2\nnan -inf\n"
    buf = io.BytesIO()
    write_rows(buf, [np.arange(10.0), np.arange(10.0) / 7], ["%.1f", "%.5e"], ",", chunk_rows=3)
    assert buf.getvalue().decode() == "".join("%.1f,%.5e\n" % (k, k / 7) for k in range(10))
    with pytest.raises(ValueError):
        format_rows([a], ["%.3f", "%.3f"])


@pytest.mark.parametrize("py_below,threads", [(0, 1), (0, 3), (10 ** 9, 1)])
def test_csv_text_is_the_rowwise_format(tmp_path, monkeypatch, py_below, threads):
    """write_csv formats whole blocks (or, small, through ``%``), ``threads`` blocks of 256
    rows at once; the text is what the row-by-row ``%`` writer gave."""
    from terranav.io import _numfmt

    if py_below:
        monkeypatch.setattr(_numfmt, "_kernel_ready", lambda: False)    # as in a first run
    monkeypatch.setattr(_numfmt, "PY_BELOW_VALUES", py_below)
    monkeypatch.setattr(_numfmt, "FORMAT_THREADS", threads)
    if threads > 1:
        monkeypatch.setattr(_numfmt, "CHUNK_ROWS", 256)
    rng = np.random.default_rng(3)
    n = 3000
    t = 456250.0 + 0.005 * np.arange(n)
    lla = np.column_stack([np.radians(30.4 + 1e-6 * rng.standard_normal(n)), np.radians(114.47 + np.zeros(n)),
                           21.0 + rng.standard_normal(n)])
    v = rng.standard_normal((n, 3)) * 10.0 ** rng.integers(-12, 3, (n, 3))
    v[0] = [0.0, -0.0, 1e-300]
    rpy = np.radians(rng.uniform(-180, 180, (n, 3)) * [0.01, 0.01, 1])
    std = {"pos_ned": np.abs(rng.standard_normal((n, 3))), "att": np.full((n, 3), np.nan)}
    std["att"][1::2] = 1e-3
    tr = Trajectory(t, lla, v, rpy, source="test", std=std)
    p = tmp_path / "s.csv"
    writers.write_csv(p, tr)
    cols = writers.solution_columns(tr)
    fmts = [{"time_s": "%.9f", "lat_deg": "%.11f", "lon_deg": "%.11f", "height_m": "%.4f"}.get(nm, "%.10g")
            for nm, _ in cols]
    mat = np.column_stack([c for _, c in cols])
    line = ",".join(fmts) + "\n"
    want = ",".join(nm for nm, _ in cols) + "\n" + "".join(line % tuple(row) for row in mat)
    assert p.read_text() == want
    back = writers.read_csv(p)
    assert np.array_equal(back.t, np.array([float("%.9f" % x) for x in t]))


def test_kfgins_writers_text(tmp_path, monkeypatch):
    from terranav.io import _numfmt
    from terranav.core.types import GnssData, ImuData

    monkeypatch.setattr(_numfmt, "PY_BELOW_VALUES", 0)

    rng = np.random.default_rng(4)
    n = 500
    t = 456250.0 + 0.005 * np.arange(n)
    dv = np.array([0.0, 0.0, -0.049]) + rng.standard_normal((n, 3)) * 1e-3
    imu = ImuData(t, rng.standard_normal((n, 3)) * 1e-5, dv, kind="increment",
                  source="test")
    writers.write_kfgins_imu(tmp_path / "imu.txt", imu)
    want = "".join("%.4f %.12e %.12e %.12e %.12e %.12e %.12e\n" % tuple(r)
                   for r in np.column_stack([t, imu.gyro, imu.accel]))
    assert (tmp_path / "imu.txt").read_text() == want
    g = GnssData(t[::200], np.column_stack([np.radians([30.1, 30.2, 30.3]), np.radians([114.0] * 3), [21.0] * 3]),
                 std_ned=np.full((3, 3), 1.0), source="test")
    writers.write_kfgins_gnss(tmp_path / "gnss.txt", g)
    want = "".join("%.3f %.10f %.10f %.4f %.4f %.4f %.4f\n" % (g.t[k], np.degrees(g.lla[k, 0]),
                                                              np.degrees(g.lla[k, 1]), g.lla[k, 2], *g.std_ned[k])
                   for k in range(3))
    assert (tmp_path / "gnss.txt").read_text() == want


@pytest.mark.parametrize("damage", ["none", "crlf", "bad_value", "nan_lat", "nan_std", "header_dup", "nul", "bom",
                                    "backwards"])
def test_large_solution_csv_fast_read_equals_line_by_line(tmp_path, monkeypatch, damage):
    """A 5 MB solution.csv is read by the columnar path (issue #16): the trajectory, or the
    one-line error, equals that of the line-by-line path."""
    from terranav.io import _common

    rng = np.random.default_rng(5)
    n = 20000
    t = 456250.0 + 0.005 * np.arange(n)
    lla = np.column_stack([np.radians(30.4 + 1e-5 * np.cumsum(rng.standard_normal(n))),
                           np.radians(114.47 + np.zeros(n)), 21.0 + rng.standard_normal(n)])
    tr = Trajectory(t, lla, rng.standard_normal((n, 3)), np.radians(rng.uniform(-170, 170, (n, 3)) * [0.01, 0.01, 1]),
                    source="test", std={"pos_ned": np.abs(rng.standard_normal((n, 3))),
                                        "att": np.abs(rng.standard_normal((n, 3))) * 1e-3})
    p = tmp_path / "solution.csv"
    writers.write_csv(p, tr)
    lines = p.read_text().split("\n")
    k = 12345                                           # the file's line k + 1
    f = lines[k].split(",")
    if damage == "bad_value":
        f[4] = "1.2.3"
    elif damage == "nan_lat":
        f[1] = "nan"
    elif damage == "nan_std":
        f[11] = "nan"
    elif damage == "backwards":
        f[0] = lines[k - 2].split(",")[0]
    lines[k] = ",".join(f)
    if damage == "header_dup":
        lines[0] = lines[0] + ",std_pos_n_m"
        lines[1:-1] = [ln + ",0" for ln in lines[1:-1]]
    text = "\n".join(lines)
    if damage == "crlf":
        text = text.replace("\n", "\r\n")
    elif damage == "nul":
        text = text[:5000] + "\0" + text[5000:]
    elif damage == "bom":
        text = "\ufeff" + text
    p.write_bytes(text.encode())
    assert p.stat().st_size > 4 << 20

    taken = []

    def outcome(fast):
        with monkeypatch.context() as m:
            if not fast:
                m.setattr(_common, "FAST_TABLE_BYTES", 1 << 62)
            real = _common._fast_table
            m.setattr(_common, "_fast_table", lambda *a, **kw: taken.append(real(*a, **kw)) or taken[-1])
            try:
                b = writers.read_csv(p)
            except InputError as e:
                return str(e), None
            return None, b

    (err_f, fast), (err_s, slow) = outcome(True), outcome(False)
    assert err_f == err_s
    if damage in ("none", "crlf", "nan_std"):
        assert taken and taken[0] is not None                 # read by the columnar path
    if damage in ("none", "crlf", "nan_std", "bom"):
        assert err_f is None
        for a, b in ((fast.t, slow.t), (fast.lla, slow.lla), (fast.v_n, slow.v_n), (fast.rpy, slow.rpy),
                     (fast.std["pos_ned"], slow.std["pos_ned"]), (fast.std["att"], slow.std["att"])):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_allclose(fast.lla[:, :2], tr.lla[:, :2], rtol=0, atol=1e-12)
    else:
        assert err_f is not None
        if damage in ("bad_value", "nan_lat", "backwards"):
            assert f"line {k + 1}" in err_f, err_f
