"""Contact models, set per pair of groups with ``Model.set_contact``.

The arithmetic lives in the C++ core (``cpp/seepdem/contact``); these classes only parse,
validate and hand over parameters.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from . import _core
from ._validate import in_range, positive


@dataclass(frozen=True)
class LinearContact:
    """PFC-style linear contact (METHOD.md).

    Give the stiffness either directly (``kn``, ``ks``) or from deformability
    (``emod`` and ``kratio``): kn = A E*/L with A = pi min(R1,R2)^2, L = R1 + R2 for two
    balls and A = pi R^2, L = R for a ball on a wall; ks = kn / kratio.

    Args:
        kn (float): normal stiffness [N/m].
        ks (float): shear stiffness [N/m] (default kn / kratio when kn is given).
        emod (float): effective modulus E* [Pa].
        kratio (float): kn / ks [-] (default 1 with kn, required sense with emod).
        friction (float): Coulomb coefficient mu [-], |Fs| <= mu kn overlap.
        damping_normal (float): normal critical-damping ratio beta_n in [0, 1) [-];
            restitution e = exp(-beta pi / sqrt(1 - beta^2)).
        damping_shear (float): shear critical-damping ratio beta_s in [0, 1) [-].
        no_tension (bool): clamp the total normal force at zero (PFC dashpot mode 1);
            default False (full dashpot, as PFC mode 0 and LIGGGHTS).
    """

    kn: float | None = None
    ks: float | None = None
    emod: float | None = None
    kratio: float = 1.0
    friction: float = 0.0
    damping_normal: float = 0.0
    damping_shear: float = 0.0
    no_tension: bool = False

    def __post_init__(self):
        if (self.kn is None) == (self.emod is None):
            raise ValueError("LinearContact: give exactly one of kn (with ks) or emod (with kratio)")
        if self.kn is not None:
            positive("LinearContact.kn", self.kn)
            if self.ks is not None:
                positive("LinearContact.ks", self.ks, allow_zero=True)
        else:
            positive("LinearContact.emod", self.emod)
            if self.ks is not None:
                raise ValueError("LinearContact: ks is derived from emod and kratio; do not give both")
        positive("LinearContact.kratio", self.kratio)
        positive("LinearContact.friction", self.friction, allow_zero=True)
        in_range("LinearContact.damping_normal", self.damping_normal, 0.0, 1.0, hi_open=True)
        in_range("LinearContact.damping_shear", self.damping_shear, 0.0, 1.0, hi_open=True)

    @classmethod
    def from_restitution(cls, restitution: float, **kw) -> "LinearContact":
        """The normal damping ratio that gives the restitution coefficient e in (0, 1]."""
        e = in_range("restitution", restitution, 0.0, 1.0, lo_open=True)
        ln = math.log(e)
        return cls(damping_normal=-ln / math.sqrt(math.pi**2 + ln * ln), **kw)

    def _params(self) -> "_core.LinearParams":
        p = _core.LinearParams()
        if self.kn is not None:
            p.from_modulus = 0
            p.kn = float(self.kn)
            p.ks = float(self.ks) if self.ks is not None else float(self.kn) / float(self.kratio)
        else:
            p.from_modulus = 1
            p.emod = float(self.emod)
        p.kratio = float(self.kratio)
        p.fric = float(self.friction)
        p.beta_n = float(self.damping_normal)
        p.beta_s = float(self.damping_shear)
        p.no_tension = int(bool(self.no_tension))
        return p

    def stiffness(self, r1: float, r2: float = 0.0) -> tuple[float, float]:
        """(kn, ks) [N/m] between radii r1 and r2 [m]; r2 <= 0 stands for a wall."""
        return _core.linear_stiffness(self._params(), float(r1), float(r2))


#: keyword -> contact model class; a case file names the keyword.
#: To add a model: write its kernel in cpp/seepdem/contact/, bind its parameters in
#: cpp/bindings/bind_contact.cpp, add a class here and register it below.
MODELS = {"linear": LinearContact}
