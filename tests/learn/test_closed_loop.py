import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from learn.closed_loop import Strategy, make_strategy, register_strategy, strategy_names
from learn.closed_loop.config import ReadAppConfig
from learn.closed_loop.loop import ReadConfig, read_line
from learn.closed_loop.reconstruction import reconstruct_line
from learn.closed_loop.report import strategy_metrics
from learn.closed_loop.retained import load_retained
from learn.closed_loop.strategies import strategy_class
from twin.perturbation import PerturbationConfig, PlacementErrorConfig, PressPerturbationConfig
from twin.world import TwinWorld


def test_oracle_reads_a_misplaced_line_and_single_press_does_worse(en01):
    plate, hm = en01
    pert = PerturbationConfig(placement=PlacementErrorConfig(y_mm=1.0, pitch_deg=0.4), distribution="uniform")
    cfg = ReadAppConfig(strategies=["oracle"], plates=["en01"], lines=[2])
    results = {}
    for strategy in ("oracle", "single"):
        with TwinWorld(perturbation=pert, rng=np.random.default_rng(0)) as w:
            T_err = np.eye(4)
            T_err[:3, 3] = [0.4, 1.1, 0.0]  # the plate lies 1.1 mm off: nominal presses catch the next line
            w.place_plate(plate, hm, T_err)
            reader = make_strategy(strategy, None if strategy == "oracle" else _FakePolicy())
            reading = read_line(w, plate, 2, reader, ReadConfig(), np.random.default_rng(1), (0,))
            results[strategy] = reconstruct_line(w, plate, reading, cfg)
    oracle, single = results["oracle"], results["single"]
    assert oracle.exact and all(r.accepted for r in oracle.reading.retained)
    assert len(oracle.reading.retained) == len(single.reading.retained) >= 9
    m_o, m_s = strategy_metrics([oracle]), strategy_metrics([single])
    assert m_o["tactile_quality"] == 100.0 and m_o["line_accuracy"] == 100.0
    assert m_s["attempts_per_location"] == 1.0 and m_s["tactile_quality"] < m_o["tactile_quality"]
    assert m_o["decoders"]["backtranslate"]["line_accuracy"]["en"] == 100.0 and m_o["cell_exact"] == 100.0


class _FakePolicy:
    """Always 'accept' (a policy that never corrects): single-press behaviour."""

    def __call__(self, image):
        return 1.0, np.zeros(6)


class _RejectingPolicy:
    """Never accepts, never corrects."""

    def __call__(self, image):
        return 0.0, np.zeros(6)


def test_single_press_does_not_depend_on_the_policy_and_disturbances_are_not_inherited(en01):
    """What the next location inherits is the reader's corrections, not a location's own disturbance."""
    plate, hm = en01
    pert = PerturbationConfig(press=PressPerturbationConfig(depth_mm=0.05, roll_deg=0.2, pitch_deg=0.2, x_mm=0.3,
                                                            y_mm=0.3))  # the paper profile's disturbances
    images = {}
    for name, policy in (("accepting", _FakePolicy()), ("rejecting", _RejectingPolicy())):
        with TwinWorld(perturbation=pert, rng=np.random.default_rng(0)) as w:
            w.place_plate(plate, hm)
            reading = read_line(w, plate, 1, make_strategy("single", policy), ReadConfig(), np.random.default_rng(5),
                                (0,))
        images[name] = [r.image for r in reading.retained]
        assert all(r.accepted == (name == "accepting") for r in reading.retained)
    assert len(images["accepting"]) >= 9
    assert all(np.array_equal(a, b) for a, b in zip(images["accepting"], images["rejecting"], strict=True))


