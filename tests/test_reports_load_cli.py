"""Reading bench folders and the `deckmark report` command: bad input is one clear line."""

from __future__ import annotations

import json

import pandas as pd
import pytest

import reports_fixture as fx
from deckmark.cli import main
from deckmark.errors import DeckmarkError
from deckmark.reports.html import Report
from deckmark.reports.load import load_results


@pytest.fixture()
def folder(tmp_path):
    return fx.write_folder(tmp_path / "run", fx.make_tables(layouts={"rec48h12": fx.LAYOUTS["rec48h12"]}))


def test_missing_column_is_named(folder):
    frames = pd.read_parquet(folder / "frames.parquet").drop(columns=["range_m"])
    frames.to_parquet(folder / "frames.parquet")
    with pytest.raises(DeckmarkError) as err:
        load_results(folder)
    assert err.value.field == "range_m" and err.value.source.endswith("frames.parquet")


def test_missing_folder_and_frames(tmp_path, folder):
    with pytest.raises(DeckmarkError, match="no such folder"):
        load_results(tmp_path / "nope")
    (folder / "frames.parquet").unlink()
    with pytest.raises(DeckmarkError, match="no frames.parquet"):
        load_results(folder)


def test_run_json_is_read_and_shown(folder, tmp_path):
    (folder / "run.json").write_text(json.dumps({"scenario": "thesis", "spp": 16, "render_variant": "cuda_ad_rgb",
                                                 "machine": "H100", "frames": 9}))
    data = load_results(folder)
    assert data.runs[0]["spp"] == 16
    (folder / "run.json").write_text("[1, 2]")
    with pytest.raises(DeckmarkError, match="JSON object"):
        load_results(folder)


def test_two_folders_concatenate(tmp_path):
    a = fx.write_folder(tmp_path / "a", fx.make_tables(layouts={"rec48h12": fx.LAYOUTS["rec48h12"]}, scenario="s1"))
    b = fx.write_folder(tmp_path / "b", fx.make_tables(layouts={"rec24h13": fx.LAYOUTS["rec24h13"]}, scenario="s2"))
    data = load_results(a, b)
    assert set(data.frames["scenario"]) == {"s1", "s2"} and len(data.frames) == 2 * len(load_results(a).frames)


@pytest.mark.parametrize("kind", ["layout", "sweep", "lens", "thesis"])
def test_cli_writes_page_and_csv(folder, tmp_path, kind, capsys):
    out = tmp_path / "rep" / f"{kind}.html"
    assert main(["report", kind, str(folder), "-o", str(out)]) == 0
    assert out.exists() and list(out.parent.glob(f"{kind}.*.csv"))
    assert "wrote" in capsys.readouterr().out


def test_cli_bad_input_is_one_line_and_keeps_old_report(folder, tmp_path, capsys):
    out = tmp_path / "layout.html"
    out.write_text("old report")
    assert main(["report", "layout", str(folder), "-o", str(out), "--range-max", "5"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--range-max" in err and "unit" in err
    assert main(["report", "layout", str(tmp_path / "missing"), "-o", str(out)]) == 2
    assert main(["report", "layout", str(folder), "-o", str(tmp_path / "x.txt")]) == 2
    assert main(["report", "layout", str(folder), "-o", str(out), "--range-min", "6m", "--range-max", "5m"]) == 2
    assert main(["report", "lens", str(folder), "-o", str(out), "--array", "nope"]) == 2
    assert out.read_text() == "old report"


def test_report_refuses_a_folder_as_output(tmp_path):
    (tmp_path / "x.html").mkdir()
    with pytest.raises(DeckmarkError):
        Report("k", "t").write(tmp_path / "x.html")


def test_cli_refuses_reversed_sweep_span_and_names_camera_option(folder, tmp_path, capsys):
    out = tmp_path / "sweep.html"
    out.write_text("old report")
    assert main(["report", "sweep", str(folder), "-o", str(out), "--range-min", "5m", "--range-max", "1m"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--range-min" in err and "min < max" in err
    assert main(["report", "lens", str(folder), "-o", str(out), "--camera", "no-such-camera"]) == 2
    err = capsys.readouterr().err.strip()
    assert "field '--camera'" in err and "no-such-camera" in err
    assert out.read_text() == "old report"
