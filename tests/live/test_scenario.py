"""The approach scenario's options: --conditions (the scene it runs in), the default preset,
and the simulated camera's noise (issue 21, item 3)."""

import json

import numpy as np
import pytest

from vplnet.cli import main


@pytest.mark.parametrize("spec, words", [
    ("foo", ["--conditions 'foo'", "neither a preset", "dark-table", "checker", "key=value"]),
    ("dim,colour=2", ["--conditions 'dim,colour=2'", "unknown key 'colour'", "lights",
                      "texture"]),
    ("dim,light=x", ["--conditions 'dim,light=x'", "light='x'", "float"]),
    ("light=9", ["--conditions 'light=9'", "light=9.0", "(0, 3]"]),
    ("paper,texture=wood", ["texture='wood'", "none, checker or grain"]),
])
def test_a_bad_conditions_spec_is_refused_before_training(spec, words, capsys, monkeypatch):
    from vplnet.cli import live

    def never(**kwargs):
        raise AssertionError("trained before the options were checked")

    monkeypatch.setattr(live, "train_scenario_model", never)
    assert main(["live", "--scenario", "approach", "--source", "sim", "--robot", "sim",
                 "--conditions", "paper", spec]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


def test_conditions_need_the_scenario_and_each_spec_once(capsys):
    assert main(["live", "m.npz", "--source", "camera:0", "--conditions", "dim"]) == 2
    assert "--conditions sets the scene of --scenario approach" in capsys.readouterr().err
    assert main(["live", "--scenario", "approach", "--source", "sim", "--robot", "sim",
                 "--conditions", "dim", "spot", "dim"]) == 2
    assert "--conditions dim spot dim: a SPEC is given twice" in capsys.readouterr().err


def test_the_same_parser_as_the_simulator():
    """--conditions takes what vplnet sim generate --conditions takes: one parser."""
    from vplnet.cli import live
    from vplnet.sim import parse_conditions

    assert live.parse_conditions is parse_conditions


class _Stop(Exception):
    pass


def test_the_scenario_trains_the_recommended_preset_by_default(monkeypatch):
    from vplnet.cli import live

    seen = []

    def spy(*, estimator, **kwargs):
        seen.append(estimator.get_params())
        raise _Stop

    monkeypatch.setattr(live, "train_scenario_model", spy)
    for extra, descriptor, llm in (([], "HOG", "soft"), (["--preset", "paper"], None, "wta")):
        # (main reports the spy's exception as a failed run)
        assert main(["live", "--scenario", "approach", "--source", "sim", "--robot", "sim",
                     *extra]) == 1
        p = seen.pop()
        assert (type(p["descriptor"]).__name__ if p["descriptor"] is not None else None) \
            == descriptor
        assert p["llm_mode"] == llm
        assert (p["n_vq"], p["n_pca"], p["n_llm"]) == ((12, 32, 3) if descriptor else (12, 8, 20))


@pytest.fixture(scope="module")
def sim():
    sim = pytest.importorskip("vplnet.sim")
    try:
        sim.HandCameraScene(32, 32).close()
    except sim.SimUnavailable as exc:
        pytest.skip(f"no simulator here: {exc}")
    return sim


def test_one_episode_under_a_preset_through_main(sim, monkeypatch, tmp_path, capsys):
    """Train once (a small scenario model, in the paper's conditions), run under 'dim'."""
    from vplnet.cli import live
    from vplnet.live import _scenario

    trained, scenes = [], []
    real_train, real_scene = _scenario.train_scenario_model, _scenario.HandCameraScene

    def small(**kwargs):
        trained.append(kwargs)
        return real_train(n_gestures=60, n_grasps=15, n_none=12, **kwargs)

    def scene(*size, **kwargs):
        s = real_scene(*size, **kwargs)
        scenes.append(s.conditions)
        return s

    monkeypatch.setattr(live, "train_scenario_model", small)
    monkeypatch.setattr(_scenario, "HandCameraScene", scene)
    out = tmp_path / "stats.json"
    assert main(["live", "--scenario", "approach", "--source", "sim", "--robot", "sim",
                 "--episodes", "1", "--conditions", "dim", "--stats-json", str(out)]) == 0
    assert len(trained) == 1
    # the training scene is the paper's; the episodes ran under dim light
    assert scenes[0] == sim.Conditions() and scenes[-1] == sim.CONDITION_PRESETS["dim"]
    printed = capsys.readouterr().out
    assert "approach scenario, 1 episodes (seed 0, conditions dim):" in printed
    stats = json.loads(out.read_text())
    assert stats["conditions"] == "dim" and stats["summary"]["conditions"] == "dim"
    assert stats["summary"]["episodes"] == 1 and len(stats["episodes"]) == 1
    assert stats["summary"]["motions_without_gesture"] == 0


def test_the_simulated_camera_adds_its_noise_to_every_frame(sim):
    from vplnet.live._sim import CAMERA_NOISE_SD, SimSource, camera_noise

    with sim.HandCameraScene(64, 48) as scene:
        clean = scene.render()
        given = np.full_like(clean, 128)
        src = SimSource(scene, noise_sd=CAMERA_NOISE_SD, rng=np.random.default_rng(0),
                        before_frame=lambda k, t: given if k == 1 else None)
        a, b = src._read(), src._read()
    d = a.astype(int) - clean
    assert abs(d.std() - CAMERA_NOISE_SD) < 0.1 and abs(d.mean()) < 0.05
    assert 1.3 < (b.astype(int) - 128).std() < 1.7  # a given picture (the grip's) too
    assert np.array_equal(camera_noise(clean, 1.5, np.random.default_rng(0)), a)
    with pytest.raises(ValueError, match=r"noise_sd=-1 should be a number in \[0, 64\]"):
        SimSource(None, noise_sd=-1)


def test_train_conditions_share_the_frames_out_and_are_checked(sim, monkeypatch, capsys):
    """--train-conditions renders the training frames under each SPEC in turn (the
    gestures, grasps and views without a hand shared out evenly); the default trains in
    the paper's conditions only, as before."""
    from vplnet.live import _scenario

    made, scenes = [], []
    real_generate, real_scene = _scenario.generate_set, _scenario.HandCameraScene

    def generate(out, n_gestures, n_grasps, *, conditions=None, **kw):
        made.append((n_gestures, n_grasps, conditions))
        return real_generate(out, n_gestures, n_grasps, conditions=conditions, **kw)

    def scene(*size, **kw):
        s = real_scene(*size, **kw)
        scenes.append(s.conditions)
        return s

    monkeypatch.setattr(_scenario, "generate_set", generate)
    monkeypatch.setattr(_scenario, "HandCameraScene", scene)
    model, _, cal = _scenario.train_scenario_model(
        n_gestures=20, n_grasps=15, n_none=7, train_conditions=["paper", "grain", "light=0.7"])
    assert [(g, o) for g, o, _ in made] == [(7, 5), (7, 5), (6, 5)]
    assert [c.texture for _, _, c in made] == ["none", "grain", "none"]
    assert [c.light for _, _, c in made] == [1.0, 1.0, 0.7]
    assert [s.texture for s in scenes] == ["none", "grain", "none"]
    assert int(model.cell_sizes_.sum()) == 20 + 15 + 7 and cal.method == "error"
    with pytest.raises(ValueError, match=r"n_grasps=12 over 3 train_conditions gives 4 or 5 "
                                         r"a condition; each needs 0 or at least 5"):
        _scenario.train_scenario_model(n_gestures=20, n_grasps=12,
                                       train_conditions=["paper", "grain", "dim"])
    # the options: checked before training, and only where the scenario trains
    for argv, words in [
        (["--train-conditions", "grain", "spot,colour=2"],
         ["--train-conditions 'spot,colour=2'", "unknown key 'colour'"]),
        (["--train-conditions", "grain", "grain"], ["--train-conditions grain grain: a SPEC "
                                                    "is given twice"]),
    ]:
        assert main(["live", "--scenario", "approach", "--source", "sim", "--robot", "sim",
                     *argv]) == 2
        err = capsys.readouterr().err
        assert all(w in err for w in words) and "Traceback" not in err, err
    assert main(["live", "m.npz", "--scenario", "approach", "--source", "sim", "--robot",
                 "sim", "--train-conditions", "grain"]) == 2
    assert "--train-conditions sets the scene of the model" in capsys.readouterr().err
