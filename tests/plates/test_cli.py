import json
import subprocess
import sys

import numpy as np
import pytest
from hydra import compose, initialize_config_module

from common.app import to_object
from plates.builder import run
from plates.config import PlatesAppConfig
from plates.io import load_heightmap, load_plate, plate_to_dict
from plates.translate import UntranslatableError


def config(*overrides) -> PlatesAppConfig:
    with initialize_config_module(config_module="conf", version_base="1.3"):
        return to_object(compose("plates", overrides=list(overrides)), PlatesAppConfig)


def test_user_lines_write_all_files(tmp_path):
    cfg = config("plate.language=zh", 'plate.lines=["你好世界","出口在右边"]', "plate.plate_id=hello",
                 "mesh.counter_plate=true")
    index = run(cfg, tmp_path)
    d = tmp_path / "hello"
    assert sorted(p.name for p in d.iterdir()) == [
        "counter_plate.stl", "heightmap.npz", "plate.json", "plate.stl", "preview.png"
    ]
    plate = load_plate(d)
    assert plate.lines[0].braille == "⠝⠓⠖⠄⠱⠛⠑"
    assert plate.table == "zhcn-cbs" and plate.preset == "gbt15720"
    raw = json.loads((d / "plate.json").read_text(encoding="utf-8"))
    assert raw == json.loads(json.dumps(plate_to_dict(plate), ensure_ascii=False))  # lossless round trip
    cell = raw["lines"][0]["cells"][1]
    assert set(cell) == {"mask", "x_mm", "y_mm", "src"} and cell["src"] == [1, 2]
    hm = load_heightmap(d / "heightmap.npz")
    assert hm.resolution_mm == 0.035 and hm.elevation_mm.max() == pytest.approx(0.45, abs=1e-3)
    assert (d / "preview.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert index["hello"]["cells_per_line"] == [7, len(plate.lines[1].cells)]
    assert json.loads((tmp_path / "plates.json").read_text(encoding="utf-8"))["hello"]["table"] == "zhcn-cbs"


def test_text_file_and_geometry_overrides(tmp_path):
    f = tmp_path / "sign.txt"
    f.write_text("Exit\nPush bar\n\n", encoding="utf-8")
    cfg = config(f"plate.text_file={f}", "plate.preset=ada", "plate.geometry.dot_height_mm=0.7",
                 "plate.table=en-ueb-g1", "preview=false")
    run(cfg, tmp_path / "out")
    plate = load_plate(tmp_path / "out" / "sign")
    assert [line.text for line in plate.lines] == ["Exit", "Push bar"]
    assert plate.geometry.dot_height_mm == 0.7 and plate.geometry.cell_pitch_mm == 6.6
    assert not (tmp_path / "out" / "sign" / "preview.png").exists()


def test_failed_plate_writes_nothing(tmp_path):
    cfg = config('plate.lines=[hello,"snow ☃ man"]', "plate.plate_id=bad")
    with pytest.raises(UntranslatableError, match="line 1"):
        run(cfg, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_rewrite_replaces_a_plate_atomically(tmp_path):
    run(config("plate.lines=[first]", "plate.plate_id=p", "preview=false"), tmp_path)
    from common.stamp import RunMismatchError

    with pytest.raises(RunMismatchError, match=r"p \(lines: \['first'\] → \['second'\]\).*overwrite=true"):
        run(config("plate.lines=[second]", "plate.plate_id=p", "preview=false"), tmp_path)  # issue 17: named, kept
    assert load_plate(tmp_path / "p").lines[0].text == "first"
    again = run(config("plate.lines=[first]", "plate.plate_id=p", "preview=false"), tmp_path)
    assert "config_hash" in again["p"]  # the same config: kept as built, nothing rebuilt
    run(config("plate.lines=[second]", "plate.plate_id=p", "preview=false", "overwrite=true"), tmp_path)
    assert load_plate(tmp_path / "p").lines[0].text == "second"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["p", "plates.json"]  # no temporaries left


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("plate.language=fr", "plate.language='fr'"),
        ("plate.table=zhcn-cbs", "plate.table='zhcn-cbs' is a 'zh' table"),
        ("plate.preset=iso", "plate.preset='iso'"),
        ("plate.size_mm=[100]", "plate.size_mm"),
        ("plate.geometry.dot_pitch_mm=1.0", "dot_pitch_mm"),
        ("plate.margins.left_mm=-1", "plate.margins.left_mm"),
        ("mesh.tolerance_mm=0", "mesh.tolerance_mm"),
        ("heightmap.resolution_mm=2", "heightmap.resolution_mm"),
        ("window.step_mm=30", "window.step_mm"),
        ("plate.wrap=true", "plate.max_cells_per_line"),
        ("jobs=0", "jobs=0: allowed 1..64"),
    ],
)
def test_out_of_range_configs_name_field_and_value(override, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("(", r"\(")):
        config(override)


