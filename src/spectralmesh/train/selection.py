"""Which training state becomes the model: the best on validation, the start included (issue 27).

Training writes a checkpoint of the *last* state after every epoch (to resume), but the model
directory's ``weights.safetensors`` holds the **selected** state: the epoch with the best
validation objective so far, where epoch 0 (the untrained start; for a model with the linear
path, the closed-form PCA model of :mod:`spectralmesh.nn.linear_path`) is a candidate like any
other. So no shipped model is worse on validation than its own start.

The objective (a documented choice, not the paper's: the paper keeps its last epoch). For band
``b`` let ``V_b(e)`` be the validation L1 of eq. 7 (the reconstruction term of eq. 7-8, in the
band's physical units, codes = posterior means) after epoch ``e``, and ``V_b(s)`` its value at the
start ``s`` (epoch 0, or the first epoch a resumed old run knows). An epoch is **eligible** when
no band is worse than at the start, ``V_b(e) <= V_b(s)`` for every ``b``; among eligible epochs
the one with the smallest

    J(e) = (1 / n_bands) sum_b V_b(e) / V_b(s)

is selected (the earlier one on a tie, so the start wins when nothing improves). The ratios make
the bands count alike: the high band's L1 is ~30x smaller than the low band's in physical units,
so a plain sum would select on the low band alone. The KL term of eq. 8 is left out: with
phi = 1e-6 it is of the order of the high band's L1 and measures the code's distribution, not the
reconstruction. Without a validation split the last epoch is kept (criterion ``last``).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

from ..errors import SpectralMeshError

BEST = "best validation L1, no band worse than the start"
LAST = "last epoch (no validation split)"


@dataclass
class Selection:
    """The selection so far: criterion, the start's per-band validation L1, the selected epoch."""

    criterion: str
    epoch: int
    start_epoch: int = 0
    start: dict[str, float] = field(default_factory=dict)  # band -> V_b(s)
    val: dict[str, float] = field(default_factory=dict)  # band -> V_b of the selected epoch
    objective: float = 1.0  # J of the selected epoch (1 at the start)

    @classmethod
    def begin(cls, epoch: int, val_l1: dict[str, float] | None) -> "Selection":
        """The start ``epoch`` with its validation L1 per band (None or empty: no validation split)."""
        if not val_l1:
            return cls(criterion=LAST, epoch=int(epoch), start_epoch=int(epoch))
        start = {b: float(v) for b, v in val_l1.items()}
        return cls(criterion=BEST, epoch=int(epoch), start_epoch=int(epoch), start=start, val=dict(start))

    def objective_of(self, val_l1: dict[str, float]) -> float | None:
        """J(e) of an epoch's per-band validation L1, or None when some band is worse than at the start."""
        ratios = []
        for b, ref in self.start.items():
            if b not in val_l1:
                raise SpectralMeshError(f"model selection: no validation L1 for band {b!r}")
            v = float(val_l1[b])
            if not v <= ref:  # also refuses NaN
                return None
            ratios.append(v / ref if ref > 0 else 1.0)
        return sum(ratios) / len(ratios)

    def consider(self, epoch: int, val_l1: dict[str, float] | None) -> bool:
        """Take ``epoch`` if it beats the selection so far; returns whether it was taken."""
        if self.criterion == LAST:
            self.epoch = int(epoch)
            return True
        j = self.objective_of(val_l1 or {})
        if j is None or not j < self.objective:
            return False
        self.epoch, self.objective = int(epoch), float(j)
        self.val = {b: float(val_l1[b]) for b in self.start}
        return True

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict, where: str) -> "Selection":
        """A selection stored by :meth:`to_dict` (``where``: the file, for the message)."""
        try:
            sel = cls(criterion=str(d["criterion"]), epoch=int(d["epoch"]), start_epoch=int(d.get("start_epoch", 0)),
                      start={str(k): float(v) for k, v in dict(d.get("start", {})).items()},
                      val={str(k): float(v) for k, v in dict(d.get("val", {})).items()},
                      objective=float(d.get("objective", 1.0)))
        except (KeyError, TypeError, ValueError) as e:
            raise SpectralMeshError(f"{where}: 'selection' is not a model selection ({e})") from None
        if sel.criterion not in (BEST, LAST):
            raise SpectralMeshError(f"{where}: unknown model selection criterion {sel.criterion!r}")
        return sel


#: the prefix of a losses row's per-band validation L1 keys: ``val_l1_<band>``
VAL_L1 = "val_l1_"


def val_l1(row: dict, bands: list[str]) -> dict[str, float]:
    """The per-band validation L1 of a losses row (``val_l1_<band>``); empty without validation."""
    return {b: float(row[VAL_L1 + b]) for b in bands if VAL_L1 + b in row}
