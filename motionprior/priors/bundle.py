"""A prior that knows what it models: the mixture, its pose layout and window, and what it
was fitted on, in one self-describing file.

    prior = Prior.load("prior.pt")     # motionprior-fit's file; an old one's featurizer.json
    prior.model.log_prob(X)            # X: (N, D) windows, D = (window + 1) * featurizer.dim
    prior.featurizer, prior.window, prior.fps, prior.clips, prior.config

The file is the prior file of priors.fileformat with a `meta` entry (plain values, read with
weights_only=True); a file written before it is read with the `featurizer.json` motionprior-fit
wrote beside it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from motionprior.features import PoseFeaturizer
from motionprior.priors.base import MixturePrior
from motionprior.priors.fileformat import read_prior_file, save_prior
from motionprior.priors.io import load_prior


@dataclass
class Prior:
    """A fitted mixture with its pose layout.

    model: the MixturePrior over windows of D = (window + 1) * featurizer.dim values;
    featurizer: the pose layout (motion -> (T, featurizer.dim) pose vectors); window: m, the
    previous poses in a window; fps: the frame rate the training motions were resampled to;
    clips: the training clips' catalog keys; config: the prior and data options it was fitted
    with.
    """

    model: MixturePrior
    featurizer: PoseFeaturizer
    window: int = 1
    fps: float | None = None
    clips: list[str] = field(default_factory=list)
    config: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.model.name

    def meta(self) -> dict:
        """What save() stores beside the mixture (plain values)."""
        return {
            "featurizer": self.featurizer.state_dict(),
            "window": int(self.window),
            "data": {**(self.config.get("data") or {}), "fps": self.fps},
            "prior": self.config.get("prior"),
            "clips": list(self.clips),
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write one file that Prior.load (and load_prior, for the mixture alone) reads."""
        save_prior(self.model, path, self.meta())

    @classmethod
    def from_meta(cls, model: MixturePrior, meta: dict) -> Prior:
        fps = (meta.get("data") or {}).get("fps")
        return cls(
            model,
            PoseFeaturizer.from_state_dict(meta["featurizer"]),
            int(meta.get("window", 1)),
            float(fps) if fps else None,
            list(meta.get("clips") or []),
            {"prior": meta.get("prior"), "data": meta.get("data")},
        )

    @classmethod
    def load(cls, path: str | os.PathLike, map_location: str = "cpu") -> Prior:
        """The prior at `path`; ValueError naming the file if it says nothing of its layout
        (neither inside nor a featurizer.json beside it)."""
        meta = read_meta(path, map_location)
        return cls.from_meta(load_prior(path, map_location), meta)


def read_meta(path: str | os.PathLike, map_location: str = "cpu") -> dict:
    """The `meta` of a prior file: inside it, else its sidecar featurizer.json (older files);
    ValueError naming the file when neither holds a pose layout."""
    meta = read_prior_file(path, map_location).get("meta")
    if meta is None:
        side = Path(path).parent / "featurizer.json"
        if not side.is_file():
            raise ValueError(
                f"{os.fspath(path)}: no pose layout inside and no featurizer.json beside it "
                "(motionprior-fit writes both)"
            )
        try:
            meta = json.loads(side.read_text())
        except ValueError as e:
            raise ValueError(f"{side}: not a motionprior-fit featurizer.json ({e})") from None
    if not isinstance(meta.get("featurizer"), dict) or "moving" not in meta["featurizer"]:
        raise ValueError(f"{os.fspath(path)}: its pose layout (featurizer) is malformed")
    return meta
