"""The 3D animation and the HTML report (issue 14): the geometry and frame selection (fast), the
recorded poses read back from the page, no network reference and the size of a 30 s run's page,
the video decoded back, and the pages in headless Chromium (Debian's package) through playwright."""

import csv
import json
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import random_rotation

from scenarios.outputs.animate import (
    FPS,
    AnimationError,
    body_mesh,
    frame_rows,
    load_animation,
    nearest_rows,
    place,
    plotly_js,
    sphere_mesh,
    write_page,
    write_video,
)
from scenarios.outputs.report_html import decimate, write_report_html
from scenarios.outputs.results import read_results, write_results

IN_CI = bool(os.environ.get("CI"))
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",  # WebGL without a GPU
    "--enable-unsafe-swiftshader",
]
STATION = "station-smc-s2"


# ---------------------------------------------------------------- fast: geometry and frames


def test_frames_are_recorded_rows_at_the_display_rate():
    t = np.arange(0.0, 15.0, 0.005)
    rows = frame_rows(t, FPS)
    assert rows[0] == 0 and rows[-1] == len(t) - 1 and np.all(np.diff(rows) > 0)
    gaps = np.diff(t[rows])
    assert gaps.max() <= 1 / FPS + 0.005 + 1e-12 and gaps[:-1].min() >= 1 / FPS - 0.005 - 1e-12
    assert len(rows) == pytest.approx(15.0 * FPS, abs=2)
    # every frame time is the recorded time nearest to its tick
    ticks = np.arange(0.0, t[-1], 1 / FPS)
    assert np.allclose(t[nearest_rows(t, ticks)], ticks, atol=0.0025 + 1e-12)
    assert list(nearest_rows(np.array([0.0, 1.0, 2.0]), np.array([-1.0, 0.4, 0.6, 5.0]))) == [0, 0, 1, 2]


def test_meshes_are_a_sphere_of_radius_r_s_and_a_body_with_its_nose_on_x():
    r = 0.115
    v, faces, colour = sphere_mesh(r)
    assert np.allclose(np.linalg.norm(v, axis=1), r)
    assert set(colour) == {0, 1} and abs(colour.mean() - 0.5) < 0.1  # the octant pattern, half each
    assert faces.max() < len(v)
    bv, bf, bc = body_mesh(r, 0.4)
    assert bv[:, 2].min() > r and bv[:, 2].max() == pytest.approx(0.8)  # above the ball, up to 2 l
    nose = bv[np.unique(bf[bc == 1])]
    assert nose[:, 0].min() > 0 and bv[:, 0].argmax() in np.unique(bf[bc == 1])  # the heading is +x


def test_place_is_a_rigid_motion():
    rng = np.random.default_rng(3)
    R = random_rotation(rng)
    v, _, _ = sphere_mesh(0.2)
    c = np.array([1.0, -2.0, 0.2])
    x = place(R.ravel(), c, v)
    assert np.allclose(np.linalg.norm(x - c, axis=1), 0.2)
    assert np.allclose(x[5] - c, R @ v[5]) and np.allclose((x[1] - x[0]) @ (x[2] - x[0]), (v[1] - v[0]) @ (v[2] - v[0]))


def test_decimation_keeps_the_envelope():
    x = np.linspace(0, 10, 100_000)
    y = np.sin(40 * x) + (x > 7.3) * 5.0 * (np.abs(x - 7.30001) < 1e-4)  # a spike of one sample
    xd, yd = decimate(x, y, 300)
    assert len(xd) <= 600 and np.all(np.diff(xd) > 0)
    assert yd.max() == y.max() and yd.min() == y.min()


# ---------------------------------------------------------------- runs written to a results folder


@pytest.fixture(scope="module")
def results(tmp_path_factory, scenario_result, fmu_dir):
    """station-smc-s2 (15 s), push-persistent (30 s) and a 5 s station-smc-s2 named 'station-short'."""
    from scenarios.engine.master import run
    from scenarios.format.scenario import SCENARIO_DIR, load_scenario

    out = tmp_path_factory.mktemp("results")
    write_results(scenario_result(STATION), out, figures=False)
    write_results(scenario_result("push-persistent"), out, figures=False)
    short = load_scenario(SCENARIO_DIR / f"{STATION}.toml", fmu_dir, stop_time=5.0)
    short.name = "station-short"
    write_results(run(short), out, figures=False)
    _roa_sweep(out / "sweeps", fmu_dir)
    return out


