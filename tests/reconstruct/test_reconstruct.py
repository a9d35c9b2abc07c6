import numpy as np
import pytest

from plates.translate import translate
from plates.window import SensingWindow
from reconstruct.cells import read_cells
from reconstruct.decode import LLMConfig, LLMDecoder, decode_cells
from reconstruct.fusion import FusedMap, FusionConfig, fuse
from reconstruct.metrics import cell_matches, pct
from reconstruct.refine import refine
from tests.conftest import make_plate
from tests.fixtures.llm_stub import llm_stub
from twin.contact import ContactConfig, ideal_T_PS
from twin.sensor import TactileSensor


@pytest.fixture(scope="module")
def line_tiles(en01):
    """Ideal-contact images of every location of line 1 of en01, with their true poses."""
    plate, hm = en01
    sensor = TactileSensor()
    cc = ContactConfig()
    tiles = []
    k = 0
    while True:
        try:
            T = ideal_T_PS(plate, 1, k, cc, SensingWindow())
        except ValueError:
            break
        tiles.append((sensor.render(hm, T, np.random.default_rng(k)).image, T))
        k += 1
    return plate, tiles


def test_fusion_of_ideal_tiles_reconstructs_the_line_exactly(line_tiles):
    plate, tiles = line_tiles
    line = plate.lines[1]
    g = plate.geometry
    fm = fuse(tiles, (-14.0, line.y_mm - 9, 190.0, line.y_mm + 9))
    assert fm.M.max() <= 1.0 and fm.M.max() > 0.9
    ref = refine(fm, g.dot_radius_mm)
    truth = [c.mask for c in line.cells]
    first = line.cells[0]
    c = ref.centres_mm[np.abs(ref.centres_mm[:, 1] - line.y_mm) < 1.5 * g.dot_pitch_mm + 0.6]
    read = read_cells(c, (first.x_mm - g.dot_pitch_mm / 2, first.y_mm - g.dot_pitch_mm), g)
    assert read == truth
    assert decode_cells(read, plate.table).text == line.text


def test_fusion_projects_with_the_pose_a_shifted_pose_shifts_the_map(line_tiles):
    _, tiles = line_tiles
    img, T = tiles[2]
    bounds = (0.0, -10.0, 120.0, 20.0)
    a = fuse([(img, T)], bounds)
    T2 = T.copy()
    T2[0, 3] += 3.5  # 100 px at 0.035 mm/px
    b = fuse([(img, T2)], bounds)
    cols_a = np.nonzero(a.M.max(0) > 0.5)[0]
    cols_b = np.nonzero(b.M.max(0) > 0.5)[0]
    assert cols_b.min() - cols_a.min() == pytest.approx(100, abs=1)


def test_fusion_config_names_bad_values():
    with pytest.raises(ValueError, match=r"fusion.threads=0: allowed 1..64"):
        FusionConfig(threads=0)
    with pytest.raises(ValueError, match=r"fusion.resolution_mm=2.0: allowed 0.005..1"):
        FusionConfig(resolution_mm=2.0)


def test_fusion_constants_erode_and_cut():
    img = np.full((400, 700), 255, np.uint8)
    T = np.eye(4)
    fm = fuse([(img, T)], (-13.0, -8.0, 13.0, 8.0), FusionConfig(erode_px=2))
    # the tile covers 700 × 429 canvas pixels (0.035 mm); two pixels are eroded from its border
    on = np.argwhere(fm.M > 0)
    width = on[:, 1].max() - on[:, 1].min() + 1
    assert 700 - 6 <= width <= 700 - 3
    assert fm.M.min() == 0.0


def paper_fusion(tiles, bounds, cfg: FusionConfig) -> np.ndarray:
    """The paper's fusion written plainly: full-canvas perspective warps, float blur, cut, maximum."""
    import cv2

    from reconstruct.fusion import tile_homography

    x0, y0, x1, y1 = bounds
    w, h = int(np.ceil((x1 - x0) / cfg.resolution_mm)), int(np.ceil((y1 - y0) / cfg.resolution_mm))
    M = np.zeros((h, w), np.float32)
    for image, T in tiles:
        win = SensingWindow()
        H = tile_homography(T, image.shape, (x0, y0), cfg.resolution_mm, win.width_mm, win.height_mm)
        binary = (image > cfg.threshold).astype(np.float32)
        warped = cv2.warpPerspective(binary, H, (w, h), flags=cv2.INTER_LINEAR)
        valid = cv2.warpPerspective(np.ones(image.shape, np.uint8), H, (w, h), flags=cv2.INTER_NEAREST)
        k = 2 * cfg.erode_px + 1
        valid = cv2.erode(valid, np.ones((k, k), np.uint8))
        response = cv2.GaussianBlur(warped, (0, 0), cfg.sigma_px)
        M = np.maximum(M, np.where((valid > 0) & (response >= cfg.cut), response, 0))
    return M


