"""One source of truth for the solver's defaults: ReconConfig() and conf/recon/*.yaml."""

from dataclasses import asdict, fields

import yaml

from motionprior.data.paths import config_dir
from motionprior.recon.config import ReconConfig


def _group(name: str) -> dict:
    return yaml.safe_load((config_dir() / "recon" / f"{name}.yaml").read_text())


def test_gn_yaml_is_the_dataclass_defaults():
    # the commands' default group (conf/recon/gn.yaml) and the API's ReconConfig() solve alike
    assert _group("gn") == asdict(ReconConfig())


def test_every_recon_group_sets_exactly_the_dataclass_fields():
    names = {f.name for f in fields(ReconConfig)}
    for path in sorted((config_dir() / "recon").glob("*.yaml")):
        group = _group(path.stem)
        assert set(group) == names, path.name
        ReconConfig(**group)  # and every value has the field's type
        # the energy is the same in every group (only the solver and its budget differ)
        for key in ("sigma_p", "sigma_r", "window", "prior_weight", "use_orientation"):
            assert group[key] == getattr(ReconConfig(), key), (path.name, key)