def test_the_window_is_recorded_and_a_twin_with_another_window_is_refused(tmp_path):
    from plates.builder import load_or_build_plate
    from plates.window import SensingWindow

    cfg = config('plate.lines=["hello world"]', "plate.plate_id=w", "preview=false", "window.step_mm=10")
    index = run(cfg, tmp_path)
    assert index["w"]["window"] == {"width_mm": 24.5, "height_mm": 15.0, "step_mm": 10.0}
    plate, hm = load_or_build_plate("w", str(tmp_path), SensingWindow(step_mm=10.0))
    assert plate.plate_id == "w" and hm.elevation_mm.max() > 0
    with pytest.raises(ValueError, match=r"step_mm: 10.0 in .*plates.json vs 12.0 in this run"):
        load_or_build_plate("w", str(tmp_path), SensingWindow())
    # a plates.json written before windows were recorded holds the default window
    old = json.loads((tmp_path / "plates.json").read_text())
    del old["w"]["window"]
    (tmp_path / "plates.json").write_text(json.dumps(old))
    load_or_build_plate("w", str(tmp_path), SensingWindow())
    with pytest.raises(ValueError, match=r"width_mm: 24.5 in .*plates.json vs 30.0 in this run"):
        load_or_build_plate("w", str(tmp_path / "w"), SensingWindow(width_mm=30.0))


def test_the_layout_alone_is_the_plate_with_the_same_checks(tmp_path):
    """load_or_build_layout: load_or_build_plate's plate without the height map, refused where it is refused."""
    from plates.builder import corpus_plate, load_or_build_layout, load_or_build_plate
    from plates.window import SensingWindow

    run(config('plate.lines=["hello world"]', "plate.plate_id=w", "preview=false", "window.step_mm=10"), tmp_path)
    window = SensingWindow(step_mm=10.0)
    plate = load_or_build_layout("w", str(tmp_path), window)
    assert plate_to_dict(plate) == plate_to_dict(load_or_build_plate("w", str(tmp_path), window)[0])
    assert plate_to_dict(load_or_build_layout("en06", None, SensingWindow())) == plate_to_dict(corpus_plate("en06")[0])
    with pytest.raises(ValueError, match=r"step_mm: 10.0 in .*plates.json vs 12.0 in this run"):
        load_or_build_layout("w", str(tmp_path), SensingWindow())
    (tmp_path / "w" / "heightmap.npz").unlink()
    with pytest.raises(FileNotFoundError, match="heightmap.npz"):
        load_or_build_layout("w", str(tmp_path), window)


def test_missing_text_file_is_a_clear_error(tmp_path):
    cfg = config(f"plate.text_file={tmp_path / 'nope.txt'}")
    with pytest.raises(FileNotFoundError, match="plate.text_file"):
        run(cfg, tmp_path)


