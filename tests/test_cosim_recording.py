"""Results and CSV files: structured arrays, exact round trips, atomic writes."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest

from antislip_fmu.cosim import Master, System, read_csv, write_csv
from antislip_fmu.files.atomic import atomic_write
from antislip_fmu.cosim.recording import Recorder, Result, ResultMetadata



@pytest.fixture(scope="module")
def result(cosim_fmus):
    system = System()
    system.add_fmu("src", cosim_fmus["Source"], {"a0": 0.1, "a1": 1.0 / 3.0})
    system.add_fmu("gain", cosim_fmus["Gain"], {"k": np.pi})
    system.add_fmu("integ", cosim_fmus["Integrator"])
    system.connect("src.y", "gain.u")
    system.connect("gain.y", "integ.u")
    return Master(system, 1e-3, 0.2).run()


def test_csv_header_and_exact_round_trip(result, tmp_path):
    path = tmp_path / "out.csv"
    write_csv(result, path)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time", "src.y", "src.count", "src.even", "src.t_last", "gain.y", "integ.x"]
    assert len(rows) == len(result) + 1
    assert path.read_text().splitlines()[0] == "time,src.y,src.count,src.even,src.t_last,gain.y,integ.x"
    loaded = np.genfromtxt(path, delimiter=",", names=True, deletechars="")
    assert loaded.dtype.names == result.names
    for name in result.names:
        np.testing.assert_array_equal(loaded[name], result[name])  # %.17g round-trips every float64
    again = read_csv(path)
    assert again.dtype == result.data.dtype
    np.testing.assert_array_equal(again, result.data)


def test_csv_column_selection_and_structured_arrays(result, tmp_path):
    path = tmp_path / "sel.csv"
    write_csv(result.data, path, columns=["integ.x"])
    assert path.read_text().splitlines()[0] == "time,integ.x"
    np.testing.assert_array_equal(read_csv(path)["integ.x"], result["integ.x"])
    with pytest.raises(ValueError, match="unknown columns"):
        write_csv(result, tmp_path / "bad.csv", columns=["nope"])
    assert not (tmp_path / "bad.csv").exists()


def test_writes_are_atomic(result, tmp_path):
    path = tmp_path / "result.csv"
    path.write_text("previous complete result\n")
    with pytest.raises(RuntimeError):
        with atomic_write(path) as f:
            f.write("half a result")
            raise RuntimeError("interrupted")
    assert path.read_text() == "previous complete result\n"
    assert os.listdir(tmp_path) == ["result.csv"]  # no temporary file left behind
    write_csv(result, path)
    assert path.read_text().startswith("time,")
    assert os.listdir(tmp_path) == ["result.csv"]


def test_empty_and_partial_results(tmp_path):
    metadata = ResultMetadata(algorithm="jacobi", order=("a",), step_size=0.5, start_time=0.0, stop_time=2.0, n_steps=4)
    recorder = Recorder(["a.y"], np.arange(5) * 0.5)
    recorder.buffer[:2, 1] = [1.0, 2.0]
    recorder.rows = 2
    partial = recorder.result(metadata)
    assert len(partial) == 2 and partial.metadata.n_rows == 2
    np.testing.assert_array_equal(partial["time"], [0.0, 0.5])
    path = tmp_path / "partial.csv"
    write_csv(partial, path)
    np.testing.assert_array_equal(read_csv(path), partial.data)
    recorder.rows = 0
    empty = recorder.result(metadata)
    write_csv(empty, path)
    assert path.read_text() == "time,a.y\n"
    assert len(read_csv(path)) == 0


def test_result_access_and_metadata_json(result):
    assert result.names[0] == "time" and len(result) == 201
    assert isinstance(result, Result) and result.complete
    np.testing.assert_array_equal(result.time, result["time"])
    assert result[:3].shape == (3,)
    text = json.dumps(result.metadata.to_dict())
    assert json.loads(text)["order"] == ["src", "gain", "integ"]
    assert "201 rows" in repr(result)
