"""locomo view / locomo plot: the stored extras, the HTML animation in a real headless Chromium, the
plots, every kind of result (whole-body, centroidal, ADMM, simulated), and bad or foreign files."""
import os
import shutil

import numpy as np
import pytest

from locomo import results
from locomo.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
MASS_G = 9.81


@pytest.fixture(scope="module")
def trot(tmp_path_factory):
    """anymal_trot solved by the CLI (about 0.1 s)."""
    out = tmp_path_factory.mktemp("trot")
    assert main(["solve", "anymal_trot", "--out", str(out), "--quiet"]) == 0
    return out / "anymal_trot.npz"


# ------------------------------------------------------------------ what a legged result stores
def test_legged_extras_are_consistent_with_the_dynamics(trot):
    import locomo

    a, _ = results.load(trot)
    T = len(a["node_dt"])
    assert str(a["robot"]) == "anymal" and str(a["kind"]) == "whole_body"
    assert list(a["contact_frame_names"]) == ["LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"]
    assert a["contact_force_world"].shape == (T, 4, 3) and a["com"].shape == (T + 1, 3)
    np.testing.assert_allclose(a["node_dt"][a["node_dt"] > 0], 0.01)
    # trotting: two touchdowns of two feet, contacts of the swing pair off during the steps
    assert list(a["footstep_nodes"]) == [27, 27, 55, 55]
    assert np.all(a["node_dt"][[27, 55]] == 0)
    assert a["contact_active"].sum(axis=1).min() == 2 and a["contact_active"].sum(axis=1).max() == 4
    # inactive feet carry NaN forces, active ones finite forces
    active = a["contact_active"].astype(bool)
    contact_nodes = a["node_dt"] > 0
    assert np.all(np.isfinite(a["contact_force_world"][contact_nodes][active[contact_nodes]]))
    assert np.all(np.isnan(a["contact_force_world"][~active]))
    # Newton on the centroidal momentum (world-aligned forces): p_{k+1} - p_k ≈ dt (Σ f + m g)
    m = locomo.robots.load("anymal").mass
    p = a["linear_momentum"]
    gravity = np.array([0.0, 0.0, -m * MASS_G])
    errors = []
    for k in np.flatnonzero(contact_nodes):
        total = np.nansum(a["contact_force_world"][k], axis=0)
        errors.append(np.linalg.norm((p[k + 1] - p[k]) / a["node_dt"][k] - (total + gravity)) / (m * MASS_G))
    assert np.median(errors) < 0.02, np.median(errors)
    # footstep targets: the first pair moves half a step (0.075 m), the second a whole step (0.15 m)
    builder = __import__("locomo.gaits", fromlist=["QuadrupedGait"]).QuadrupedGait(locomo.robots.load("anymal"))
    feet0 = builder.foot_positions(builder.x_default)
    for frame, target, node in zip(a["footstep_frames"], a["footstep_targets"], a["footstep_nodes"]):
        step = 0.075 if node == 27 else 0.15
        np.testing.assert_allclose(target[:2], feet0[frame][:2] + [step, 0.0], atol=1e-12)
    assert a["torque_limit"].shape == (12,) and np.all(a["torque_limit"] > 0)
    assert float(a["friction_coefficient"]) == 0.7


# ------------------------------------------------------------------ synthetic results of other kinds
FEET = ["LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"]


