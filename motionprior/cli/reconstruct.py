"""`motionprior-reconstruct`: full-body motion from a few markers, MAP under a motion prior.

    motionprior-reconstruct input=clip.bvh prior=fa data=walking
    motionprior-reconstruct input=clip.amc dropout=0.2 burst_frames=12 noise_cm=0.5 video=true
    motionprior-reconstruct markers=take.c3d prior_file=prior.pt skeleton=subject.bvh
    motionprior-reconstruct markers=take.npz reference=take.bvh markerset=full18

Input: a motion file (`input=`: retargeted to the canonical body, its markers synthesised with
the markerset, optionally corrupted, and the result scored against it), or a marker recording
(`markers=`, see `motionprior.data.io.recording`; its marker names must be the markerset's), scored
when `reference=` gives the take as a motion file. The subject's bone lengths come from
`skeleton=`, else the input's or reference's body, else a template body scaled to the markers.

Prior: a saved one (`prior_file=`: motionprior-fit's self-describing prior.pt), or fitted
on a catalog selection (`prior=... data=...`, `train.*`) and cached under
`paths.cache`. A catalog clip given as input or reference is held out of the training clips.

Output, in `out`: `reconstruction.bvh` (canonical body), `reconstruction_native.bvh` (the input
motion's own rig), `metrics.json` (with a reference) and `reconstruction.gif` (`video=true`).
Bad inputs end with one line on stderr and a non-zero exit status, the options checked before
anything is read (motionprior.cli.validate), and a failed run leaves no directory behind.
`motionprior.reconstruct.reconstruct(cfg)` does the work (read_input, get_prior, solve,
write_outputs); the one-call Python API `motionprior.reconstruct(markers, prior=...)` runs the
same steps and returns the Motion. The overrides are checked first (motionprior.cli.overrides:
an unknown option is one line with a did-you-mean, exit 2).
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from motionprior.cli.overrides import run_checked
from motionprior.cli.validate import check_reconstruct_config, checked, guard, hydra_run_dir
from motionprior.data.paths import config_dir

PROG = "motionprior-reconstruct"


@hydra.main(config_path=str(config_dir()), config_name="reconstruct", version_base="1.3")
def _app(cfg: DictConfig) -> None:
    with guard(PROG, hydra_run_dir(), runs_root=cfg.paths.runs, results=("reconstruction.bvh",)):
        checked(check_reconstruct_config, cfg)  # a bad option ends before torch is imported
        # imported here, not at the top, so that --help and a bad option answer at once
        from motionprior.reconstruct import reconstruct

        reconstruct(cfg)


def main() -> None:
    """The console script: the overrides checked (one line, exit 2), then Hydra's app."""
    run_checked(PROG, "reconstruct", _app)


if __name__ == "__main__":
    main()
