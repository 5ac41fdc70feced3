"""Tracker recordings: the Patriot, OptiTrack Motive and CSV importers and registration files (snakesense.io.tracker)."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from snakesense.io.tracker import TrackerFileError, read_registration, read_tracker

DATA = Path(__file__).resolve().parents[1] / "testdata" / "tracker"


def expected_rotation_az_el_roll(az_el_roll):
    """Azimuth about Z, then elevation about the new Y, then roll about the new X (intrinsic ZYX)."""
    return Rotation.from_euler("ZYX", np.asarray(az_el_roll, dtype=float), degrees=True).as_matrix()


def test_patriot_sample_station_units_timestamps_and_lost_frames():
    rec = read_tracker(DATA / "patriot.txt", "patriot", units="cm")
    assert rec.probe == "station 1" and rec.skipped_lines == 2 + 2  # two header lines, two records of station 2
    assert len(rec) == 6 and rec.valid.all()
    np.testing.assert_allclose(rec.t_s, [123.456, 123.473, 123.490, 123.506, 123.540, 123.556])
    np.testing.assert_allclose(rec.xyz_mm[0], [100.0, -50.0, 250.0])
    np.testing.assert_allclose(rec.xyz_mm[-1], [-123.45, 0.01, -5.0])
    np.testing.assert_allclose(rec.source_from_probe[0], expected_rotation_az_el_roll([30, -10, 5]), atol=1e-12)
    np.testing.assert_allclose(rec.source_from_probe[-1], expected_rotation_az_el_roll([-179.9, 89.5, -170]),
                               atol=1e-12)
    assert rec.frame_gaps == 1  # the frame count goes 103 -> 105
    assert rec.meta["lines"][0] == 3


def test_patriot_other_station_inches_and_rate():
    rec = read_tracker(DATA / "patriot.txt", "patriot", units="in", probe="2")
    assert len(rec) == 2
    np.testing.assert_allclose(rec.xyz_mm[0], [25.4, 50.8, 76.2])
    rec = read_tracker(DATA / "patriot_no_time.txt", "patriot", units="in")
    np.testing.assert_allclose(rec.t_s, np.arange(4) / 60.0)  # no timestamps: the Patriot's 60 Hz
    np.testing.assert_allclose(rec.xyz_mm[0], [3.937 * 25.4, -1.969 * 25.4, 9.843 * 25.4])
    rec = read_tracker(DATA / "patriot_no_time.txt", "patriot", units="in", rate_hz=30.0)
    np.testing.assert_allclose(rec.t_s, np.arange(4) / 30.0)


def test_optitrack_sample_units_quaternions_and_gaps():
    rec = read_tracker(DATA / "optitrack.csv", "optitrack")
    assert rec.units == "mm" and rec.probe == "rigid body probe" and rec.rate_hz == 120.0
    assert len(rec) == 6 and rec.valid.tolist() == [True, True, False, True, True, True]
    assert np.isnan(rec.xyz_mm[2]).all() and rec.frame_gaps == 1  # empty cells are a gap, not zeros
    np.testing.assert_allclose(rec.t_s[:2], [0.0, 0.008333])
    np.testing.assert_allclose(rec.xyz_mm[1], [101.0, -50.5, 250.2])
    for k, xyzw in ((1, [0, 0, 0.258819, 0.965926]), (3, [0, 0.382683, 0, 0.923880]), (4, [0.5, 0.5, 0.5, 0.5])):
        np.testing.assert_allclose(rec.source_from_probe[k], Rotation.from_quat(xyzw).as_matrix(), atol=1e-5)


def test_optitrack_in_metres(tmp_path):
    text = (DATA / "optitrack.csv").read_text().replace("Length Units,Millimeters", "Length Units,Meters")
    (tmp_path / "m.csv").write_text(text)
    rec = read_tracker(tmp_path / "m.csv", "optitrack")
    np.testing.assert_allclose(rec.xyz_mm[0], [100000.0, -50000.0, 250000.0])


def test_csv_quaternion_and_euler_samples():
    q = read_tracker(DATA / "tracker_quaternion.csv", "csv")
    assert q.valid.tolist() == [True, True, False, True, True]
    np.testing.assert_allclose(q.source_from_probe[1], Rotation.from_quat([0, 0, 0.258819, 0.965926]).as_matrix(),
                               atol=1e-5)
    e = read_tracker(DATA / "tracker_euler.csv", "csv")
    assert e.valid.all() and len(e) == 3
    np.testing.assert_allclose(e.source_from_probe[0], expected_rotation_az_el_roll([30, -10, 5]), atol=1e-12)
    np.testing.assert_allclose(e.xyz_mm[2], [102.0, -51.0, 250.4])


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def lines_of(name):
    return (DATA / name).read_text().splitlines()


@pytest.mark.parametrize("fmt, name, edit, units, message", [
    # truncated lines
    ("patriot", "patriot.txt", lambda L: L[:-1] + [L[-1][:30]], "cm", r"patriot\.txt:10: 4 fields, but the records before have 9"),
    ("optitrack", "optitrack.csv", lambda L: L[:-1] + [L[-1][:40]], None, r"optitrack\.csv:13: 6 cells, the header has 14"),
    ("csv", "tracker_euler.csv", lambda L: L[:-1] + [L[-1][:12]], None, r"tracker_euler\.csv:4: 3 cells, the header has 7"),
    # wrong column counts
    ("patriot", "patriot_no_time.txt", lambda L: [L[0] + " 7.0 8.0 9.0"] + L[1:], "in", r":1: 10 fields; a Patriot record has 7"),
    ("patriot", "patriot_no_time.txt", lambda L: L[:2] + [L[2] + " 5"] + L[3:], "in", r":3: 8 fields, but the records before have 7"),
    ("csv", "tracker_quaternion.csv", lambda L: L[:3] + [L[3] + ",1"] + L[4:], None, r":4: 10 cells, the header has 9"),
    ("optitrack", "optitrack.csv", lambda L: L[:8] + [L[8] + ",1"] + L[9:], None, r":9: 15 cells, the header has 14"),
    # unknown units
    ("optitrack", "optitrack.csv", lambda L: [L[0].replace("Millimeters", "Furlongs")] + L[1:], None, r"optitrack\.csv:1: unknown Length Units 'Furlongs'"),
    # bad cells
    ("patriot", "patriot.txt", lambda L: L[:4] + [L[4].replace("10.100", "10.1x0")] + L[5:], "cm", r"patriot\.txt:5: x: '10\.1x0' is not a number"),
    ("csv", "tracker_euler.csv", lambda L: L[:2] + [L[2].replace("5.25", "")] + L[3:], None, r":3: column 'roll_deg' \(column 5\): '' is empty"),
    ("csv", "tracker_quaternion.csv", lambda L: L[:2] + [L[2].replace("0.965926", "1.5")] + L[3:], None, r":3: the quaternion has norm 1\.52"),
    ("patriot", "patriot.txt", lambda L: L[:5] + ["garbage after the records"] + L[5:], "cm", r"patriot\.txt:6: not a Patriot record"),
    ("patriot", "patriot.txt", lambda L: L[:2] + [L[4], L[2]] + L[5:], "cm", r"patriot\.txt:4: time 123\.456 s does not increase"),
])
def test_broken_files_name_the_line(tmp_path, fmt, name, edit, units, message):
    path = write(tmp_path, name, "\n".join(edit(lines_of(name))) + "\n")
    with pytest.raises(TrackerFileError, match=message):
        read_tracker(path, fmt, units=units)


def test_units_and_choices_are_checked(tmp_path):
    with pytest.raises(TrackerFileError, match=r"do not say their units; give them \(--units in or --units cm"):
        read_tracker(DATA / "patriot.txt", "patriot")
    with pytest.raises(TrackerFileError, match=r"units 'mm': a Patriot outputs inches or centimetres"):
        read_tracker(DATA / "patriot.txt", "patriot", units="mm")
    with pytest.raises(TrackerFileError, match=r"unknown units 'ft'"):
        read_tracker(DATA / "patriot.txt", "patriot", units="ft")
    with pytest.raises(TrackerFileError, match=r"Length Units Millimeters in the file, but units 'm' were given"):
        read_tracker(DATA / "optitrack.csv", "optitrack", units="m")
    with pytest.raises(TrackerFileError, match=r"the csv format's columns are in mm"):
        read_tracker(DATA / "tracker_euler.csv", "csv", units="cm")
    with pytest.raises(TrackerFileError, match=r"unknown tracker format 'vicon'"):
        read_tracker(DATA / "tracker_euler.csv", "vicon")
    with pytest.raises(TrackerFileError, match=r"no rigid body 'wand'; the export has probe"):
        read_tracker(DATA / "optitrack.csv", "optitrack", probe="wand")
    with pytest.raises(TrackerFileError, match=r"tracker file not found"):
        read_tracker(tmp_path / "missing.txt", "patriot", units="cm")
    (tmp_path / "bin.txt").write_bytes(b"\x01\x00\x02")
    with pytest.raises(TrackerFileError, match=r"binary file"):
        read_tracker(tmp_path / "bin.txt", "patriot", units="cm")
    text = (DATA / "optitrack.csv").read_text().replace("Rotation Type,Quaternion", "Rotation Type,XYZ")
    with pytest.raises(TrackerFileError, match=r"optitrack\.csv:1: Rotation Type 'XYZ'"):
        read_tracker(write(tmp_path, "optitrack.csv", text), "optitrack")


def test_registration_file(tmp_path):
    path = write(tmp_path, "reg.toml", "[tracker_from_base]\nxyz_mm = [1, 2, 3]\nrpy_deg = [0, 0, 90]\n"
                                       "[probe_from_g]\nxyz_mm = [0, 0, -20]\n")
    reg = read_registration(path)
    np.testing.assert_allclose(reg["tracker_from_base"][:3, 3], [1, 2, 3])
    np.testing.assert_allclose(reg["tracker_from_base"][:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(reg["probe_from_g"], np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -20],
                                                              [0, 0, 0, 1]]), atol=1e-15)
    with pytest.raises(TrackerFileError, match=r"missing table \[probe_from_g\]"):
        read_registration(write(tmp_path, "a.toml", "[tracker_from_base]\nxyz_mm = [1, 2, 3]\n"))
    with pytest.raises(TrackerFileError, match=r"\[tracker_from_base\] xyz_mm: expected 3 finite numbers"):
        read_registration(write(tmp_path, "b.toml", "[tracker_from_base]\nxyz_mm = [1, 2]\n[probe_from_g]\n"))
    with pytest.raises(TrackerFileError, match=r"unknown key 'probe'"):
        read_registration(write(tmp_path, "c.toml", "[probe]\n"))