def centroidal_arrays(prefix="", n=41, dt=0.02, mass=30.0):
    """A CoM swaying over four fixed feet, with forces that hold it (Σ f = m (c̈ − g))."""
    t = dt * np.arange(n)
    com = np.stack([0.05 * np.sin(2 * np.pi * t), 0.03 * np.sin(4 * np.pi * t), 0.45 + 0.02 * np.cos(2 * np.pi * t)], 1)
    feet = np.array([[0.35, 0.2, 0.0], [0.35, -0.2, 0.0], [-0.35, 0.2, 0.0], [-0.35, -0.2, 0.0]])
    acc = np.gradient(np.gradient(com, dt, axis=0), dt, axis=0)
    total = mass * (acc[:-1] + [0, 0, MASS_G])
    force = np.repeat(total[:, None, :] / 4, 4, axis=1)
    force[n // 2:, 0] = np.nan          # LF lifts off half way
    force[n // 2:, 1:] *= 4 / 3
    vel = np.gradient(com, dt, axis=0)
    L = np.stack([np.zeros(n), 0.1 * np.sin(2 * np.pi * t), np.zeros(n)], 1)
    return {prefix + "xs": np.hstack([com, vel, L]), prefix + "com": com, prefix + "dt": np.array(dt),
            prefix + "contact_frame_names": np.array(FEET), prefix + "contact_force_world": force,
            prefix + "contact_positions": np.repeat(feet[None], n - 1, axis=0),
            prefix + "angular_momentum": L, prefix + "friction_coefficient": np.array(0.6)}


def write(tmp_path, name, arrays, summary):
    npz, _ = results.save(str(tmp_path), name, arrays, summary)
    return npz


@pytest.fixture
def kinds(tmp_path, trot):
    wb, wb_summary = results.load(trot)
    wb = {k: v for k, v in wb.items() if k != "run_id"}
    files = {"centroidal": write(tmp_path, "centroidal", dict(centroidal_arrays(), kind=np.array("centroidal")),
                                 {"kind": "centroidal"})}
    admm = dict(wb, kind=np.array("admm"), **centroidal_arrays("centroidal_", n=len(wb["xs"]), dt=0.01),
                admm_primal_residual=np.array([1.0, 0.1, 0.01]), admm_dual_residual=np.array([0.5, 0.05, 0.02]),
                terrain_boxes=np.array([[1.0, 0.0, 0.05, 0.3, 1.0, 0.1], [1.3, 0.0, 0.1, 0.3, 1.0, 0.2]]))
    files["admm"] = write(tmp_path, "admm", admm, {"kind": "admm"})
    # locomo.sim's names: t, xs, xs_plan, us, no kind; robot and friction_mu in the summary
    xs = np.asarray(wb["xs"])
    sim = {"xs": xs, "t": 0.01 * np.arange(len(xs)), "xs_plan": xs + 0.0,
           "us": np.array([u for u in wb["us"] if len(u)])}
    files["simulated"] = write(tmp_path, "sim", sim, {"robot": "anymal", "friction_mu": 0.8})
    return files


def test_every_kind_loads_with_its_levels(kinds):
    from locomo import viz

    m = viz.load_motion(kinds["centroidal"])
    assert m.kind == "centroidal" and [lv.kind for lv in m.levels] == ["centroidal"]
    lv = m.levels[0]
    np.testing.assert_allclose(lv.time[-1], 0.8)
    assert lv.contact_active[:20].all() and not lv.contact_active[20:, 0].any()
    m = viz.load_motion(kinds["admm"])
    assert [lv.label for lv in m.levels] == ["whole body", "centroidal"]
    assert set(m.history) >= {"cost", "admm_primal_residual", "admm_dual_residual"}
    m = viz.load_motion(kinds["simulated"])
    assert m.kind == "simulated" and [lv.label for lv in m.levels] == ["simulated", "plan"]
    assert m.levels[0].robot == "anymal" and m.levels[0].friction_coefficient == 0.8
    np.testing.assert_allclose(m.levels[1].time, m.levels[0].time)


def test_a_diverged_simulation_is_shown_up_to_its_last_finite_state(kinds, tmp_path):
    from locomo import viz

    a, summary = results.load(kinds["simulated"])
    a = {k: v for k, v in a.items() if k != "run_id"}
    a["xs"] = np.asarray(a["xs"]).copy()
    a["xs"][40:] = np.nan
    m = viz.load_motion(write(tmp_path, "fell", a, {"robot": "anymal"}))
    assert [len(lv.time) for lv in m.levels] == [40, 40] and len(m.levels[0].us) == 39
    assert np.all(np.isfinite(m.levels[0].xs))


# ------------------------------------------------------------------ plots
def _png_is_a_figure(path):
    from PIL import Image

    img = np.asarray(Image.open(path).convert("L"), dtype=float)
    assert img.shape[0] > 200 and img.shape[1] > 300, img.shape
    # a figure with curves and text: many pixels far from the white background
    assert np.mean(img < 128) > 0.005, (path, np.mean(img < 128))


def test_plot_writes_every_figure(trot, tmp_path, capsys):
    assert main(["plot", str(trot), "--out", str(tmp_path)]) == 0
    names = sorted(os.listdir(tmp_path))
    assert names == sorted(f"anymal_trot_{f}.png" for f in
                           ("base_com", "contact_forces", "joint_torques", "momentum", "convergence", "summary"))
    for name in names:
        _png_is_a_figure(tmp_path / name)
    assert capsys.readouterr().out.count("wrote ") == 6


@pytest.mark.parametrize("kind, expected", [
    ("centroidal", {"base_com", "contact_forces", "momentum", "summary"}),
    ("admm", {"base_com", "contact_forces", "joint_torques", "momentum", "convergence", "summary"}),
    ("simulated", {"base_com", "joint_torques", "summary"}),
])
def test_plot_every_kind(kinds, kind, expected, tmp_path):
    out = tmp_path / "plots"
    assert main(["plot", kinds[kind], "--out", str(out)]) == 0
    stem = os.path.basename(kinds[kind])[:-4]
    assert {n[len(stem) + 1:-4] for n in os.listdir(out)} == expected
    for n in os.listdir(out):
        _png_is_a_figure(out / n)


# ------------------------------------------------------------------ the HTML animation
def test_html_embeds_everything(kinds, tmp_path, capsys):
    from locomo import viz
    from locomo.viz import scene

    out = tmp_path / "c.html"
    assert main(["view", kinds["centroidal"], "--html", str(out)]) == 0
    text = out.read_text()
    assert "MeshCat.Viewer" in text and "locomoReady" in text
    # nothing fetched from outside: no http(s) URL in a src/href, no module import
    assert 'src="http' not in text and "href=\"http" not in text
    commands, camera = scene.build_scene(viz.load_motion(kinds["centroidal"]))
    assert len(commands) > 10 and np.all(np.isfinite(camera["position"]))
    assert "file://" in capsys.readouterr().out


def test_admm_scene_has_both_levels_terrain_forces_and_cones(kinds):
    import base64

    import umsgpack

    from locomo import viz
    from locomo.viz import scene

    commands, _ = scene.build_scene(viz.load_motion(kinds["admm"]))
    decoded = [umsgpack.unpackb(base64.b64decode(c)) for c in commands]
    paths = {c["path"] for c in decoded if c["type"] in ("set_object", "set_transform")}
    for path in ("/meshcat/whole_body/robot/base_0", "/meshcat/whole_body/forces/LF_FOOT/shaft",
                 "/meshcat/whole_body/cones/RH_FOOT", "/meshcat/whole_body/footstep_targets/3",
                 "/meshcat/whole_body/com_trace", "/meshcat/centroidal/com", "/meshcat/centroidal/cones/LF_FOOT",
                 "/meshcat/terrain/0", "/meshcat/terrain/1", "/meshcat/ground"):
        assert path in paths, path
    animation = next(c for c in decoded if c["type"] == "set_animation")
    clips = {a["path"]: a["clip"] for a in animation["animations"]}
    # the centroidal CoM ball follows the CoM, beside the whole body (shifted along -y)
    keys = {t["name"]: t["keys"] for t in clips["/meshcat/centroidal/com"]["tracks"]}
    com = viz.load_motion(kinds["admm"]).levels[1].com
    positions = np.array([k["value"] for k in keys[".position"]])
    np.testing.assert_allclose(positions[:, [0, 2]], com[:, [0, 2]], atol=1e-12)
    assert np.ptp(positions[:, 1] - com[:, 1]) < 1e-12 and positions[0, 1] - com[0, 1] < -1.0
    # LF lifts off half way: its cone is hidden from then on
    visible = [k["value"] for t in clips["/meshcat/centroidal/cones/LF_FOOT"]["tracks"] if t["name"] == ".visible"
               for k in t["keys"]]
    n = len(com)
    assert all(visible[: (n // 2) - 1]) and not any(visible[n // 2 + 1: n - 1])


def _screenshot(page, t):
    from PIL import Image
    import io

    page.evaluate(f"viewer.animator.seek({t})")
    page.wait_for_timeout(150)
    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"), dtype=int)


def _changed(a, b):
    return np.abs(a - b).max(axis=2) > 24


def _open(browser, path, errors, requests):
    page = browser.new_page(viewport={"width": 640, "height": 480})
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("request", lambda r: requests.append(r.url))
    page.goto("file://" + os.path.abspath(path))
    page.wait_for_function("window.locomoReady === true", timeout=30000)
    page.evaluate("viewer.animator.pause()")
    return page


def test_animation_in_headless_chromium(trot, kinds, tmp_path):
    """The real thing: Debian's Chromium loads the file with no server and no network, the robot is drawn
    where it stands, and two times of the animation look different."""
    assert CHROMIUM, "chromium is not installed (the Makefile's `browser` target installs it)"
    from playwright.sync_api import sync_playwright

    html = tmp_path / "anymal_trot.html"
    assert main(["view", str(trot), "--html", str(html)]) == 0
    size_mb = html.stat().st_size / 1e6
    assert 1 < size_mb < 10, size_mb
    errors, requests = [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
        try:
            page = _open(browser, html, errors, requests)
            duration = page.evaluate("window.locomoDuration")
            assert duration == pytest.approx(0.54)
            early, late = _screenshot(page, 0.1), _screenshot(page, 0.45)
            page.evaluate('viewer.scene_tree.find(["meshcat", "whole_body", "robot"]).object.visible = false')
            no_robot = _screenshot(page, 0.45)
            page.close()
            c_page = _open(browser, _admm_html(kinds, tmp_path), errors, requests)
            admm = _screenshot(c_page, 0.2)
        finally:
            browser.close()
    assert not errors, errors
    assert all(u.startswith(("file:", "data:", "blob:")) for u in requests), requests
    h, w = late.shape[:2]
    robot = _changed(late, no_robot)
    # the robot covers a good part of the view, around the middle of the image (the camera aims at it)
    assert robot.mean() > 0.03, robot.mean()
    ys, xs = np.nonzero(robot)
    assert h / 4 < ys.mean() < 3 * h / 4 and w / 4 < xs.mean() < 3 * w / 4, (ys.mean(), xs.mean())
    # the two times differ (the legs and the force arrows move)
    assert _changed(early, late).mean() > 0.002, _changed(early, late).mean()
    # an ADMM result draws something besides the background and the ground
    assert len(np.unique(admm.reshape(-1, 3), axis=0)) > 200


def _admm_html(kinds, tmp_path):
    out = tmp_path / "admm.html"
    assert main(["view", kinds["admm"], "--html", str(out)]) == 0
    return out


# ------------------------------------------------------------------ bad or foreign files
def _error(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("locomo: error: ") and "\n" not in err, err
    return err


@pytest.mark.parametrize("command", ["view", "plot"])
def test_bad_files_are_clear_errors(command, tmp_path, capsys, kinds):
    extra = ["--html", str(tmp_path / "x.html")] if command == "view" else ["--out", str(tmp_path / "p")]
    assert "not found" in _error(capsys, [command, str(tmp_path / "missing.npz")] + extra)
    (tmp_path / "text.npz").write_text("not a zip")
    assert "not a locomo results file" in _error(capsys, [command, str(tmp_path / "text.npz")] + extra)
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    assert "not a locomo results file" in _error(capsys, [command, str(tmp_path / "foreign.npz")] + extra)
    bad = {
        "kind": (dict(xs=np.zeros((3, 9)), kind=np.array("banana")), "kind 'banana'"),
        "robot": (dict(xs=np.zeros((3, 37)), robot=np.array("r2d2"), dt=np.array(0.1)), "unknown robot 'r2d2'"),
        "width": (dict(xs=np.zeros((3, 5)), robot=np.array("anymal"), dt=np.array(0.1)), "nq + nv = 37"),
        "time": (dict(xs=np.zeros((3, 9)), kind=np.array("centroidal")), "no time axis"),
        "force": (dict(centroidal_arrays(), kind=np.array("centroidal"),
                       contact_force_world=np.zeros((40, 4, 2))), "'contact_force_world' has shape (40, 4, 2)"),
        "positions": ({k: v for k, v in centroidal_arrays().items() if k != "contact_positions"} |
                      {"kind": np.array("centroidal")}, "needs 'contact_positions'"),
        "nan": (dict(xs=np.full((3, 9), np.nan), kind=np.array("centroidal"), dt=np.array(0.1)), "all finite"),
        "mu": (dict(centroidal_arrays(), kind=np.array("centroidal"), friction_coefficient=np.array(-1.0)),
               "'friction_coefficient' must be > 0"),
    }
    for name, (arrays, message) in bad.items():
        path = write(tmp_path, name, arrays, {})
        assert message in _error(capsys, [command, path] + extra), name
    # an npz and a JSON from different runs
    write(tmp_path, "mix", centroidal_arrays(), {"kind": "centroidal"})
    os.replace(kinds["centroidal"][:-4] + ".json", tmp_path / "mix.json")
    assert "different runs" in _error(capsys, [command, str(tmp_path / "mix.npz")] + extra)


def test_view_writes_beside_the_results_and_opens_a_browser_only_with_a_display(kinds, monkeypatch, capsys):
    import webbrowser

    opened = []
    monkeypatch.setattr(webbrowser, "open", lambda url: opened.append(url) or True)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    html = kinds["centroidal"][:-4] + ".html"
    assert main(["view", kinds["centroidal"]]) == 0
    assert os.path.getsize(html) > 800_000 and not opened  # no display: never a console browser
    assert "open it in a browser: file://" in capsys.readouterr().out
    monkeypatch.setenv("DISPLAY", ":0")
    assert main(["view", kinds["centroidal"][:-4] + ".json"]) == 0
    assert opened == ["file://" + os.path.abspath(html)]


def test_a_result_without_a_robot_is_refused(tmp_path, capsys):
    assert main(["solve", "cartpole", "--out", str(tmp_path), "--quiet"]) in (0, 1)
    capsys.readouterr()
    assert "needs 'robot'" in _error(capsys, ["view", str(tmp_path / "cartpole.npz"), "--html", str(tmp_path / "c.html")])


def test_bad_output_paths(kinds, tmp_path, capsys):
    assert "--html must name an .html file" in _error(capsys, ["view", kinds["centroidal"], "--html", str(tmp_path)])
    (tmp_path / "file").write_text("")
    assert "is not a folder" in _error(capsys, ["view", kinds["centroidal"], "--html", str(tmp_path / "file" / "a.html")])
    assert "can't be used as a folder" in _error(capsys, ["plot", kinds["centroidal"], "--out", str(tmp_path / "file")])


def test_key_frames_skip_pre_impulse_states_and_are_capped():
    from locomo.viz import Level, scene

    time = np.array([0.0, 0.1, 0.1, 0.2])  # an impulse between states 1 and 2
    level = Level("x", "centroidal", time, np.zeros((4, 9)))
    assert list(scene._frames(level)) == [0, 2, 3]
    level = Level("x", "centroidal", 1e-3 * np.arange(5000), np.zeros((5000, 9)))
    frames = scene._frames(level)
    assert len(frames) == scene.MAX_FRAMES and frames[0] == 0 and frames[-1] == 4999
    assert np.all(np.diff(frames) > 0)