def test_inherited_corrections_pay_off_only_when_neighbouring_disturbances_are_alike(en01):
    """Algorithm 1's inheritance helps only where neighbouring locations' disturbances are alike.

    With independent disturbances a correction made for one location misleads the next (its error
    becomes e_k+1 − e_k); correlated along the line, it carries over.
    """
    plate, hm = en01
    press = dict(depth_mm=0.1, roll_deg=0.4, pitch_deg=0.4, x_mm=0.4, y_mm=0.4)
    attempts, first_ok = {}, {}
    for L in (0.0, 1000.0):
        pert = PerturbationConfig(press=PressPerturbationConfig(**press, correlation_length_mm=L))
        n, ok, locs = 0, 0, 0
        for line in (0, 1, 2, 3):
            with TwinWorld(perturbation=pert, rng=np.random.default_rng(line)) as w:
                w.place_plate(plate, hm)
                reading = read_line(w, plate, line, make_strategy("oracle"), ReadConfig(),
                                    np.random.default_rng([4, line]), (line,))
            n += sum(r.attempts for r in reading.retained)
            ok += sum(r.attempts == 1 for r in reading.retained[1:])
            locs += len(reading.retained)
        attempts[L], first_ok[L] = n / locs, ok / (locs - 4)
    assert attempts[1000.0] < attempts[0.0] - 0.2, attempts
    assert first_ok[1000.0] > 0.85 and first_ok[0.0] < 0.7, first_ok


def test_strategies_come_from_one_registry_and_a_new_one_is_one_class(en01):
    assert strategy_names()[:5] == ["single", "retry", "position", "full", "oracle"]
    with pytest.raises(ValueError, match=r"strategy='wiggle': allowed \['single', 'retry'"):
        make_strategy("wiggle")
    with pytest.raises(ValueError, match="needs a policy checkpoint"):
        make_strategy("full")
    du = np.arange(1.0, 7.0)
    assert make_strategy("position", _FakePolicy()).step(du).tolist() == [1, 2, 3, 0, 0, 0]
    assert make_strategy("full", _FakePolicy()).step(du).tolist() == [1, 2, 3, 4, 5, 0]
    assert make_strategy("retry", _FakePolicy()).step(du).tolist() == [0] * 6
    assert make_strategy("single", _FakePolicy()).max_attempts(3) == 1
    assert not strategy_class("oracle").needs_policy

    @register_strategy("test_depth_only")
    class DepthOnly(Strategy):
        def step(self, du):
            out = np.zeros(6)
            out[2] = du[2]
            return out

    try:
        cfg = ReadAppConfig(strategies=["test_depth_only"])  # selectable from the config once registered
        assert cfg.strategies == ["test_depth_only"]
        plate, hm = en01
        pert = PerturbationConfig(press=PressPerturbationConfig(depth_mm=0.2))
        with TwinWorld(perturbation=pert, rng=np.random.default_rng(0)) as w:
            w.place_plate(plate, hm)
            reading = read_line(w, plate, 1, make_strategy("test_depth_only", _RejectingPolicy()), ReadConfig(t_max=2),
                                np.random.default_rng(5), (0,))
        assert all(r.attempts == 2 and not r.accepted for r in reading.retained)  # its loop ran to t_max
        with pytest.raises(ValueError, match="already registered"):
            register_strategy("full")(DepthOnly)
    finally:
        from learn.closed_loop import strategies

        strategies._REGISTRY.pop("test_depth_only", None)


def test_read_config_validation():
    with pytest.raises(ValueError, match="strategies"):
        ReadAppConfig(strategies=["wiggle"])
    with pytest.raises(ValueError, match="plates"):
        ReadAppConfig(plates=["xx99"])
    with pytest.raises(ValueError, match="tau_q"):
        ReadConfig(tau_q=1.5)


