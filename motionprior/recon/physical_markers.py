"""Physical marker sets (conf/markerset/<name>.yaml with ``physical: true``): skin markers.

A physical set names the labels a capture system records (``LFHD``, ``LASI``, ...), each
rigidly attached to a canonical joint at an offset in that joint's frame (an initial guess:
`motionprior.recon.calibration` refines it per subject), and groups of labels on one joint that
form a rigid cluster. From a cluster with at least three markers seen in a frame, the joint's
position and orientation follow by a least-squares rigid fit (Kabsch) of the markers' offsets
to their positions; the ``virtual`` section says which cluster gives each marker of a virtual
set (sparse6), so a physical recording becomes the virtual recording the solver reads.

    ps = load_physical_markerset("cmu41")
    rec, notes = ps.match(read_marker_file("take.c3d"))   # its labels, in the set's order
    virt = ps.virtual_recording(rec, "sparse6")           # (T, 6, 3) positions, (T, 6, 3, 3)

Unknown labels in a recording are dropped with one note; a label of the set absent from the
recording is an error (one line). full18 is not derivable this way: the 41/39 markers give a
rigid cluster (>= 3 markers on one segment) only for the head, thorax, pelvis, hands and feet.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import yaml

from motionprior.data import canonical
from motionprior.data.io.recording import Recording
from motionprior.data.paths import config_dir
from motionprior.recon.markers import Marker, Markerset, load_markerset


@dataclass(frozen=True)
class PhysicalMarker:
    label: str
    joint: str  # canonical joint it is rigidly attached to
    offset: tuple[float, float, float]  # metres, in the joint's frame


@dataclass(frozen=True)
class Cluster:
    name: str
    joint: str
    labels: tuple[str, ...]


@dataclass(frozen=True)
class PhysicalMarkerset:
    name: str
    markers: tuple[PhysicalMarker, ...]
    clusters: tuple[Cluster, ...] = ()
    virtual: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def labels(self) -> list[str]:
        return [m.label for m in self.markers]

    @property
    def offsets(self) -> np.ndarray:
        """(M, 3) the configured offsets (metres, joint frames)."""
        return np.array([m.offset for m in self.markers], dtype=np.float64)

    def __len__(self) -> int:
        return len(self.markers)

    def as_markerset(self, offsets: np.ndarray | None = None) -> Markerset:
        """The labels as a solver Markerset (positions), with (M, 3) `offsets` (default: the
        configured ones)."""
        off = self.offsets if offsets is None else np.asarray(offsets, dtype=np.float64)
        return Markerset(
            self.name,
            tuple(
                Marker(m.label, m.joint, m.joint, tuple(float(v) for v in off[i]))
                for i, m in enumerate(self.markers)
            ),
        )

    def match(self, rec: Recording, where: str = "recording") -> tuple[Recording, list[str]]:
        """`rec` reduced to this set's labels in its order, and the notes to print (unknown
        labels ignored). Raises ValueError (one line naming `where`) when a label is absent."""
        absent = [n for n in self.labels if n not in rec.names]
        if absent:
            raise ValueError(
                f"{where}: lacks marker(s) {absent} of markerset {self.name} "
                f"(it has {len(rec.names)} labels; choose the set with markerset=...)"
            )
        extra = [n for n in rec.names if n not in self.labels]
        notes = []
        if extra:
            shown = ", ".join(extra[:8]) + (", ..." if len(extra) > 8 else "")
            notes.append(f"{where}: ignoring {len(extra)} label(s) not in {self.name}: {shown}")
        return rec.select(self.labels), notes

    def cluster_poses(
        self, positions: np.ndarray, offsets: np.ndarray | None = None, min_markers: int = 3
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each cluster's joint pose per frame from (T, M, 3) positions (this set's order, NaN
        missing): positions (T, C, 3) and rotations (T, C, 3, 3), NaN where fewer than
        `min_markers` of the cluster are seen. offsets: (M, 3) (default: configured)."""
        off = self.offsets if offsets is None else np.asarray(offsets, dtype=np.float64)
        idx = {n: i for i, n in enumerate(self.labels)}
        T = positions.shape[0]
        C = len(self.clusters)
        pos = np.full((T, C, 3), np.nan)
        rot = np.full((T, C, 3, 3), np.nan)
        for c, cl in enumerate(self.clusters):
            cols = [idx[n] for n in cl.labels]
            p, R = rigid_fit(off[cols], positions[:, cols], min_markers)
            pos[:, c], rot[:, c] = p, R
        return pos, rot

    def virtual_recording(
        self, rec: Recording, virtual: str = "sparse6", offsets: np.ndarray | None = None
    ) -> Recording:
        """The virtual set's markers (position and orientation, NaN where a cluster has fewer
        than three markers) derived from a recording of this set's labels (see `match`)."""
        if virtual not in self.virtual:
            raise ValueError(
                f"markerset {self.name} derives no virtual set {virtual!r} "
                f"(it has {sorted(self.virtual)})"
            )
        vms = load_markerset(virtual)
        mapping = self.virtual[virtual]
        names = [c.name for c in self.clusters]
        cpos, crot = self.cluster_poses(rec.positions, offsets)
        pos = np.full((rec.num_frames, len(vms), 3), np.nan)
        rot = np.full((rec.num_frames, len(vms), 3, 3), np.nan)
        for k, m in enumerate(vms.markers):
            c = names.index(mapping[m.name])
            R = crot[:, c]
            pos[:, k] = cpos[:, c] + R @ np.asarray(m.offset)
            rot[:, k] = R
        return Recording(pos, rot, vms.names, rec.fps)