@pytest.mark.slow
def test_console_entry_point_runs_as_a_module(tmp_path):
    out = tmp_path / "plates"
    proc = subprocess.run(
        [sys.executable, "-m", "plates", f"out_dir={out}", "corpus.ids=[en02]", "preview=false",
         f"hydra.run.dir={tmp_path / 'hydra'}"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "wrote 1 plate(s)" in proc.stdout
    plate = load_plate(out / "en02")
    assert len(plate.lines) == 4 and plate.table == "en-ueb-g2"
    hm = load_heightmap(out / "en02" / "heightmap.npz")
    assert np.count_nonzero(hm.elevation_mm) > 0
    bad = subprocess.run([sys.executable, "-m", "plates", "plate.language=de", f"hydra.run.dir={tmp_path / 'h2'}"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "plate.language='de'" in bad.stderr


def test_an_interrupted_run_keeps_the_plates_it_finished_and_a_rerun_builds_the_rest(tmp_path, monkeypatch):
    """plates.json is rewritten after each plate: a kill after the first leaves it listed, complete, kept."""
    import plates.builder as builder

    cfg = config("corpus.ids=[en06,zh06,en07]", "preview=false", "jobs=1")  # the monkeypatch is this process's
    real, built = builder.build_plate, []

    def killed_after_one(req, pc):
        if built:
            raise KeyboardInterrupt
        built.append(req.plate_id)
        return real(req, pc)

    monkeypatch.setattr(builder, "build_plate", killed_after_one)
    with pytest.raises(KeyboardInterrupt):
        run(cfg, tmp_path)
    index = json.loads((tmp_path / "plates.json").read_text(encoding="utf-8"))
    assert list(index) == ["en06"] and load_plate(tmp_path / "en06").plate_id == "en06"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["en06", "plates.json"]  # nothing half-written
    ids = ["en06", "zh06", "en07"]
    assert builder.plates_finished(tmp_path, ["en06"]) and not builder.plates_finished(tmp_path, ids)
    rebuilt = []
    monkeypatch.setattr(builder, "build_plate", lambda req, pc: rebuilt.append(req.plate_id) or real(req, pc))
    assert list(run(cfg, tmp_path)) == ids and rebuilt == ["zh06", "en07"]
    assert builder.plates_finished(tmp_path, ids)  # what the pipeline's plates stage asks before skipping


def test_two_runs_into_one_folder_at_once_take_turns_and_lose_no_plate(tmp_path):
    """The second waits for the first (the folder's lock), then reads the index the first left: both listed."""
    import fcntl
    import os
    import shutil
    import threading

    other = tmp_path / "other"
    run(config("corpus.ids=[en06]", "preview=false", "jobs=1"), other)  # what the first run will have built
    folder = tmp_path / "plates"
    folder.mkdir()
    fd = os.open(folder, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)  # the first run, building
    second = threading.Thread(target=run, args=(config("corpus.ids=[zh06]", "preview=false", "jobs=1"), folder))
    second.start()
    try:
        second.join(1.0)
        assert second.is_alive()  # waiting for the first
        shutil.copytree(other / "en06", folder / "en06")  # the first run finishes: its plate and its index
        shutil.copy(other / "plates.json", folder / "plates.json")
    finally:
        os.close(fd)
    second.join(120)
    assert list(json.loads((folder / "plates.json").read_text(encoding="utf-8"))) == ["en06", "zh06"]
    assert load_plate(folder / "zh06").plate_id == "zh06" and load_plate(folder / "en06").plate_id == "en06"


def test_plates_built_in_worker_processes_are_the_same_files_listed_in_the_same_order(tmp_path):
    """jobs=2 builds each plate whole in a worker: the same bytes, the index in the order asked for."""
    ids = "corpus.ids=[zh06,en06,en07]"
    one = run(config(ids, "preview=false", "jobs=1"), tmp_path / "one")
    two = run(config(ids, "preview=false", "jobs=2"), tmp_path / "two")
    assert list(one) == list(two) == ["zh06", "en06", "en07"]
    index = json.loads((tmp_path / "two" / "plates.json").read_text(encoding="utf-8"))
    assert list(index) == list(one)
    assert (tmp_path / "two" / "plates.json").read_bytes() == (tmp_path / "one" / "plates.json").read_bytes()
    for pid in one:
        assert one[pid] == two[pid]
        files = sorted(p.name for p in (tmp_path / "one" / pid).iterdir())
        assert files == sorted(p.name for p in (tmp_path / "two" / pid).iterdir()) and files
        for name in files:
            assert (tmp_path / "one" / pid / name).read_bytes() == (tmp_path / "two" / pid / name).read_bytes()
    assert run(config(ids, "preview=false", "jobs=1"), tmp_path / "two") == two  # jobs is not the plates' config


@pytest.mark.parametrize("pipeline", ["default", "quick"])
def test_the_pipelines_plates_stage_is_done_only_with_every_plate_it_asks_for(pipeline, tmp_path):
    """pipeline=default asks for every corpus plate (plate_ids null), quick for two: listed ones only count."""
    from common.app import to_object as app_object
    from learn.pipeline import STAGES, PipelineAppConfig, finished_stages
    from plates.corpus import corpus

    with initialize_config_module(config_module="conf", version_base="1.3"):
        cfg = app_object(compose("pipeline", overrides=[f"pipeline={pipeline}"]), PipelineAppConfig)
    dirs = {s: tmp_path / s for s in STAGES[:-1]}
    assert not any(finished_stages(cfg, dirs).values())
    wanted = list(cfg.plate_ids or corpus())
    run(config(f"corpus.ids=[{wanted[0]}]", "preview=false"), dirs["plates"])  # one plate of them
    assert finished_stages(cfg, dirs)["plates"] is (len(wanted) == 1)