def _roa_sweep(out, fmu_dir):
    """A region-of-attraction sweep summary (roa-attitude's spec, made-up outcomes: recovered up to
    30 deg towards 0 and 180 deg, up to 10 deg towards 90 and 270 deg)."""
    from scenarios.studies.sweeping import SWEEP_DIR, load_sweep, write_sweep

    roa = load_sweep(SWEEP_DIR / "roa-attitude.toml", fmu_dir)
    tilts, directions = (10.0, 30.0, 50.0), (0.0, 90.0, 180.0, 270.0)
    rows = [
        {"pipeline": p, "run": k, "tilt": t, "direction": d, "status": "ok", "message": "",
         "success": t <= (30.0 if d in (0.0, 180.0) else 10.0), "min_b3z": 0.5, "final_b3z": 0.99}
        for k, (p, t, d) in enumerate((p, t, d) for p in roa.pipelines for t in tilts for d in directions)
    ]  # fmt: skip
    write_sweep(roa, rows, 1.0, out, "test")


def _embedded(page):
    """The animation data embedded in a page (the JSON of its first viewer)."""
    m = re.search(r'<script type="application/json" class="ballbot-data"[^>]*>(.*?)</script>', page, re.S)
    return json.loads(m.group(1).replace("<\\/", "</"))


@pytest.mark.slow
def test_the_page_shows_the_recorded_poses(results):
    """Must-show 3: every frame's ball position, R_b and R_s in the page are the CSV's at that time."""
    page = write_page(load_animation(results, STATION), results / "a.html").read_text()
    data = _embedded(page)
    result, _ = read_results(results, STATION)
    (robot,) = data["robots"]
    assert robot["label"] == "plant" and data["t"] == robot["t"]
    assert len(data["t"]) == pytest.approx((result.t[-1] - result.t[0]) * FPS, abs=2)
    for k, t in enumerate(data["t"]):
        (row,) = np.flatnonzero(np.abs(result.t - t) < 1e-9)
        for name in ("R_b", "R_s"):
            recorded = [result.data[f"plant.{name}[{i},{j}]"][row] for i in (1, 2, 3) for j in (1, 2, 3)]
            assert np.allclose(robot[name][k], recorded, atol=5e-7), (name, t)
            R = np.reshape(robot[name][k], (3, 3))
            assert np.allclose(R.T @ R, np.eye(3), atol=5e-6)  # still a rotation after rounding
        assert np.allclose(robot["p"][k], [result.data["plant.p[1]"][row], result.data["plant.p[2]"][row]], atol=5e-7)
    assert data["ref"]["p"][0] == [0.0, 0.0]  # the set point, recorded as ref.p_ref


@pytest.mark.slow
def test_an_overlaid_run_holds_its_last_pose_after_its_end(results):
    anim = load_animation(results, STATION, ["station-short"])
    main, short = anim.robots
    assert (main.label, short.label) == (f"{STATION}: plant", "station-short: plant")
    result, _ = read_results(results, "station-short")
    assert np.all(np.abs(short.t - np.minimum(anim.t, result.t[-1])) <= 0.0025 + 1e-12)
    late = anim.t > result.t[-1]
    assert late.any() and np.all(short.R_b[late] == short.R_b[late][0])
    assert np.allclose(main.R_b[~late], short.R_b[~late], atol=1e-12)  # the same run for its first 5 s


@pytest.mark.slow
def test_a_missing_signal_is_named(results):
    result, summary = read_results(results, "station-short")
    names = [n for n in result.data if not n.startswith("plant.R_s")]
    with open(results / "no-rs.csv", "w", newline="") as f:
        csv.writer(f).writerows(
            [["time", *names]] + np.column_stack([result.t] + [result.data[n] for n in names]).tolist()
        )
    (results / "no-rs.json").write_text(json.dumps(summary))
    with pytest.raises(AnimationError, match=r"no-rs: plant\.R_s not recorded.*record list"):
        load_animation(results, "no-rs")
    with pytest.raises(AnimationError, match=r"no .*nothing\.csv: run 'ballbot run nothing' first"):
        load_animation(results, "nothing")


NETWORK = re.compile(r"(?:https?|ftp|wss?)://|\bsrc\s*=|<link\b|<iframe\b|@import|url\(|\bhref\s*=\s*[\"'](?!#)")