@pytest.mark.slow
def test_quick_pipeline_end_to_end(tmp_path):
    out = tmp_path / "pipe"
    proc = subprocess.run([sys.executable, "-m", "learn.pipeline", "pipeline=quick", f"out_dir={out}",
                           f"hydra.run.dir={tmp_path / 'h'}"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    table2 = json.loads((out / "read" / "table2.json").read_text())
    assert set(table2["strategies"]) == {"single", "retry", "position", "full", "oracle"}
    for m in table2["strategies"].values():
        assert set(m) >= {"attempts_per_location", "tactile_quality", "reconstruction", "line_accuracy", "n_locations"}
    assert table2["strategies"]["single"]["attempts_per_location"] == 1.0
    # the oracle (the inspector's verdict, the exact correction) reads nearly every location well; on the
    # printed plates a few dots (a low one beside a tall one) cannot all be imaged at one pose
    oracle, single = (table2["strategies"][s]["tactile_quality"] for s in ("oracle", "single"))
    assert oracle >= 80.0 and oracle >= single
    report = (out / "report.md").read_text()
    assert "Table I" in report and "Table II" in report and "## Timings" in report and "## Decoding" in report
    decode = json.loads((out / "decode" / "decode_eval.json").read_text())
    assert decode["model"]["source"].startswith("braille-read: en03")  # the reading's own error model
    assert decode["true_cells"]["decoders"]["noisy_channel"]["line_accuracy"]["en"] == 100.0
    errors = json.loads((out / "read" / "cell_errors.json").read_text())
    assert errors["fit_plates"] == ["en03"] and errors["model"]["counts"]["cells"] >= 20
    assert (out / "train" / "policy.pt").is_file() and (out / "collect" / "dataset" / "meta" / "info.json").is_file()
    assert "report:" in proc.stdout
    # the retained sets carry what the twin knows, and the tile-readability script redoes the run's own
    # reconstruction from them: its fused error is exactly what Table II reports
    z = load_retained(out / "read" / "retained" / "single" / "en06_l0.npz")
    assert z["images"].shape == (len(z["q_hat"]), 400, 700) and z["images"].dtype == np.uint8
    assert z["defects"].shape == (len(z["images"]), 5) and z["T_PS_true"].shape == (len(z["images"]), 4, 4)
    assert np.array_equal(z["acceptable"], z["defects"].sum(1) == 0)
    script = Path(__file__).resolve().parents[2] / "scripts" / "tile_readability.py"
    tiles = subprocess.run([sys.executable, str(script), str(out / "read"), "single"], capture_output=True,
                           text=True, timeout=300)
    assert tiles.returncode == 0, tiles.stderr[-2000:]
    single = json.loads(tiles.stdout)["single"]
    rec = table2["strategies"]["single"]["reconstruction"]["all"]
    assert single["fused_cells_wrong_pct"] == pytest.approx(100.0 - rec, abs=0.01)
    shown = sum(single[k]["cells_shown"] for k in ("acceptable", "defective") if k in single)
    assert shown > 0 and "unknown" not in single
    again = subprocess.run([sys.executable, "-m", "learn.pipeline", "pipeline=quick", f"out_dir={out}",
                            f"hydra.run.dir={tmp_path / 'h2'}"], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and again.stdout.count("already done") == 5  # finished stages are skipped
    other = subprocess.run([sys.executable, "-m", "learn.pipeline", "pipeline=quick", f"out_dir={out}", "seed=1",
                            f"hydra.run.dir={tmp_path / 'h3'}"], capture_output=True, text=True, timeout=300)
    assert other.returncode != 0 and "stage 'collect'" in other.stderr and "seed: 0 → 1" in other.stderr
    assert "overwrite=true" in other.stderr and "seed 0" in (out / "report.md").read_text()  # nothing retitled
    assert "<summary>collect" in report and "demo_perturbation" not in report  # each stage's own record


def test_read_cli_says_only_what_it_wrote(tmp_path, monkeypatch, capsys):
    from learn.closed_loop import cli, run

    monkeypatch.setattr(run, "run_reading", lambda app, out: (out / "table2.md").write_text("# Table II\n"))
    cli._run(ReadAppConfig(figures=False, record=False, jobs=1), tmp_path)
    said = capsys.readouterr().out
    assert "table2.json" in said and "figures" not in said and ".rrd" not in said
    cli._run(ReadAppConfig(jobs=1), tmp_path)
    said = capsys.readouterr().out
    assert "figures" in said and "read_*.rrd" in said


def test_braille_read_reads_a_plate_of_ones_own(tmp_path):
    """plate_dir= reads a braille-plates folder; a missing plate is an error before anything is read."""
    from hydra import compose, initialize_config_module

    from common.app import to_object
    from learn.closed_loop.run import run_reading
    from plates.builder import run as build_plates
    from plates.config import PlatesAppConfig

    with initialize_config_module(config_module="conf", version_base="1.3"):
        pc = to_object(compose("plates", overrides=['plate.lines=["exit here"]', "plate.plate_id=mysign",
                                                    "preview=false"]), PlatesAppConfig)
        build_plates(pc, tmp_path / "plates")
        # no perturbation: the plumbing of plate_dir is under test, not how hard the paper profile makes 3 presses
        cfg = to_object(compose("read", overrides=[f"plate_dir={tmp_path / 'plates'}", "plates=[mysign]",
                                                   "lines=[0]", "strategies=[oracle]", "figures=false",
                                                   "record=false", "progress=false", "perturbation=none"]),
                        ReadAppConfig)
    table = run_reading(cfg, tmp_path / "read")
    m = table["strategies"]["oracle"]
    assert m["n_lines"] == 1 and m["n_locations"] >= 1 and m["line_accuracy"] == 100.0
    assert (tmp_path / "read" / "retained" / "oracle" / "mysign_l0.npz").is_file()
    cfg.plates = ["mysign", "nosuch"]
    with pytest.raises(FileNotFoundError, match="plate_id='nosuch'"):
        run_reading(cfg, tmp_path / "read2")
    assert not (tmp_path / "read2" / "retained").exists()
    with pytest.raises(ValueError, match="plate_dir=<braille-plates out_dir>"):
        ReadAppConfig(plates=["mysign"])


def _random_checkpoint(path):
    """A randomly initialised policy checkpoint (small input), as braille-train would save it."""
    import torch

    from learn import checkpoint
    from learn.model import MultiHeadPolicy

    torch.manual_seed(3)
    m = MultiHeadPolicy(5, pretrained=None)
    checkpoint.save(path, {"components": ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"], "input_size": [112, 64],
                           "s": [0.4, 0.4, 0.1, 0.3, 0.3], "model": m.state_dict()})
    return path


def test_a_policy_answer_does_not_depend_on_the_batch_beside_it(tmp_path):
    """Fixed, zero-padded batches: an image's (q̂, Δû) is the same alone, in any position, beside any images."""
    from learn import checkpoint
    from learn.closed_loop.policy import Policy

    ck = checkpoint.load(_random_checkpoint(tmp_path / "p.pt"))
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (400, 700), dtype=np.uint8) for _ in range(7)]
    policy = Policy(ck, batch_size=4)
    alone = [policy(im) for im in images]
    together = policy.batch(images)
    reversed_ = policy.batch(images[::-1])[::-1]
    for (qa, da), (qb, db), (qc, dc) in zip(alone, together, reversed_, strict=True):
        assert qa == qb == qc and np.array_equal(da, db) and np.array_equal(da, dc)
    assert len({q for q, _ in alone}) == 7 and np.all(alone[0][1][5] == 0)  # distinct answers; yaw not learned
    with pytest.raises(ValueError, match="batch_size"):
        ReadConfig(batch_size=0)


def test_lockstep_reading_gives_the_line_by_line_retained_sets_bit_for_bit(en01, tmp_path):
    """Lines read in lockstep, judged in shared batches, equal presses pressed once = each line read alone."""
    from learn import checkpoint
    from learn.closed_loop.loop import LineJob, read_lines
    from learn.closed_loop.policy import Policy

    plate, hm = en01
    policy = Policy(checkpoint.load(_random_checkpoint(tmp_path / "p.pt")), batch_size=4)
    pert = PerturbationConfig(press=PressPerturbationConfig(depth_mm=0.1, roll_deg=0.3, pitch_deg=0.3, x_mm=0.3,
                                                            y_mm=0.3))
    cfg = ReadConfig(t_max=2)
    names = ("single", "retry", "full", "oracle")
    with TwinWorld(perturbation=pert, rng=np.random.default_rng(0)) as w:
        w.place_plate(plate, hm)
        alone = {}
        for s in names:
            for j in (0, 3):
                alone[s, j] = read_line(w, plate, j, make_strategy(s, policy), cfg, np.random.default_rng([j, 13]),
                                        (j, 11))
        jobs = [LineJob(w, plate, j, make_strategy(s, policy), (j, 11), np.random.default_rng([j, 13]))
                for s in names for j in (0, 3)]
        finished = []
        shared = read_lines(jobs, cfg, on_done=lambda job: finished.append((job.strategy.name, job.line)))[id(w)]
    assert sorted(finished) == sorted(alone)
    presses = 0
    for job in jobs:
        a, b = alone[job.strategy.name, job.line].retained, job.reading.retained
        assert len(a) == len(b) >= 9
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x.image, y.image) and np.array_equal(x.T_BS_measured, y.T_BS_measured)
            assert (x.q_hat, x.attempts, x.accepted) == (y.q_hat, y.attempts, y.accepted)
            presses += x.attempts
    assert presses > len(jobs) * 9 * 1.3  # retries happened: the lines really ran out of step
    # equal presses were pressed once: every single press is retry's first press at that location
    assert shared.asked == presses
    singles = sum(len(j.reading.retained) for j in jobs if j.strategy.name == "single")
    assert shared.asked - shared.pressed >= singles