def rigid_fit(
    local: np.ndarray, observed: np.ndarray, min_markers: int = 3
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transforms observed ~ R local + t, per frame (Kabsch).

    local: (N, 3) points in the body frame; observed: (T, N, 3) world points, NaN missing.
    Returns t (T, 3) and R (T, 3, 3), NaN for frames with fewer than `min_markers` points
    seen (or seen points all but collinear)."""
    T, N = observed.shape[:2]
    seen = np.isfinite(observed).all(-1)  # (T, N)
    w = seen.astype(np.float64)
    n = w.sum(1)  # (T,)
    ok = n >= min_markers
    obs = np.where(seen[..., None], observed, 0.0)
    nz = np.maximum(n, 1)[:, None]
    mu_o = (w[..., None] * obs).sum(1) / nz  # (T, 3)
    mu_l = (w[..., None] * local[None]).sum(1) / nz
    a = (local[None] - mu_l[:, None]) * w[..., None]  # (T, N, 3)
    b = (obs - mu_o[:, None]) * w[..., None]
    H = a.transpose(0, 2, 1) @ b  # (T, 3, 3)
    U, S, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.transpose(0, 2, 1) @ U.transpose(0, 2, 1)))
    D = np.zeros((T, 3, 3))
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = np.where(d == 0, 1.0, d)
    R = Vt.transpose(0, 2, 1) @ D @ U.transpose(0, 2, 1)
    ok &= S[:, 1] > 1e-6 * np.maximum(S[:, 0], 1e-12)  # two independent directions at least
    t = mu_o - (R @ mu_l[..., None])[..., 0]
    t[~ok], R[~ok] = np.nan, np.nan
    return t, R


def is_physical(cfg: dict) -> bool:
    """Whether a markerset config (conf/markerset/*.yaml) describes a physical set."""
    return bool(cfg.get("physical", False))


def physical_markerset_from_dict(cfg: dict) -> PhysicalMarkerset:
    """A PhysicalMarkerset from the YAML layout (see conf/markerset/cmu41.yaml); ValueError
    (one line naming the set) on a bad entry."""
    name = cfg.get("name", "?")
    entries = cfg.get("markers") or {}
    if not isinstance(entries, dict) or not entries:
        raise ValueError(f"markerset {name}: 'markers' must map labels to {{joint, offset}}")
    markers = []
    for label, spec in entries.items():
        joint = (spec or {}).get("joint")
        if joint not in canonical.INDEX:
            raise ValueError(f"markerset {name}: marker {label}: unknown canonical joint {joint!r}")
        off = tuple(float(v) for v in spec.get("offset", (0.0, 0.0, 0.0)))
        if len(off) != 3:
            raise ValueError(f"markerset {name}: marker {label}: offset must have 3 numbers")
        markers.append(PhysicalMarker(str(label), joint, off))
    by_label = {m.label: m for m in markers}
    clusters = []
    for cname, labels in (cfg.get("clusters") or {}).items():
        labels = [str(n) for n in labels]
        unknown = [n for n in labels if n not in by_label]
        if unknown:
            raise ValueError(f"markerset {name}: cluster {cname}: unknown labels {unknown}")
        joints = {by_label[n].joint for n in labels}
        if len(joints) != 1:
            raise ValueError(
                f"markerset {name}: cluster {cname}: labels on several joints {sorted(joints)} "
                "(a rigid cluster is on one joint)"
            )
        if len(labels) < 3:
            raise ValueError(f"markerset {name}: cluster {cname}: needs at least 3 labels")
        clusters.append(Cluster(str(cname), joints.pop(), tuple(labels)))
    cnames = {c.name: c for c in clusters}
    virtual = {}
    for vname, mapping in (cfg.get("virtual") or {}).items():
        vms = load_markerset(vname)
        mapping = {str(k): str(v) for k, v in (mapping or {}).items()}
        for m in vms.markers:
            c = mapping.get(m.name)
            if c not in cnames:
                raise ValueError(
                    f"markerset {name}: virtual {vname}: marker {m.name} needs a cluster "
                    f"(got {c!r}; clusters {sorted(cnames)})"
                )
            if cnames[c].joint != m.joint:
                raise ValueError(
                    f"markerset {name}: virtual {vname}: marker {m.name} is on {m.joint}, "
                    f"cluster {c} on {cnames[c].joint}"
                )
        virtual[str(vname)] = mapping
    return PhysicalMarkerset(str(name), tuple(markers), tuple(clusters), virtual)


def load_physical_markerset(name: str) -> PhysicalMarkerset:
    """conf/markerset/<name>.yaml as a PhysicalMarkerset (KeyError if there is none)."""
    path = config_dir() / "markerset" / f"{name}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise KeyError(f"unknown markerset {name!r}; known: {known}")
    cfg = yaml.safe_load(path.read_text())
    if not is_physical(cfg):
        raise ValueError(f"markerset {name} is a virtual set (no 'physical: true')")
    return physical_markerset_from_dict(cfg)