@pytest.mark.parametrize("threads", [1, 3])
def test_fusion_equals_the_papers_steps_written_plainly(line_tiles, threads):
    _, tiles = line_tiles
    bounds = (-5.0, -4.0, 80.0, 12.0)
    cfg = FusionConfig(threads=threads)
    got = fuse(tiles[:6], bounds, cfg).M
    want = paper_fusion(tiles[:6], bounds, cfg)
    assert want.max() > 0.9
    diff = np.abs(got - want)
    # the 8-bit warp and the polygon-filled valid region differ from the float warp by rounding only
    # (and by a pixel along the tile borders)
    assert np.median(diff[want > 0]) < 2e-3 and (diff > 0.05).mean() < 2e-3
    assert ((got >= 0.5) != (want >= 0.5)).mean() < 5e-4
    assert ((got > 0) != (want > 0)).mean() < 1e-4  # the same support: same cut, erosion and blur width


def test_refinement_removes_specks_and_splits_merged_dots(en01):
    plate, _ = en01
    r_px = plate.geometry.dot_radius_mm / 0.035
    M = np.zeros((200, 400), np.float32)
    import cv2

    cv2.circle(M, (60, 100), int(r_px), 1.0, -1)  # a dot
    cv2.circle(M, (150, 100), int(r_px), 1.0, -1)  # two dots merged by a bridge
    cv2.circle(M, (150 + 67, 100), int(r_px), 1.0, -1)
    cv2.rectangle(M, (150, 92), (217, 108), 1.0, -1)
    M[10:13, 10:13] = 1.0  # a speck
    out = refine(FusedMap(M, 0.035, (0.0, 0.0)), plate.geometry.dot_radius_mm)
    assert len(out.centres_mm) == 3 and out.removed == 1 and out.split == 1
    xs = np.sort(out.centres_mm[:, 0] / 0.035)
    assert xs[0] == pytest.approx(60, abs=2) and xs[2] - xs[1] > 40


def test_cells_registration_tolerates_a_placement_offset(en01):
    plate, _ = en01
    g = plate.geometry
    line = plate.lines[2]
    truth = [c.mask for c in line.cells]
    centres = plate.dot_centres()
    centres = centres[np.abs(centres[:, 1] - line.y_mm) < 3]
    first = line.cells[0]
    dot1 = (first.x_mm - g.dot_pitch_mm / 2, first.y_mm - g.dot_pitch_mm)
    assert read_cells(centres + np.array([0.9, -0.6]), dot1, g) == truth
    dropped = centres[1:]
    read = read_cells(dropped, dot1, g)
    correct, total = cell_matches(read, truth)
    assert total == len(truth) and correct == len(truth) - 1


def test_decoding_english_exactly_and_chinese_as_pinyin():
    p = make_plate(["Push the bar"], plate_id="d")
    d = decode_cells([c.mask for c in p.lines[0].cells], "en-ueb-g2")
    assert d.text == "Push the bar" and not d.lossy
    zh = decode_cells(list(translate("你好世界", "zhcn-cbs").masks), "zhcn-cbs")
    assert zh.lossy and zh.text == "你好事介"  # homophones: liblouis gives the first Hanzi of each reading
    assert zh.pinyin.split()[:2] == ["ni3", "hao3"]
    assert pct(1, 4) == 25.0 and pct(0, 0) is None


def test_llm_decoder_talks_to_an_openai_compatible_endpoint():
    masks = list(translate("hello world", "en-ueb-g2").masks)
    with llm_stub(" hello world ", requests=1) as (url, seen):
        dec = LLMDecoder(LLMConfig(base_url=url, timeout_s=5))
        assert dec.decode(masks, "en") == "hello world"
    path, body = seen[-1]
    assert path == "/v1/chat/completions" and body["messages"][0]["role"] == "system"
    assert body["messages"][1]["content"] == "⠓⠑⠇⠇⠕⠀⠸⠺"
    with pytest.raises(RuntimeError, match="LLM decoder at http://127.0.0.1:9/v1"):
        LLMDecoder(LLMConfig(base_url="http://127.0.0.1:9/v1", timeout_s=1)).decode(masks, "en")


def test_refine_counts_components_beyond_16_bit_labels():
    """More than 65,535 specks: labels must not wrap or fail."""
    from reconstruct.fusion import FusedMap
    from reconstruct.refine import RefineConfig, refine

    M = np.zeros((600, 600), np.float32)
    M[::2, ::2] = 1.0  # 90,000 isolated one-pixel components
    out = refine(FusedMap(M=M, resolution_mm=0.035, origin_mm=(0.0, 0.0)), 0.75, RefineConfig())
    assert out.removed == 90_000 and len(out.centres_mm) == 0


def _fuse_in_child(tiles, bounds, queue):
    queue.put(float(fuse(tiles, bounds, FusionConfig(threads=2)).M.sum()))


def test_fusion_threads_work_in_a_forked_child(line_tiles):
    """A child forked after the parent used the tile pool gets a pool of its own (no hang)."""
    import multiprocessing as mp

    _, tiles = line_tiles
    bounds = (-5.0, -4.0, 40.0, 12.0)
    want = float(fuse(tiles[:3], bounds, FusionConfig(threads=2)).M.sum())  # the parent's pool exists now
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_fuse_in_child, args=(tiles[:3], bounds, queue))
    child.start()
    child.join(timeout=60)
    alive = child.is_alive()
    if alive:
        child.kill()
    assert not alive and child.exitcode == 0
    assert queue.get(timeout=5) == pytest.approx(want, rel=1e-6)