def test_a_shared_press_is_judged_once_even_when_its_readers_are_rounds_apart(en01, tmp_path):
    """A lagging reader gets the verdict a shared press was given, not a new one.

    Single and retry share every first press; retry lags behind (3 presses a location), and the policy
    still sees each press once: its verdict is kept with the press.
    """
    from learn import checkpoint
    from learn.closed_loop.loop import LineJob, read_lines
    from learn.closed_loop.policy import Policy

    plate, hm = en01
    policy = Policy(checkpoint.load(_random_checkpoint(tmp_path / "p.pt")), batch_size=4)
    seen = []  # the images the policy is given
    batch = policy.batch
    policy.batch = lambda images: (seen.extend(images), batch(images))[1]
    cfg = ReadConfig(t_max=3)
    with TwinWorld(perturbation=PerturbationConfig(), rng=np.random.default_rng(0)) as w:
        w.place_plate(plate, hm)
        jobs = [LineJob(w, plate, 0, make_strategy(s, policy), (0, 11), np.random.default_rng([0, 13]))
                for s in ("single", "retry")]
        shared = read_lines(jobs, cfg)[id(w)]
    single, retry = (job.reading.retained for job in jobs)
    assert all(r.attempts == 3 and not r.accepted for r in retry)  # a random head never accepts: retry lags
    n = len(single)
    assert n >= 9 and shared.asked == 4 * n and shared.pressed == 3 * n  # its first presses are single's
    assert len(seen) == shared.judged == shared.pressed  # each press's image judged once, none again


