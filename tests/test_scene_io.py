"""TOML + NPZ round trip, bit for bit, and scene-file forms."""
import numpy as np

from scenes import io
from scenes.generators import generate
from tests.conftest import run_cli


def test_round_trip_bit_exact(tmp_path):
    s = generate("tire-spray", 2000, seed=7)
    toml, npz = io.save(s, tmp_path / "t.toml")
    s2 = io.load(toml)
    assert s2.droplets.centers.tobytes() == s.droplets.centers.tobytes()
    assert s2.droplets.radii.tobytes() == s.droplets.radii.tobytes()
    for part in ("camera", "sun", "environment", "material", "occluders", "name", "source"):
        assert getattr(s2, part) == getattr(s, part), part
    assert s2.content_hash() == s.content_hash()
    # and saving the loaded scene again gives identical files
    io.save(s2, tmp_path / "u.toml")
    assert (tmp_path / "u.toml").read_text() == toml.read_text().replace("t.npz", "u.npz")


def test_generator_spec_in_toml(tmp_path):
    f = tmp_path / "g.toml"
    f.write_text('name = "mine"\n[material]\nior = 1.5\n'
                 '[droplets]\ngenerator = "cloud"\ncount = 500\nseed = 3\n')
    s = io.load(f)
    ref = generate("cloud", 500, 3)
    assert s.name == "mine" and s.material.ior == 1.5 and s.count == 500
    assert s.droplets.centers.tobytes() == ref.droplets.centers.tobytes()


def test_preset_args_everywhere(tmp_path):
    s = io.scene_from_arg("rain", particles=300, seed=2, resolution=(320, 180))
    assert s.count == 300 and s.camera.resolution == (320, 180)
    hc = io.scene_from_arg("hard-cases:ior-high")
    assert hc.material.ior == 2.5


def test_cli_scene_new(tmp_path):
    out = tmp_path / "sub" / "s.toml"
    p = run_cli("scene", "new", "cloud", "--particles", 1000, "--seed", 4, "--resolution",
                "320x200", "--out", out)
    assert p.returncode == 0, p.stderr
    s = io.load(out)
    ref = generate("cloud", 1000, 4, (320, 200))
    assert np.array_equal(s.droplets.centers, ref.droplets.centers)
    assert s.camera.resolution == (320, 200)
    assert (tmp_path / "sub" / "s.npz").exists()
