"""Learned kinematic feasibility (thesis ch. 2): sampling, GMM fits chosen by KL(KDE‖GMM), the model's
log-density, exact gradient and PSD Hessian approximation, files, CLI, shipped models."""
import json
import os

import numpy as np
import pytest

from locomo import feasibility
from locomo.cli import main
from locomo.feasibility import FeasibilityModel, FeasibilityModelError, feasibility_cost, fit, sampling

SMALL = dict(samples=300, k_max=3, mc_samples=400, plots=False)


@pytest.fixture(scope="module")
def anymal_sampler():
    return sampling.KinematicSampler("anymal")


@pytest.fixture(scope="module")
def learned():
    return feasibility.learn("anymal", seed=3, frames=["LF_FOOT", "RH_FOOT"], **SMALL)


def mixture(seed=0, k=3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((k, 3, 3)) * 0.1
    cov = A @ A.transpose(0, 2, 1) + 0.01 * np.eye(3)
    w = rng.uniform(0.2, 1.0, k)
    return FeasibilityModel(w / w.sum(), rng.standard_normal((k, 3)) * 0.2, cov, "test", "frame")


def test_samples_are_collision_free_within_limits_and_com_in_frame(anymal_sampler):
    import pinocchio as pin

    s = anymal_sampler.sample(200, seed=5)
    m = anymal_sampler.model
    assert s.configurations.shape == (200, m.nq)
    assert np.all(s.configurations >= m.lowerPositionLimit) and np.all(s.configurations <= m.upperPositionLimit)
    assert s.draws == 200 + s.rejected and 0.5 < s.rejection_rate < 0.95   # ANYmal: ~83 %
    assert s.collision_pairs < s.info["all_pairs"]                           # the SRDF removed pairs
    data, gdata = m.createData(), anymal_sampler.geometry.createData()
    fid = m.getFrameId("LH_FOOT")
    for q, c_local in zip(s.configurations[:20], s.com["LH_FOOT"][:20]):
        assert not pin.computeCollisions(m, data, anymal_sampler.geometry, gdata, q, False)
        c = pin.centerOfMass(m, data, q)
        pin.updateFramePlacements(m, data)
        np.testing.assert_allclose(c_local, data.oMf[fid].actInv(c), atol=1e-12)
    # configurations the sampler rejected really collide
    rng = np.random.default_rng(1)
    qs = anymal_sampler.random_configurations(rng, 50)
    flags = [anymal_sampler.self_colliding(q) for q in qs]
    assert any(flags) and not all(flags)
    for q, f in zip(qs, flags):
        assert f == bool(pin.computeCollisions(m, data, anymal_sampler.geometry, gdata, q, False))


def test_reproducible_with_a_fixed_seed(learned):
    again = feasibility.learn("anymal", seed=3, frames=["LF_FOOT", "RH_FOOT"], **SMALL)
    for frame, model in learned.models.items():
        np.testing.assert_array_equal(model.weights, again.models[frame].weights)
        np.testing.assert_array_equal(model.means, again.models[frame].means)
        np.testing.assert_array_equal(model.covariances, again.models[frame].covariances)
        assert model.fit["kl_kde_gmm"] == again.models[frame].fit["kl_kde_gmm"]
    other = feasibility.learn("anymal", seed=4, frames=["LF_FOOT"], **SMALL)
    assert not np.array_equal(other.samples.com["LF_FOOT"], learned.samples.com["LF_FOOT"])


def test_fit_diagnostics_and_size_rule(learned):
    for frame, model in learned.models.items():
        f = model.fit
        assert len(f["kl_kde_gmm"]) == 3 and all(np.isfinite(f["kl_kde_gmm"]))
        assert model.n_components == f["chosen_k"]
        kl = np.array(f["kl_kde_gmm"])
        k = f["chosen_k"] - 1
        assert kl[k] - kl.min() <= max(fit.KL_TOL, 2 * f["kl_diff_stderr"][k]) + 1e-15
        assert all(kl[i] - kl.min() > max(fit.KL_TOL, 2 * f["kl_diff_stderr"][i]) for i in range(k))
        assert f["n_samples"] == 300 and f["draws"] == learned.samples.draws
    # the rule itself
    assert fit.choose_size([0.5, 0.1, 0.09, 0.2], [0.0, 0.0, 0.0, 0.0]) == 1
    assert fit.choose_size([0.5, 0.3, 0.09], [0.0, 0.2, 0.0]) == 1   # within 2 standard errors
    assert fit.choose_size([0.5, 0.3, 0.09], [0.0, 0.01, 0.0]) == 2


def test_kl_estimate_of_a_gaussian_is_small_and_of_a_bad_fit_large():
    rng = np.random.default_rng(0)
    pts = rng.standard_normal((2000, 3)) * [0.1, 0.2, 0.3]
    model, f, cands, kde = fit.fit_mixtures(pts, k_max=2, seed=0, mc_samples=2000)
    assert f["kl_kde_gmm"][0] < 0.05
    shifted = FeasibilityModel([1.0], [[1.0, 0.0, 0.0]], [np.diag([0.01, 0.04, 0.09])])
    x = kde.resample(2000, seed=1).T
    kl_shifted = np.mean(kde.logpdf(x.T) - shifted.log_density(x))
    assert kl_shifted > 10   # ≈ ½ (1 m / 0.1 m)² = 50


def test_samples_denser_than_points_one_metre_away(learned):
    rng = np.random.default_rng(0)
    for frame, model in learned.models.items():
        pts = learned.samples.com[frame]
        d = rng.standard_normal(pts.shape)
        away = pts + d / np.linalg.norm(d, axis=1, keepdims=True)
        lp, la = model.log_density(pts), model.log_density(away)
        assert np.mean(lp > la) > 0.97, frame
        assert np.median(lp - la) > 3.0, frame


def test_log_density_matches_scipy_and_is_stable_far_away():
    from scipy.stats import multivariate_normal

    m = mixture()
    x = np.random.default_rng(2).standard_normal((50, 3)) * 0.3
    ref = np.log(sum(w * multivariate_normal(mu, S).pdf(x) for w, mu, S in zip(m.weights, m.means, m.covariances)))
    np.testing.assert_allclose(m.log_density(x), ref, rtol=1e-10)
    far = m.log_density([100.0, -50.0, 30.0])          # exp underflows; logsumexp does not
    assert np.isfinite(far) and far < -1e4
    assert np.all(np.isfinite(m.gradient([100.0, -50.0, 30.0])))
    assert np.all(np.isfinite(m.cost_hessian_approximation([100.0, -50.0, 30.0])))
    assert isinstance(m.log_density([0.0, 0.0, 0.0]), float)


def test_gradient_and_hessian_against_finite_differences():
    m = mixture(seed=1, k=4)
    h = 1e-6
    for c in np.random.default_rng(3).standard_normal((10, 3)) * 0.3:
        E = np.eye(3) * h
        g_fd = np.array([(m.log_density(c + e) - m.log_density(c - e)) / (2 * h) for e in E])
        np.testing.assert_allclose(m.gradient(c), g_fd, rtol=1e-6, atol=1e-6)
        H_fd = np.array([(m.gradient(c + e) - m.gradient(c - e)) / (2 * h) for e in E])
        np.testing.assert_allclose(m.hessian(c), H_fd, rtol=1e-5, atol=1e-4)
    # vectorized = pointwise
    pts = np.random.default_rng(4).standard_normal((5, 3)) * 0.3
    np.testing.assert_allclose(m.gradient(pts), [m.gradient(p) for p in pts])


def test_hessian_approximation_is_psd_and_exact_for_one_component():
    m = mixture(seed=2, k=5)
    pts = np.random.default_rng(5).standard_normal((200, 3)) * 0.5
    H = m.cost_hessian_approximation(pts)
    assert np.min(np.linalg.eigvalsh(H)) > 0
    # the exact cost Hessian −∇² log p is indefinite somewhere between the components; the approximation
    # is the exact one plus the responsibility-weighted covariance of the component gradients (⪰ 0)
    exact = -m.hessian(pts)
    assert np.min(np.linalg.eigvalsh(exact)) < 0
    assert np.min(np.linalg.eigvalsh(H - exact)) > -1e-9
    single = FeasibilityModel([1.0], [[0.1, 0.2, 0.3]], [np.diag([0.01, 0.04, 0.09])])
    np.testing.assert_allclose(single.cost_hessian_approximation([0.5, 0.0, 1.0]), np.diag([100, 25, 1 / 0.09]))
    np.testing.assert_allclose(-single.hessian([0.5, 0.0, 1.0]), np.diag([100, 25, 1 / 0.09]))


def test_feasibility_cost_over_contacts():
    models = [mixture(seed=6), mixture(seed=7, k=2)]
    rng = np.random.default_rng(8)
    placements = []
    for _ in models:
        import pinocchio as pin

        M = np.eye(4)
        M[:3, :3] = pin.exp3(rng.standard_normal(3))
        M[:3, 3] = rng.standard_normal(3) * 0.2
        placements.append(M)
    c = np.array([0.1, -0.05, 0.2])
    cost, g, H = feasibility_cost(models, c, placements)
    expect = -sum(m.log_density(M[:3, :3].T @ (c - M[:3, 3])) for m, M in zip(models, placements))
    assert cost == pytest.approx(expect, rel=1e-12)
    h = 1e-6
    g_fd = [(feasibility_cost(models, c + e, placements)[0] - feasibility_cost(models, c - e, placements)[0]) / (2 * h)
            for e in np.eye(3) * h]
    np.testing.assert_allclose(g, g_fd, rtol=1e-6, atol=1e-6)
    assert np.min(np.linalg.eigvalsh(H)) > 0
    with pytest.raises(ValueError, match="same length"):
        feasibility_cost(models, c, placements[:1])
    with pytest.raises(ValueError, match="c must be a finite 3-vector"):
        feasibility_cost(models, [np.nan, 0, 0], placements)


def test_model_file_round_trip(tmp_path, learned):
    model = learned.models["LF_FOOT"]
    path = model.save(tmp_path / "m.json")
    assert os.listdir(tmp_path) == ["m.json"]
    umask = os.umask(0)
    os.umask(umask)
    assert os.stat(path).st_mode & 0o777 == 0o666 & ~umask   # not the temporary file's 0600
    back = FeasibilityModel.load_file(path)
    np.testing.assert_array_equal(back.means, model.means)
    np.testing.assert_array_equal(back.covariances, model.covariances)
    assert back.robot == "anymal" and back.frame == "LF_FOOT" and back.fit == json.loads(json.dumps(model.fit))
    d = json.loads(open(path).read())
    assert set(d) >= {"format", "robot", "frame", "weights", "means", "covariances", "fit"}


def test_learn_writes_models_and_plots(tmp_path):
    r = feasibility.learn("anymal", samples=200, seed=0, frames=["LF_FOOT"], k_max=2, mc_samples=200,
                          out=tmp_path / "out")
    names = sorted(os.listdir(tmp_path / "out"))
    assert names == ["anymal__LF_FOOT.json", "anymal__LF_FOOT_projections.png", "anymal__kl.png",
                     "anymal__samples.png"]
    for n in names:
        if n.endswith(".png"):
            assert open(tmp_path / "out" / n, "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    assert len(r.files) == 4


@pytest.mark.parametrize("content, message", [
    ("{oops", "not valid JSON"),
    ('{"format": "x"}', "format must be"),
    ('{"format": "locomo.feasibility_model/1", "weights": [1]}', "missing field 'means'"),
    ('{"format": "locomo.feasibility_model/1", "weights": [0.5, 0.6], "means": [[0,0,0],[1,1,1]], '
     '"covariances": [[[1,0,0],[0,1,0],[0,0,1]], [[1,0,0],[0,1,0],[0,0,1]]]}', "sum to 1"),
    ('{"format": "locomo.feasibility_model/1", "weights": [1], "means": [[0,0,0]], '
     '"covariances": [[[1,0,0],[0,-1,0],[0,0,1]]]}', "positive definite"),
    ('{"format": "locomo.feasibility_model/1", "weights": [1], "means": [[0,0]], '
     '"covariances": [[[1,0,0],[0,1,0],[0,0,1]]]}', "covariances must be 1×2×2"),
])
def test_bad_model_files(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(FeasibilityModelError, match=message):
        FeasibilityModel.load_file(path)


def test_bad_inputs_are_rejected():
    with pytest.raises(ValueError, match="unknown robot 'nobot'"):
        feasibility.learn("nobot", samples=10)
    with pytest.raises(ValueError, match="unknown frame 'HAND' for robot 'anymal'"):
        feasibility.learn("anymal", samples=10, frames=["HAND"])
    for n in (0, -5, 2.5, True):
        with pytest.raises(ValueError, match="samples must be an integer"):
            feasibility.learn("anymal", samples=n)
    with pytest.raises(ValueError, match="k_max"):
        feasibility.learn("anymal", samples=10, k_max=0)
    with pytest.raises(ValueError, match="k_max .* must not exceed samples"):
        feasibility.learn("anymal", samples=3, k_max=5)
    with pytest.raises(ValueError, match="reduced model"):
        feasibility.learn("talos_legs", samples=10)
    with pytest.raises(ValueError, match="seed must be"):
        sampling.KinematicSampler("anymal").sample(10, seed=-1)
    m = mixture()
    with pytest.raises(ValueError, match="c must be a point of size 3"):
        m.log_density([0.0, 1.0])
    with pytest.raises(ValueError, match="c must be finite"):
        m.gradient([0.0, np.inf, 0.0])
    with pytest.raises(FeasibilityModelError, match="weights must be > 0"):
        FeasibilityModel([1.5, -0.5], np.zeros((2, 3)), [np.eye(3)] * 2)
    with pytest.raises(FeasibilityModelError, match="means must be finite"):
        FeasibilityModel([1.0], [[np.nan, 0, 0]], [np.eye(3)])
    with pytest.raises(ValueError, match="no feasibility model for robot 'hyq'"):
        feasibility.load("hyq", "lf_foot")
    with pytest.raises(ValueError, match="no feasibility model for frame 'base_link' of 'anymal'"):
        feasibility.load("anymal", "base_link")


def test_shipped_models_load_by_name():
    shipped = feasibility.available()
    assert shipped["anymal"] == sorted(["LF_FOOT", "RF_FOOT", "LH_FOOT", "RH_FOOT"])
    assert shipped["talos"] == sorted(["left_sole_link", "right_sole_link", "gripper_left_base_link",
                                       "gripper_right_base_link"])
    rng = np.random.default_rng(0)
    for robot, frames in shipped.items():
        for frame in frames:
            m = feasibility.load(robot, frame)
            assert (m.robot, m.frame) == (robot, frame)
            assert m.fit["n_samples"] == 20000 and m.n_components == m.fit["chosen_k"]
            pts = m.sample(500, seed=1)
            d = rng.standard_normal(pts.shape)
            away = pts + d / np.linalg.norm(d, axis=1, keepdims=True)
            inside, outside = m.log_density(pts), m.log_density(away)
            # feet: the CoM spreads ~0.1–0.4 m around them; hands: ~0.35–0.45 m (the arm's reach), so
            # 1 m away is only ~2.5 σ there
            assert np.mean(inside > outside) > (0.85 if "gripper" in frame else 0.97), (robot, frame)
            assert np.median(inside - outside) > 4.0, (robot, frame)


def test_cli_learn_and_show(tmp_path, capsys):
    out = tmp_path / "models"
    rc = main(["feasibility", "learn", "anymal", "--samples", "150", "--seed", "2", "--out", str(out),
               "--frames", "RF_FOOT", "--max-components", "2", "--mc-samples", "200", "--no-plots", "--quiet"])
    assert rc == 0
    assert os.listdir(out) == ["anymal__RF_FOOT.json"]
    assert "150 collision-free configurations" in capsys.readouterr().out
    assert main(["feasibility", "show", "anymal", "--file", str(out / "anymal__RF_FOOT.json")]) == 0
    assert "anymal / RF_FOOT" in capsys.readouterr().out
    assert main(["feasibility", "show", "talos", "--frame", "left_sole_link"]) == 0
    assert "talos / left_sole_link" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["feasibility", "learn", "robotx"], "unknown robot 'robotx'"),
    (["feasibility", "learn", "anymal", "--samples", "0"], "--samples must be in"),
    (["feasibility", "learn", "anymal", "--seed", "-1"], "--seed must be in"),
    (["feasibility", "learn", "anymal", "--frames", "NOPE"], "unknown frame 'NOPE'"),
    (["feasibility", "learn", "anymal", "--samples", "5", "--max-components", "9"], "must not exceed"),
    (["feasibility", "show", "robotx"], "no feasibility model for robot 'robotx'"),
    (["feasibility", "show", "anymal", "--frame", "base"], "no feasibility model for frame 'base'"),
    (["feasibility", "show", "anymal", "--file", "/nonexistent.json"], "can't read"),
])
def test_cli_bad_input_one_line_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_phase_cost_over_a_contact_sequence_phase(tmp_path, learned):
    from locomo.contacts import Contact, Phase

    M = np.eye(4)
    M[:3, 3] = [0.3, 0.2, 0.0]
    N = np.eye(4)
    N[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    N[:3, 3] = [-0.3, -0.2, 0.0]
    phase = Phase(0.1, [Contact("LF_FOOT", M), Contact("RH_FOOT", N)])
    c = np.array([0.05, 0.0, 0.45])
    cost, g, H = feasibility.phase_cost("anymal", phase, c)
    lf, rh = feasibility.load("anymal", "LF_FOOT"), feasibility.load("anymal", "RH_FOOT")
    expect = -lf.log_density(c - M[:3, 3]) - rh.log_density(N[:3, :3].T @ (c - N[:3, 3]))
    assert cost == pytest.approx(expect, rel=1e-12)
    assert feasibility.phase_cost("anymal", Phase(0.1, []), c)[0] == 0.0
    with pytest.raises(ValueError, match="no feasibility model for frame 'base'"):
        feasibility.phase_cost("anymal", Phase(0.1, [Contact("base")]), c)
    # models from a folder written by learn
    for model in learned.models.values():
        model.save(tmp_path / feasibility.model_filename("anymal", model.frame))
    own = feasibility.load("anymal", "LF_FOOT", directory=tmp_path)
    np.testing.assert_array_equal(own.means, learned.models["LF_FOOT"].means)
    with pytest.raises(FeasibilityModelError, match="can't read"):
        feasibility.load("anymal", "LH_FOOT", directory=tmp_path)
    with pytest.raises(TypeError, match="phase must be"):
        feasibility.phase_cost("anymal", [M], c)


def test_sampling_gives_up_when_everything_collides(monkeypatch, anymal_sampler):
    monkeypatch.setattr(anymal_sampler, "self_colliding", lambda q: True)
    with pytest.raises(RuntimeError, match="only 0 of .* free of self-collision"):
        anymal_sampler.sample(2, seed=0)


def test_a_robot_whose_srdf_disables_no_pair_gets_a_clear_error():
    # iCub's SRDF disables no collision pair: adjacent links touch in every configuration
    with pytest.raises(RuntimeError, match=r"'icub' are free of self-collision.*SRDF should disable them: .*/"):
        feasibility.learn("icub", samples=2, k_max=1)


@pytest.mark.parametrize("robot, reference", [("talos", "half_sitting"), ("anymal", "standing")])
def test_the_reference_posture_is_feasible_and_lifting_the_com_is_not(robot, reference):
    from locomo import robots

    s = sampling.KinematicSampler(robot)
    q = robots.load(robot).reference_configuration(reference)[7:]   # without the free-flyer
    assert q.size == s.model.nq
    for frame, c in zip(s.frames, s.com_in_frames(q)):
        m = feasibility.load(robot, frame)
        typical = m.log_density(m.sample(2000, seed=0))
        # measured: the 54th–96th percentile of the model's own samples; 1 m higher: 4–27 nats less
        assert np.mean(typical < m.log_density(c)) > 0.4, frame
        assert m.log_density(c) - m.log_density(c + [0.0, 0.0, 1.0]) > 3.0, frame