def _outside_plotly(page):
    """The page with its one inline copy of plotly.js removed (checked to be the package's own)."""
    js = plotly_js()
    assert page.count(js) == 1, "plotly.js inline exactly once"
    return page.replace(js, "")


@pytest.mark.slow
def test_pages_reference_nothing_on_the_network_and_a_30_s_run_is_under_10_mb(results):
    """Must-show 2: no URL, src, link, import or url() outside plotly.js (whose URLs serve only
    map traces, never used here; the browser test logs every request), and the size."""
    path = write_page(load_animation(results, "push-persistent"), results / "push-persistent.html")
    page = path.read_text()
    assert len(_embedded(page)["t"]) == pytest.approx(30.0 * FPS, abs=2)
    assert path.stat().st_size < 10e6, path.stat().st_size
    report = write_report_html(results)
    for text in (page, report.read_text()):
        found = NETWORK.findall(_outside_plotly(text))
        assert not found, found
    assert report.stat().st_size < 4 * 1.5e6 + len(plotly_js())  # one plotly.js, the runs decimated


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_the_video_decodes_back_with_one_frame_per_animation_frame(results, tmp_path, suffix):
    """Must-show 4: written by imageio (Pillow for GIF, imageio-ffmpeg for MP4), read back by it."""
    import imageio.v3 as iio

    fps = 3.0
    anim = load_animation(results, "station-short", fps=fps)  # 5 s: 16 frames of ~0.4 s each to draw
    path = write_video(anim, tmp_path / f"a{suffix}", fps)
    frames = list(iio.imiter(path, plugin="pillow" if suffix == ".gif" else "FFMPEG"))
    assert len(frames) == len(anim.t) == len(frame_rows(read_results(results, "station-short")[0].t, fps)) == 16
    first, middle = (np.asarray(f, dtype=float)[..., :3] for f in (frames[0], frames[len(frames) // 4]))
    assert first.std() > 10  # drawn, not a blank frame
    assert np.abs(first - middle).mean() > 0.5  # the robot moved between them


# ---------------------------------------------------------------- headless Chromium


@pytest.fixture(scope="module")
def browser():
    if not Path(CHROMIUM).exists():
        if IN_CI:
            pytest.fail("chromium is missing: .ci/run installs it")
        pytest.skip("needs chromium (Debian package)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_FLAGS)
        yield b
        b.close()


class Visit:
    """A page opened in Chromium, its console errors, uncaught exceptions and every request."""

    def __init__(self, browser, path):
        self.page = browser.new_page(viewport={"width": 1400, "height": 900})
        self.errors, self.requests = [], []
        self.page.on("console", lambda m: m.type == "error" and self.errors.append(m.text))
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.url = path.resolve().as_uri()
        self.page.goto(self.url)

    def viewer(self, expression):
        return self.page.evaluate(
            f"(async () => {{ const v = Object.values(window.ballbotViewers)[0]; {expression} }})()"
        )

    def shot(self, selector):
        from io import BytesIO

        from PIL import Image

        return np.asarray(Image.open(BytesIO(self.page.locator(selector).screenshot())).convert("RGB"), dtype=float)

    def check_clean(self):
        assert not self.errors, self.errors
        assert set(self.requests) == {self.url}, self.requests  # the file itself, nothing else


def _drawn(image):
    """A 3D view with the ball and body drawn: many distinct colours, the ball's red among them."""
    colours = len(np.unique(image.reshape(-1, 3).astype(int), axis=0))
    red = np.sum((image[..., 0] > 150) & (image[..., 1] < 90) & (image[..., 2] < 90))
    return colours > 200 and red > 50


def _two_frames_differ(visit, selector):
    visit.viewer("await v.ready; v.show(0);")
    before = visit.shot(selector)
    assert _drawn(before)
    visit.viewer("v.show(Math.floor(v.n / 10));")
    after = visit.shot(selector)
    assert _drawn(after)
    assert np.mean(np.any(before != after, axis=-1)) > 0.002  # t = 0 (tilted 48 deg) and t = 1.5 s differ


@pytest.mark.slow
def test_animation_page_in_chromium(browser, results):
    """Must-show 1 (animation): no console error, the 3D view drawn, two frames differ, and the
    ball and body vertices drawn at frame k are c + R v with the CSV's R_s, R_b and p."""
    path = write_page(load_animation(results, STATION), results / "station.html")
    visit = Visit(browser, path)
    visit.page.wait_for_function("Object.keys(window.ballbotViewers).length > 0")
    _two_frames_differ(visit, ".ballbot-anim .view")
    k = 123
    drawn = visit.viewer(
        f"v.show({k}); const gd = document.querySelector('.ballbot-anim .view');"
        " const r = JSON.parse(document.querySelector('script.ballbot-data').textContent).robots[0];"
        " const xyz = (i) => [gd.data[i].x, gd.data[i].y, gd.data[i].z];"
        " return {t: v.times[v.frame()], ball: xyz(r.traces.ball), body: xyz(r.traces.body), frame: v.frame()};"
    )
    assert drawn["frame"] == k
    result, summary = read_results(results, STATION)
    (row,) = np.flatnonzero(np.abs(result.t - drawn["t"]) < 1e-9)
    col = lambda name: np.array([result.data[f"plant.{name}[{i},{j}]"][row] for i in (1, 2, 3) for j in (1, 2, 3)])
    r_s, l = summary["robots"]["plant"]["r_s"], summary["robots"]["plant"]["l"]
    c = np.array([result.data["plant.p[1]"][row], result.data["plant.p[2]"][row], r_s])
    assert np.allclose(np.transpose(drawn["ball"]), place(col("R_s"), c, sphere_mesh(r_s)[0]), atol=2e-6)
    assert np.allclose(np.transpose(drawn["body"]), place(col("R_b"), c, body_mesh(r_s, l)[0]), atol=2e-6)
    visit.viewer("v.play(true); await new Promise((r) => setTimeout(r, 1500)); v.play(false);")
    assert visit.viewer("return v.frame();") > k  # playing moves on from the frame shown
    visit.check_clean()


@pytest.mark.slow
def test_report_page_in_chromium(browser, results):
    """Must-show 1 (report): no console error, its plots drawn, an animation shown on demand and
    drawn, two of its frames differ."""
    visit = Visit(browser, write_report_html(results))
    visit.page.wait_for_function("window.ballbotPlotsDrawn > 0")
    assert visit.page.locator(f"section#{STATION} table td", has_text="final_error").count() == 1
    button = visit.page.locator(f"section#{STATION} button.load")
    button.scroll_into_view_if_needed()
    button.click()
    visit.page.wait_for_function("Object.keys(window.ballbotViewers).length === 1")
    selector = f"section#{STATION} .ballbot-anim .view"
    _two_frames_differ(visit, selector)
    assert math.isclose(visit.viewer("return v.times[v.n - 1];"), read_results(results, STATION)[0].t[-1])
    sweep = visit.page.locator("section#sweep-roa-attitude .plot")
    sweep.scroll_into_view_if_needed()
    visit.page.wait_for_function("document.querySelector('section#sweep-roa-attitude .plot').data !== undefined")
    drawn = visit.page.evaluate("document.querySelector('section#sweep-roa-attitude .plot').data[0]")
    assert (drawn["theta"], drawn["r"]) == ([0, 90, 180, 270, 0], [30, 10, 30, 10, 30])  # a closed curve
    assert visit.page.locator("section#sweep-roa-attitude .main-svg").count() > 0
    visit.check_clean()


def test_the_command_names_a_missing_run_and_a_bad_video_name(tmp_path, capsys):
    from scenarios.command.cli import main

    assert main(["--out", str(tmp_path), "animate", "nothing"]) == 2
    assert f"no {tmp_path / 'nothing.csv'}: run 'ballbot run nothing' first" in capsys.readouterr().err
    assert main(["--out", str(tmp_path), "animate", "nothing", "--video", "a.avi"]) == 2
    assert "video a.avi: the format is given by the extension, .mp4 or .gif" in capsys.readouterr().err


@pytest.mark.slow
def test_the_command_writes_the_page_and_the_video(results, tmp_path, capsys):
    from scenarios.command.cli import main

    page, video = tmp_path / "p.html", tmp_path / "v.gif"
    args = ["--out", str(results), "animate", STATION, "--overlay", "station-short", "-o", str(page)]
    assert main([*args, "--video", str(video), "--fps", "2"]) == 0
    assert capsys.readouterr().out.split() == [str(page), str(video)]
    labels = [r["label"] for r in _embedded(page.read_text())["robots"]]
    assert labels == [f"{STATION}: plant", "station-short: plant"]


@pytest.mark.slow
def test_a_planned_run_shows_the_planned_robot_beside_the_actual_one(browser, scenario_result, tmp_path):
    """docs/trajectory.md: the TrajectoryController's recorded plan (p_plan, R_b_plan) is a second,
    translucent robot of the page, frame by frame the recorded values, its ball unturned; the page
    has no console error."""
    name = "circle-planned-frictionless"
    write_results(scenario_result(name), tmp_path, figures=False)
    path = write_page(load_animation(tmp_path, name), tmp_path / "planned.html")
    data = _embedded(path.read_text())
    plant, plan = data["robots"]
    assert (plant["label"], plan["label"]) == ("plant", "ctrl plan")
    result, _ = read_results(tmp_path, name)
    for k, t in enumerate(data["t"]):
        (row,) = np.flatnonzero(np.abs(result.t - t) < 1e-9)
        R = [result.data[f"ctrl.R_b_plan[{i},{j}]"][row] for i in (1, 2, 3) for j in (1, 2, 3)]
        assert np.allclose(plan["R_b"][k], R, atol=5e-7) and plan["R_s"][k] == [1, 0, 0, 0, 1, 0, 0, 0, 1]
        assert np.allclose(plan["p"][k], [result.data[f"ctrl.p_plan[{i}]"][row] for i in (1, 2)], atol=5e-7)
    visit = Visit(browser, path)
    visit.page.wait_for_function("Object.keys(window.ballbotViewers).length > 0")
    visit.check_clean()


def test_a_spectrogram_figure_is_drawn_as_a_heatmap_in_the_report_with_no_console_error(browser, fmu_dir, tmp_path):
    """docs/ripple.md: the gyro spectrogram of circle-ripple-uncancelled in report.html, a heatmap
    with each wheel's expected frequency drawn over it."""
    from scenarios.command.cli import main

    assert (
        main(["--fmus", str(fmu_dir), "--out", str(tmp_path), "run", "circle-ripple-uncancelled", "--stop", "2"]) == 0
    )
    visit = Visit(browser, write_report_html(tmp_path))
    plot = "section#circle-ripple-uncancelled .plot"
    visit.page.locator(plot).first.scroll_into_view_if_needed()
    visit.page.wait_for_function(f"document.querySelector('{plot}').data !== undefined")
    types = visit.page.evaluate(f"document.querySelector('{plot}').data.map((d) => d.type)")
    assert types[0] == "heatmap" and types[1:] == ["scatter"] * 3, types
    assert visit.page.locator(f"{plot} .main-svg").count() > 0
    visit.check_clean()


@pytest.mark.slow
def test_the_api_animation_shows_inline_as_a_notebook_would_with_no_console_error(browser, fmu_dir, tmp_path):
    """Must-show 1 (API): ``Result.animate()``'s ``_repr_html_``, placed in a page as Jupyter places
    a cell's output, draws the 3D view in its iframe, shows different frames, logs no console error
    and fetches nothing; ``save`` writes the page ``ballbot animate`` writes."""
    import scenarios

    result = scenarios.run(STATION, stop=3.0, fmus=fmu_dir)
    view = result.animate()
    host = tmp_path / "notebook.html"
    host.write_text(f"<!DOCTYPE html><html><body><div class='output'>{view._repr_html_()}</div></body></html>")
    visit = Visit(browser, host)
    visit.page.wait_for_function("document.querySelector('iframe').contentWindow.ballbotViewers !== undefined")
    frame = visit.page.frames[1]
    frame.wait_for_function("Object.keys(window.ballbotViewers).length > 0")
    show = "(async (k) => { const v = Object.values(window.ballbotViewers)[0]; await v.ready; v.show(k); })"
    view_locator = visit.page.frame_locator("iframe").locator(".ballbot-anim .view")
    from io import BytesIO

    from PIL import Image

    shots = []
    for k in (0, 60):
        frame.evaluate(show, k)
        shots.append(np.asarray(Image.open(BytesIO(view_locator.screenshot())).convert("RGB"), dtype=float))
    assert _drawn(shots[0]) and _drawn(shots[1])
    assert np.mean(np.any(shots[0] != shots[1], axis=-1)) > 0.002
    assert not visit.errors, visit.errors
    assert set(visit.requests) <= {visit.url, "about:srcdoc"}, visit.requests
    saved = view.save(tmp_path / "station.html")
    assert saved.read_text(encoding="utf-8") == view.html()