def test_a_kept_press_is_the_press_with_its_image_alone(en01):
    """The loop keeps a press's image and poses, the same as the world's press, and lets its maps go."""
    from learn.closed_loop.loop import Presses
    from twin.contact import ideal_T_PS
    from twin.kinematics import matrix_to_pose

    plate, hm = en01
    with TwinWorld(perturbation=PerturbationConfig(), rng=np.random.default_rng(0)) as w:
        w.place_plate(plate, hm)
        u = matrix_to_pose(w.T_BP_nominal @ ideal_T_PS(plate, 0, 2, w.contact, w.window))
        presses = Presses(w)
        press, _done = presses.reader((0, 11))
        kept = press(2, 0, u)
        w.rng = np.random.default_rng([0, 11, 2, 0])  # the stream a kept press of (0, 11) at k = 2, t = 0 uses
        w.reset_robot()
        made = w.press(u)
    assert made.frame.depth_mm.shape == made.frame.raw_gray.shape == made.frame.image.shape == (400, 700)
    assert made.frame.image.max() > 0 and made.frame.force_n > 0  # a real contact
    assert np.array_equal(kept.frame.image, made.frame.image) and kept.frame.force_n == made.frame.force_n
    for a, b in ((kept.T_PS_true, made.T_PS_true), (kept.T_BS_measured, made.T_BS_measured)):
        assert np.array_equal(a, b)
    assert kept.frame.depth_mm is None and kept.frame.raw_gray is None and kept.frame.penetration_tiles is None
    with pytest.raises(ValueError, match="image alone"):
        _ = kept.frame.penetration_mm
    assert press(2, 0, u) is kept and presses.pressed == 1  # asked again: the kept press, not a new one


