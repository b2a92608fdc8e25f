"""Files of marths: the one JSON helper, and the one check of a file's kind behind every reader (read_run,
read_sysid, load_controller, load_calibration) -- a missing file, a file that is not HDF5 (not JSON), a foreign HDF5
file and a marths file of another kind are one line naming the file; ``marths capacity`` given anything but a run
record exits 1 with that line (it used to end in a traceback from read_run)."""

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from marths.errors import ConfigError, MarthsError
from marths.procedures.design import design_from_sysid
from marths.procedures.identification import identify
from marths.store import read_run, write_run
from marths.store.calibration import load_calibration, save_calibration
from marths.store.common import jsonable
from marths.store.controller import load_controller
from marths.store.sysid import read_sysid

from helpers import run_marths


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One file of every kind, written by the library's writers, and three that are no marths file."""
    d = tmp_path_factory.mktemp("files")
    r = identify({"output": {"dir": str(d)}}, duration=20.0, output=d / "sysid.h5", figures=False, store_data=False)
    c = design_from_sysid(r.output, figures=False)
    n = 5
    write_run(d / "run.h5", {"time": np.arange(n) * 1e-3, "actuator_stroke": np.zeros((n, 6)),
                             "load_cell": np.zeros((n, 6))}, {"loop": {"dt": 1e-3}}, {}, {})
    save_calibration(d / "cal.json", (np.eye(6), np.zeros(6)), (np.eye(6), np.zeros(6)), {"preset": "small_lbcb"})
    (d / "empty.h5").write_bytes(b"")
    (d / "notes.txt").write_text("not a marths file\n")
    with h5py.File(d / "foreign.h5", "w") as h5:
        h5["x"] = np.arange(3)
    return {"dir": d, "sysid": r.output, "controller": c.output, "run": d / "run.h5", "calibration": d / "cal.json",
            "empty": d / "empty.h5", "text": d / "notes.txt", "foreign": d / "foreign.h5"}


def test_jsonable_is_the_default_of_json_dumps():
    obj = {"a": np.arange(3), "f": np.float32(0.5), "i": np.int64(3), "b": np.bool_(True), "z": 1 + 2j,
           "p": Path("x/y.h5"), "za": np.array([1j])}
    assert json.loads(json.dumps(obj, default=jsonable)) == {"a": [0, 1, 2], "f": 0.5, "i": 3, "b": True,
                                                             "z": [1.0, 2.0], "p": "x/y.h5", "za": [[0.0, 1.0]]}
    with pytest.raises(TypeError, match="set"):
        json.dumps({"s": {1}}, default=jsonable)


READERS = {"run": read_run, "sysid": read_sysid, "controller": load_controller, "calibration": load_calibration}
WANTED = {"run": "a run record", "sysid": "an identification file", "controller": "a controller file",
          "calibration": "a calibration file"}
LABEL = {"run": "run record", "sysid": "sysid file", "controller": "controller file", "calibration": "calibration file"}


#: what each reader gives for the file of its own kind that the fixture wrote
READS_ITS_OWN = {
    "run": lambda got: set(got["data"]) == {"time", "actuator_stroke", "load_cell"},
    "sysid": lambda got: got["dt"] == 1e-3,
    "controller": lambda got: got[0].shape == (6, 6, 4),
    "calibration": lambda got: got[2] == {"preset": "small_lbcb"},
}


@pytest.mark.parametrize("kind", list(READERS))
def test_every_reader_reads_its_own_kind(files, kind):
    assert READS_ITS_OWN[kind](READERS[kind](files[kind]))


# every reader given every marths file of another kind: the 12 off-diagonal cases of the 4 x 4 (the 4 diagonal ones,
# a reader given its own kind, are test_every_reader_reads_its_own_kind above)
@pytest.mark.parametrize("reader, given", [(r, g) for r in READERS for g in READERS if r != g])
def test_a_marths_file_of_another_kind_is_named_with_what_to_do(files, reader, given):
    path = files[given]
    with pytest.raises(ConfigError) as exc:
        READERS[reader](path)
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith(f"'{path}' is a marths {LABEL[given]}, not {WANTED[reader]} (use ")
    assert str(path) in msg.split("(use ", 1)[1]


@pytest.mark.parametrize("reader", list(READERS))
@pytest.mark.parametrize("given, why", [("empty", "empty"), ("text", "not"), ("foreign", "HDF5")])
def test_files_that_are_no_marths_file_are_one_line(files, reader, given, why):
    path = files[given]
    with pytest.raises(ConfigError) as exc:
        READERS[reader](path)
    msg = str(exc.value)
    assert "\n" not in msg and path.name in msg and why in msg
    if reader != "calibration" or given == "foreign":
        assert msg.startswith(f"'{path}' is not {WANTED[reader]}: ")
    if given == "foreign" and reader != "calibration":
        assert "without marths attributes" in msg


@pytest.mark.parametrize("reader", list(READERS))
def test_a_missing_file_is_named(tmp_path, reader):
    with pytest.raises(ConfigError, match=r"'.*nothere\.h5' not found: the file does not exist"):
        READERS[reader](tmp_path / "nothere.h5")


@pytest.mark.parametrize("given, what", [
    ("sysid", "'sysid.h5' is a marths sysid file, not a run record (use marths design sysid.h5)"),
    ("controller", "'sysid_controller.h5' is a marths controller file, not a run record "
                   "(use marths run --controller sysid_controller.h5)"),
    ("empty", "'empty.h5' is not a run record: the file is empty"),
    ("text", "'notes.txt' is not a run record: not an HDF5 file"),
])
def test_capacity_of_a_file_that_is_not_a_run_record_is_one_line_and_exit_1(files, tmp_path, given, what):
    """``marths capacity RUN.h5`` as the README shows it, in the folder of the file, given a sysid file, a
    controller file (both written by marths), an empty file and a text file."""
    name = files[given].name
    shutil.copy(files[given], tmp_path / name)
    p = run_marths("capacity", name, cwd=tmp_path)
    assert p.returncode == 1
    assert "Traceback" not in p.stderr and p.stderr.count("\n") == 1
    assert p.stderr.startswith(f"marths: error: {what}")
    assert p.stdout == "" and not list(tmp_path.glob("*.png"))


def test_capacity_of_a_run_record_still_works(files, tmp_path):
    shutil.copy(files["run"], tmp_path / "run.h5")
    p = run_marths("capacity", "run.h5", "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["exceeds_pump"] is False
    assert (tmp_path / "run_capacity.png").is_file()


def test_errors_are_marths_errors(files):
    with pytest.raises(MarthsError):
        read_run(files["sysid"])
