"""stlc.trace: loading CSV and .npz traces, and every input error naming the file and row."""

from __future__ import annotations

import numpy as np
import pytest

from stlc.errors import TraceError
from stlc.trace import Trace, load_trace


def write(tmp_path, text: str, name: str = "trace.csv"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_csv_round_trip(tmp_path):
    p = write(tmp_path, "# a comment\ntime, x ,v\n0,1.5,-2\n0.1, 2e-1 ,3\n\n0.35,-0,4\n")
    tr = load_trace(p)
    np.testing.assert_array_equal(tr.times, [0.0, 0.1, 0.35])
    assert list(tr.columns) == ["x", "v"]
    np.testing.assert_array_equal(tr.columns["x"], [1.5, 0.2, 0.0])
    assert tr.path == str(p) and len(tr) == 3
    assert tr.duration == pytest.approx(0.35)
    assert not tr.times.flags.writeable and not tr.columns["v"].flags.writeable


def test_npz_and_arrays_match_csv(tmp_path):
    t = np.array([0.0, 0.5, 1.25])
    x = np.array([1.0, -1.0, 2.0])
    np.savez(tmp_path / "t.npz", time=t, x=x)
    tr = load_trace(tmp_path / "t.npz")
    np.testing.assert_array_equal(tr.times, t)
    np.testing.assert_array_equal(tr.columns["x"], x)
    tr2 = Trace.from_arrays({"time": t, "x": list(x)})
    np.testing.assert_array_equal(tr2.columns["x"], x)
    assert tr2.path == "<arrays>"


@pytest.mark.parametrize(
    "text, where, message",
    [
        ("", "trace.csv", "empty"),
        ("\n  \n", "trace.csv", "empty"),
        ("0,1,2\n1,2,3\n", "trace.csv:1", "not a header"),
        ("t,x\n0,1\n", "trace.csv:1", "no 'time' column"),
        ("time,x,x\n0,1,2\n", "trace.csv:1", "duplicate column 'x'"),
        ("time,,x\n0,1,2\n", "trace.csv:1", "column 2 of the header has no name"),
        ("time;x\n0;1\n", "trace.csv:1", "comma-separated"),
        ("time,x\n", "trace.csv:1", "no samples"),
        ("time,x\n0,1\n0.1,2,3\n", "trace.csv:3", "ragged row"),
        ("time,x\n0,1\n0.1\n", "trace.csv:3", "ragged row"),
        ("time,x\n0,1\n0.1,abc\n", "trace.csv:3", "non-numeric cell 'abc' in column 'x'"),
        ("time,x\n0,1\n0.1,\n", "trace.csv:3", "empty cell in column 'x'"),
        ("time,x\n0,1\n0.1,nan\n", "trace.csv:3", "NaN in column 'x'"),
        ("time,x\n0,inf\n0.1,1\n", "trace.csv:2", "+inf in column 'x'"),
        ("time,x\n0,1\n# skipped\n0.2,-inf\n", "trace.csv:4", "-inf in column 'x'"),
        ("time,x\n0,1\n0.2,1\n0.2,2\n", "trace.csv:4", "does not strictly increase"),
        ("time,x\n0,1\n0.2,1\n0.1,2\n", "trace.csv:4", "0.1 after 0.2"),
        ('time,x\n0,"1\n', "trace.csv", "malformed CSV"),
    ],
)
def test_csv_errors_name_file_and_row(tmp_path, text, where, message):
    p = write(tmp_path, text)
    with pytest.raises(TraceError) as err:
        load_trace(p)
    rendered = err.value.render()
    assert message in rendered
    assert err.value.where == str(tmp_path / where) or err.value.where.startswith(str(tmp_path / where))
    assert rendered.startswith(str(tmp_path / where) + ":")


def test_missing_time_hints_at_close_names(tmp_path):
    p = write(tmp_path, "Time,x\n0,1\n")
    with pytest.raises(TraceError) as err:
        load_trace(p)
    assert "did you mean 'Time'" in err.value.render()


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(TraceError, match="does not exist"):
        load_trace(tmp_path / "nope.csv")
    with pytest.raises(TraceError, match="folder"):
        load_trace(tmp_path)


def test_not_utf8_and_binary(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_bytes(b"time,x\n0,1\n0.1,\xff\n")
    with pytest.raises(TraceError) as err:
        load_trace(p)
    assert err.value.where == f"{p}:3"
    p.write_bytes(b"time,x\n0,\x001\n")
    with pytest.raises(TraceError, match="NUL"):
        load_trace(p)


def test_npz_errors(tmp_path):
    np.savez(tmp_path / "a.npz", x=np.zeros(3))
    with pytest.raises(TraceError, match="no 'time' column"):
        load_trace(tmp_path / "a.npz")
    np.savez(tmp_path / "b.npz", time=np.arange(3.0), x=np.zeros(4))
    with pytest.raises(TraceError, match="4 samples but 'time' has 3"):
        load_trace(tmp_path / "b.npz")
    np.savez(tmp_path / "c.npz", time=np.array([0.0, 1.0, 1.0]), x=np.zeros(3))
    with pytest.raises(TraceError) as err:
        load_trace(tmp_path / "c.npz")
    assert err.value.where == f"{tmp_path / 'c.npz'}:time[2]"
    np.savez(tmp_path / "d.npz", time=np.arange(3.0), x=np.array([0, np.nan, 1]))
    with pytest.raises(TraceError) as err:
        load_trace(tmp_path / "d.npz")
    assert err.value.where.endswith("d.npz:x[1]") and "NaN" in err.value.message
    np.savez(tmp_path / "e.npz", time=np.zeros((2, 2)))
    with pytest.raises(TraceError, match="one-dimensional"):
        load_trace(tmp_path / "e.npz")
    np.savez(tmp_path / "f.npz", time=np.array(["a", "b"]))
    with pytest.raises(TraceError, match="not numeric"):
        load_trace(tmp_path / "f.npz")
    (tmp_path / "g.npz").write_bytes(b"PK\x03\x04garbage")
    with pytest.raises(TraceError, match="npz"):
        load_trace(tmp_path / "g.npz")


def test_from_arrays_errors():
    with pytest.raises(TraceError, match="no samples"):
        Trace.from_arrays({"time": []})
    with pytest.raises(TraceError, match="not numeric"):
        Trace.from_arrays({"time": [0.0, 1.0], "x": ["a", "b"]})
    with pytest.raises(TraceError) as err:
        Trace.from_arrays({"time": [0.0, 2.0, 1.0]})
    assert err.value.where == "<arrays>:time[2]"


def test_example_traces_load():
    from pathlib import Path

    folder = Path(__file__).resolve().parent.parent / "examples" / "traces"
    names = sorted(p.name for p in folder.glob("*.csv"))
    assert len(names) >= 2
    for name in names:
        tr = load_trace(folder / name)
        assert set(tr.columns) == {"x", "v", "theta", "dtheta"}
        assert tr.duration == pytest.approx(3.0, abs=0.05)