def test_a_fixed_batch_policy_is_given_whole_batches_while_other_lines_can_move(en01, tmp_path):
    """Left-over presses wait a round for others instead of being padded; a partial batch only when all wait."""
    from learn import checkpoint
    from learn.closed_loop.loop import LineJob, read_lines
    from learn.closed_loop.policy import Policy

    plate, hm = en01
    policy = Policy(checkpoint.load(_random_checkpoint(tmp_path / "p.pt")), batch_size=4)
    sizes = []
    batch = policy.batch
    policy.batch = lambda images: (sizes.append(len(images)), batch(images))[1]
    pert = PerturbationConfig(press=PressPerturbationConfig(depth_mm=0.1, roll_deg=0.3, pitch_deg=0.3, x_mm=0.3,
                                                            y_mm=0.3))
    with TwinWorld(perturbation=pert, rng=np.random.default_rng(0)) as w:
        w.place_plate(plate, hm)
        jobs = [LineJob(w, plate, j, make_strategy(s, policy), (j, 11), np.random.default_rng([j, 13]))
                for s in ("retry", "full", "position") for j in (0, 1, 2)]
        shared = read_lines(jobs, ReadConfig(t_max=2))[id(w)]
    assert sum(sizes) == shared.judged >= 100  # each press judged once
    partial = [n for n in sizes if n % 4]
    # the first round (the three lines' shared first presses) and the last ones, as lines run out, are partial;
    # every other round's left-overs waited (a loop that pads each round's last batch: 24 partial calls here)
    assert sizes[0] == 3 and 1 <= len(partial) <= 4 < len(sizes) - len(partial)


@pytest.mark.slow
def test_a_reading_run_does_not_depend_on_its_worker_processes(tmp_path):
    """jobs=1 and jobs=2: the same Table II, byte-identical retained sets, one complete recording per strategy."""
    from learn.closed_loop.run import run_reading

    ck = _random_checkpoint(tmp_path / "p.pt")
    tables = {}
    for jobs in (1, 2):
        cfg = ReadAppConfig(policy=str(ck), plates=["en06", "zh06"], lines=[1], strategies=["single", "full", "oracle"],
                            jobs=jobs, figures=jobs == 2, progress=False)
        tables[jobs] = run_reading(cfg, tmp_path / f"read{jobs}")
        assert tables[jobs]["seconds"]["jobs"] == jobs
    assert tables[1]["strategies"] == tables[2]["strategies"]
    one = sorted((tmp_path / "read1" / "retained").glob("*/*.npz"))
    assert len(one) == 6
    for p in one:
        assert p.read_bytes() == (tmp_path / "read2" / p.relative_to(tmp_path / "read1")).read_bytes()
    assert (tmp_path / "read2" / "figures" / "full" / "zh06.png").is_file()
    for s in ("single", "full", "oracle"):
        rrd = tmp_path / "read2" / f"read_{s}.rrd"
        proc = subprocess.run([sys.executable, "-m", "rerun_cli", "rrd", "verify", str(rrd)], capture_output=True,
                              text=True)
        assert proc.returncode == 0, proc.stderr[-500:]
    assert not (tmp_path / "read2" / ".parts").exists()


