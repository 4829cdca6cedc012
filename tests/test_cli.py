"""The spinevtk command: the series table, the demo, and one-line errors with a non-zero status."""

from __future__ import annotations

from spinevtk.cli import main
from spinevtk.data import write_dicom_series


def test_info_prints_the_series_table(tmp_path, small_phantom, capsys):
    image, _ = small_phantom
    write_dicom_series(image, tmp_path, localizer=True)
    assert main(["info", str(tmp_path), "--read"]) == 0
    out = capsys.readouterr().out
    assert "localizer (scout)" in out and "yes" in out
    assert "dimensions (96, 96, 12)" in out and "spacing    (1.5, 1.5, 3.0) mm" in out


def test_demo_reads_back_the_phantom_exactly(capsys):
    assert main(["demo", "--size", "6x64x64"]) == 0
    out = capsys.readouterr().out
    assert "largest HU difference to the phantom: 0; origin offset: 0 mm" in out


def test_bad_input_is_one_line_and_status_2(tmp_path, capsys):
    assert main(["info", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"spinevtk: error: {tmp_path / 'missing'}: no such file or folder"]
    assert main(["demo", "--size", "big"]) == 2
