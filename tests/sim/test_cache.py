"""``cached_set``: a simulated set generated once into the cache, in a folder named after the
generator, MuJoCo, the counts, the seed and the size; read from there afterwards; generated
again when asked or when the folder is incomplete; the cache folder from the environment."""

import json
from pathlib import Path

import pytest

from vplnet.data import load_image_set
from vplnet.sim import (
    GENERATOR_VERSION,
    CachedSet,
    cached_set,
    default_cache_dir,
    generate_set,
)
from vplnet.sim._render import import_mujoco


def _key(n_gestures, n_grasps, seed, size):
    return (f"sim-v{GENERATOR_VERSION}-mujoco{import_mujoco().__version__}-g{n_gestures}"
            f"-o{n_grasps}-s{seed}-{size[0]}x{size[1]}-paper")


def test_the_cache_folder_comes_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("VPLNET_CACHE_DIR", str(tmp_path / "mine"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "mine"
    monkeypatch.setenv("VPLNET_CACHE_DIR", "")
    assert default_cache_dir() == tmp_path / "xdg" / "vplnet"
    monkeypatch.delenv("VPLNET_CACHE_DIR")
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "vplnet"
    assert not (tmp_path / "home").exists()  # not created


def test_generated_once_then_read_from_the_cache(tmp_path):
    announced = []
    size = (64, 48)
    first = cached_set(6, 0, seed=3, size=size, cache_dir=tmp_path / "cache",
                       on_generate=announced.append)
    folder = tmp_path / "cache" / _key(6, 0, 3, size)
    assert isinstance(first, CachedSet)
    assert first.folder == folder and first.generated and announced == [folder]
    assert first.meta["n_gestures"] == 6 and "frames_per_second" in first.meta
    assert len(load_image_set(folder)) == 6
    files = {p.name: p.read_bytes() for p in (folder / "images").iterdir()}

    again = cached_set(6, 0, seed=3, size=size, cache_dir=tmp_path / "cache",
                       on_generate=announced.append)
    assert again.folder == folder and not again.generated and announced == [folder]
    assert again.meta == json.loads((folder / "meta.json").read_text())
    assert again.meta["seed"] == 3

    regen = cached_set(6, 0, seed=3, size=size, cache_dir=tmp_path / "cache",
                       regenerate=True, on_generate=announced.append)
    assert regen.generated and announced == [folder, folder]
    assert {p.name: p.read_bytes() for p in (folder / "images").iterdir()} == files
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == [folder.name]


def test_the_environment_gives_the_default_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("VPLNET_CACHE_DIR", str(tmp_path / "env"))
    got = cached_set(6, 0, seed=1, size=(64, 48))
    assert got.folder == tmp_path / "env" / _key(6, 0, 1, (64, 48)) and got.generated


@pytest.mark.parametrize("damage", ["no labels", "bad meta", "no meta"])
def test_an_incomplete_folder_is_generated_again(tmp_path, damage):
    size = (64, 48)
    folder = Path(tmp_path / _key(6, 0, 2, size))
    folder.mkdir()
    (folder / "labels.csv").write_text("file,gesture,object,stability,group\n")
    (folder / "meta.json").write_text("{}")
    if damage == "no labels":
        (folder / "labels.csv").unlink()
    elif damage == "bad meta":
        (folder / "meta.json").write_text("{not json")
    else:
        (folder / "meta.json").unlink()
    got = cached_set(6, 0, seed=2, size=size, cache_dir=tmp_path)
    assert got.generated and len(load_image_set(folder)) == 6


def test_a_complete_folder_is_taken_as_it_is(tmp_path):
    folder = Path(tmp_path / _key(6, 0, 2, (64, 48)))
    folder.mkdir()
    (folder / "labels.csv").write_text("file,gesture,object,stability,group\n")
    (folder / "meta.json").write_text('{"seed": 2}')
    got = cached_set(6, 0, seed=2, size=(64, 48), cache_dir=tmp_path,
                     on_generate=lambda f: pytest.fail("generated"))
    assert not got.generated and got.meta == {"seed": 2}


@pytest.mark.parametrize("kwargs,message", [
    ({"n_gestures": 3}, r"n_gestures=3 should be 0 or an integer >= 6"),
    ({"n_grasps": -1}, r"n_grasps=-1 should be 0 or an integer >= 5"),
    ({"size": (10, 10)}, r"size=\(10, 10\) should be \(width, height\)"),
])
def test_bad_parameters_are_refused_before_anything_is_written(tmp_path, kwargs, message):
    params = {"n_gestures": 6, "n_grasps": 0, "size": (64, 48), **kwargs}
    with pytest.raises(ValueError, match=message):
        cached_set(params.pop("n_gestures"), params.pop("n_grasps"), **params,
                   cache_dir=tmp_path / "cache")
    assert not (tmp_path / "cache").exists()


def test_a_cache_under_a_file_is_an_os_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OSError):
        cached_set(6, 0, size=(64, 48), cache_dir=blocker / "cache")
    assert blocker.read_text() == "not a folder"


def test_the_library_names_the_parameter_not_the_flag(tmp_path):
    out = tmp_path / "set"
    out.mkdir()
    (out / "other").write_text("x")
    with pytest.raises(ValueError, match=r"folder is not empty; choose another or pass "
                                         r"overwrite=True$"):
        generate_set(out, 6, 0, size=(64, 48))