def test_press_metrics_count_presses_and_the_heads_verdicts_and_the_papers_attempts_bound_its_first_presses():
    from learn.closed_loop.reconstruction import LineScore
    from learn.closed_loop.report import first_press_share_bound, press_metrics, table2_markdown

    def line(att, acc, ok):
        return LineScore("p", "en", 0, [1], [1], {}, "a", ok, acc, att)

    lines = [line([1, 1, 2], [True, True, True], [True, False, True]), line([3, 3], [False, True], [True, False])]
    p = press_metrics(lines, 3)
    assert p["stopped_at_press"] == {"1": 40.0, "2": 20.0, "3": 40.0}
    assert p["accepted_at_press"] == {"1": 40.0, "2": 20.0, "3": 20.0} and p["not_accepted"] == 20.0
    h = p["head_on_kept"]
    assert (h["accepted_acceptable"], h["accepted_defective"], h["rejected_acceptable"], h["rejected_defective"]) \
        == (2, 2, 1, 0)
    assert h["false_rejection"] == 33.33 and h["false_acceptance"] == 50.0
    # attempts 2.0 over these locations: at most 50 % can have been accepted at the first press (here 40 %)
    assert first_press_share_bound(2.0, 3) == 50.0 >= p["accepted_at_press"]["1"]
    # the bound is attained when every other location takes all presses: 32 % at one press, 68 % at three
    assert first_press_share_bound(0.32 * 1 + 0.68 * 3, 3) == 32.0
    assert first_press_share_bound(1.0, 3) == 100.0 and first_press_share_bound(1.0, 1) is None
    m = strategy_metrics(lines, t_max=3)
    md = table2_markdown({"strategies": {"retry": m}})
    assert "| retry | paper | ≤ 32.0 / — / — |" in md and "| retry | braille-twin | 40.0 / 20.0 / 20.0 | 20.0 |" in md


def test_plates_are_shared_out_by_their_work_longest_first():
    from learn.closed_loop.run import balanced_shares

    cost = {"a": 10, "b": 9, "c": 1, "d": 1, "e": 1}
    assert balanced_shares(cost, 2) == [["a", "d"], ["b", "c", "e"]]  # 11 / 11 (every other plate: 12 / 10)
    assert balanced_shares(cost, 1) == [list(cost)]
    assert sorted(k for share in balanced_shares(cost, 3) for k in share) == sorted(cost)


def test_a_retained_image_is_encoded_once_for_every_recording(monkeypatch):
    """Strategies that share a press log its image's PNG, encoded once; the entry goes with the array."""
    import gc

    import cv2

    from learn.closed_loop import retained as recording

    image = np.random.default_rng(3).integers(0, 256, (40, 70), dtype=np.uint8)
    want = recording.png(image)
    assert np.array_equal(cv2.imdecode(np.frombuffer(want, np.uint8), cv2.IMREAD_UNCHANGED), image)  # lossless
    recording._PNG.clear()
    calls = []
    encode = cv2.imencode
    monkeypatch.setattr(cv2, "imencode", lambda *a: (calls.append(a[0]), encode(*a))[1])
    assert recording.png(image) == want and recording.png(image) == want and len(calls) == 1
    twin = image.copy()  # equal pixels, another array: its own entry
    assert recording.png(twin) == want and len(calls) == 2
    key = id(image)
    del image
    gc.collect()
    assert key not in recording._PNG and id(twin) in recording._PNG


