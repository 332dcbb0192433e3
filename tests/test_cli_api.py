"""The one-call API (motionprior.reconstruct / fit_prior / Prior): the same result as the
command from every kind of input, a self-describing prior file, a cheap `import motionprior`."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

import motionprior
from motionprior.data.io import load_motion
from motionprior.data.io.recording import Recording, write_recording
from motionprior.data.paths import config_dir
from motionprior.errors import InputError
from motionprior.priors import Prior, load_prior
from motionprior.recon.markers import load_markerset, synthesize_markers


@pytest.fixture(scope="module")
def saved(walks, tmp_path_factory):
    """A prior file of the conftest walk prior (K=8, d=4, 60 Hz) and a held-out walk's sparse6
    recording (positions and orientations, a gap), as CSV."""
    feat, prior, test = walks
    tmp = tmp_path_factory.mktemp("api")
    bundle = Prior(prior, feat, window=1, fps=60.0, clips=["a", "b"], config={"data": {}})
    bundle.save(tmp / "prior.pt")
    pos, rot = synthesize_markers(test, load_markerset("sparse6"))
    pos[10:20, 1] = np.nan
    rec = Recording(pos, rot, load_markerset("sparse6").names, test.fps)
    write_recording(rec, tmp / "take.csv")
    return tmp, rec


def test_prior_file_describes_itself(saved, walks):
    tmp, _ = saved
    feat, prior, _ = walks
    p = Prior.load(tmp / "prior.pt")
    assert (p.name, p.window, p.fps, p.clips) == ("fa", 1, 60.0, ["a", "b"])
    assert p.featurizer.state_dict() == feat.state_dict()
    X = prior.means[:3] + 0.01
    assert np.array_equal(p.model.log_prob(X).detach().numpy(), prior.log_prob(X).detach().numpy())
    assert load_prior(tmp / "prior.pt").name == "fa"  # the mixture alone, as before


def test_older_prior_files_read_their_featurizer_json(walks, tmp_path):
    import json

    feat, prior, _ = walks
    prior.save(tmp_path / "prior.pt")  # no meta inside
    with pytest.raises(ValueError, match="featurizer.json"):
        Prior.load(tmp_path / "prior.pt")
    meta = {"featurizer": feat.state_dict(), "window": 1, "data": {"fps": 60}}
    (tmp_path / "featurizer.json").write_text(json.dumps(meta))
    assert Prior.load(tmp_path / "prior.pt").fps == 60.0


def test_reconstruct_gives_the_commands_result_from_every_input(saved, data_dir, tmp_path):
    tmp, rec = saved
    prior = str(tmp / "prior.pt")
    from_file = motionprior.reconstruct(tmp / "take.csv", prior=prior)
    T = rec.positions.shape[0]
    assert from_file.local_rotations.shape == (T, 22, 3, 3)
    assert from_file.root_positions.shape == (T, 3) and from_file.fps == rec.fps
    from_rec = motionprior.reconstruct(rec, prior=Prior.load(prior))
    from_arrays = motionprior.reconstruct((rec.positions, rec.rotations), prior=prior, fps=rec.fps)
    # in memory: the same samples, the same motion; the CSV holds them as decimal text
    assert np.array_equal(from_rec.local_rotations, from_arrays.local_rotations)
    assert np.abs(from_rec.local_rotations - from_file.local_rotations).max() < 1e-5
    # the command's pipeline, on the same file, writes the same motion (to BVH precision)
    from motionprior.reconstruct import reconstruct as command

    args = [f"markers={tmp / 'take.csv'}", f"prior_file={prior}", f"out={tmp_path / 'out'}"]
    with initialize_config_dir(str(config_dir()), version_base="1.3"):
        cfg = compose("reconstruct", overrides=[*args, "progress=false", f"data.root={data_dir}"])
    command(cfg)
    written = load_motion(tmp_path / "out" / "reconstruction.bvh")
    assert np.abs(written.local_rotations - from_file.local_rotations).max() < 1e-4
    # a motion file (a catalog clip): its markers synthesised, resampled to the prior's 60 Hz
    clip = data_dir / "TMoCo__InverseKinematics/bvh/02_01.bvh"
    from_motion = motionprior.reconstruct(clip, prior=prior, overrides=["max_seconds=0.5"])
    assert from_motion.num_frames == 30 and from_motion.fps == 60.0


def test_reconstruct_says_what_is_wrong(saved):
    tmp, rec = saved
    prior = str(tmp / "prior.pt")
    with pytest.raises(InputError, match=r"shape \(T, 6, 3\)"):
        motionprior.reconstruct(np.zeros((5, 4, 3)), prior=prior, fps=30)
    with pytest.raises(InputError, match="fps="):
        motionprior.reconstruct(rec.positions, prior=prior)
    with pytest.raises(motionprior.ConfigError, match="did you mean sparse6"):
        motionprior.reconstruct(rec, prior=prior, markerset="sparse7")


def test_import_is_cheap():
    code = "import sys, motionprior; print('torch' in sys.modules, motionprior.__version__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split()[0] == "False"