def test_a_retained_set_keeps_its_images_as_the_recordings_png_and_loads_back_exactly(tmp_path):
    """A retained set's images are the recording's PNG bytes, and come back bit for bit.

    Stored in order; np.load opens the file, load_retained decodes the images, equal sets give equal
    files, and a set whose image is damaged or missing is refused with the file named.
    """
    import zipfile

    from learn.closed_loop.loop import LineReading, Retained
    from learn.closed_loop.retained import png, save_retained
    from twin.inspector import DEFECTS, Inspection

    rng = np.random.default_rng(5)
    images = [rng.integers(0, 256, (400, 700), dtype=np.uint8) for _ in range(3)]
    images[1][:200] = 17  # not every image alike: their order must come back
    rows = [Retained(0, k, im, np.eye(4) * (k + 1), np.eye(4), 0.1 * k, k == 2, k + 1,
                     Inspection({d: int(d == "missing" and k == 0) for d in DEFECTS}, ()))
            for k, im in enumerate(images)]
    path = tmp_path / "a" / "en06_l0.npz"
    save_retained(path, LineReading("en06", 0, rows))
    with zipfile.ZipFile(path) as z:
        pngs = [i for i in z.infolist() if i.filename.startswith("images/")]
        assert [i.filename for i in pngs] == ["images/00000.png", "images/00001.png", "images/00002.png"]
        assert all(i.compress_type == zipfile.ZIP_STORED for i in pngs)
        assert [z.read(i) for i in pngs] == [png(im) for im in images]  # the recording's bytes
    with np.load(path) as z:  # a plain npz to numpy: arrays, and the PNGs as bytes
        assert np.array_equal(z["attempts"], [1, 2, 3]) and z["images/00002.png"] == png(images[2])
    got = load_retained(path)
    assert got["images"].dtype == np.uint8 and np.array_equal(got["images"], np.stack(images))
    assert np.array_equal(got["T_BS"][1], np.eye(4) * 2) and got["accepted"].tolist() == [False, False, True]
    assert got["acceptable"].tolist() == [False, True, True] and got["defects"].sum() == 1
    save_retained(tmp_path / "b.npz", LineReading("en06", 0, rows))
    assert (tmp_path / "b.npz").read_bytes() == path.read_bytes()
    save_retained(tmp_path / "empty.npz", LineReading("en06", 0, []))
    assert load_retained(tmp_path / "empty.npz")["images"].shape == (0, 400, 700)

    def rewritten(name, keep):
        out = tmp_path / name
        with zipfile.ZipFile(path) as src, zipfile.ZipFile(out, "w") as dst:
            for i in src.infolist():
                data = keep(i.filename, src.read(i))
                if data is not None:
                    dst.writestr(i, data)
        return out

    bad = rewritten("bad.npz", lambda n, d: d[:100] if n == "images/00001.png" else d)
    with pytest.raises(ValueError, match=r"bad\.npz: images/00001\.png: 100 bytes that are not a PNG"):
        load_retained(bad)
    short = rewritten("short.npz", lambda n, d: None if n == "images/00002.png" else d)
    with pytest.raises(ValueError, match=r"short\.npz: 2 images for 3 retained locations"):
        load_retained(short)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(path.read_bytes()[:5000])  # a truncated file (a copy cut short)
    with pytest.raises(ValueError, match=r"cut\.npz: not a retained set"):
        load_retained(cut)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match=r"other\.npz: not a retained set \(no q_hat"):
        load_retained(tmp_path / "other.npz")


def test_lines_read_alike_are_decoded_once_with_the_same_result(en01):
    """reconstruct_line's ``decoded`` memo: the decoders run once per (cells, table); results unchanged."""
    from reconstruct.decode import decode_cells

    class CountingDecoder:
        method = "counting"

        def __init__(self):
            self.calls = 0

        def decode(self, masks, table):
            self.calls += 1
            return decode_cells(masks, table)

    plate, hm = en01
    cfg = ReadAppConfig(strategies=["oracle"], plates=["en01"], lines=[1])
    with TwinWorld(perturbation=PerturbationConfig(), rng=np.random.default_rng(0)) as w:
        w.place_plate(plate, hm)
        reading = read_line(w, plate, 1, make_strategy("oracle"), ReadConfig(), np.random.default_rng(1), (0,))
        dec, memo = CountingDecoder(), {}
        alone = reconstruct_line(w, plate, reading, cfg, dec)
        first = reconstruct_line(w, plate, reading, cfg, dec, memo)
        again = reconstruct_line(w, plate, reading, cfg, dec, memo)  # another strategy that read the same cells
    assert dec.calls == 2 and len(memo) == 1  # alone, then once for the two that share the memo
    for lr in (first, again):
        assert lr.read == alone.read and lr.decoded == alone.decoded and lr.decodings == alone.decodings
    assert again.decodings is not first.decodings  # each line keeps its own dict
    assert set(alone.decodings) == {"backtranslate", "counting"} and alone.decoded == alone.decodings["counting"]
