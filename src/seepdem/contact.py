"""Contact models, composed from fixed slots and set per pair of groups (``Model.set_contact``).

A model has one sub-model per slot, evaluated in this order for ball-ball and ball-wall
contacts alike (cpp/seepdem/contact/evaluate.hpp):

    normal -> damping -> cohesion -> tangential -> rolling -> twisting -> bond

The arithmetic lives in the C++ core; the classes here only parse, validate and hand over
parameters.  ``SUBMODELS`` maps the keyword a case file uses (``rolling = "rrlinear"``) to
its class.

How to add a sub-model: add its coefficients to ``ContactParams`` and its arithmetic to the
slot in ``evaluate_contact`` (cpp/seepdem/contact/), bind the new fields in
cpp/bindings/bind_contact.cpp, write a dataclass here with ``keyword``, ``_apply(p)`` and
validation, register it in ``SUBMODELS`` and state its compatibility in
``ContactModel.__post_init__``.  The built-in models go through exactly this path.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from . import _core
from ._validate import in_range, positive

# ---------------------------------------------------------------------------- normal


@dataclass(frozen=True)
class Linear:
    """Linear normal spring (PFC ``linear``): Fn = kn overlap, never tensile.

    Stiffness given directly (``kn`` [N/m], ``ks`` [N/m], default ks = kn / kratio) or from
    deformability (``emod`` = E* [Pa], ``kratio`` = kn/ks [-]): kn = A E*/L with
    A = pi min(R1,R2)^2, L = R1 + R2 ball-ball and A = pi R^2, L = R ball-wall (METHOD.md).
    """

    kn: float | None = None
    ks: float | None = None
    emod: float | None = None
    kratio: float = 1.0
    keyword = "linear"

    def __post_init__(self):
        if (self.kn is None) == (self.emod is None):
            raise ValueError("Linear: give exactly one of kn (with ks) or emod (with kratio)")
        if self.kn is not None:
            positive("Linear.kn", self.kn)
            if self.ks is not None:
                positive("Linear.ks", self.ks, allow_zero=True)
        else:
            positive("Linear.emod", self.emod)
            if self.ks is not None:
                raise ValueError("Linear: ks is derived from emod and kratio; do not give both")
        positive("Linear.kratio", self.kratio)

    def _apply(self, p):
        p.normal = 0
        if self.kn is not None:
            p.from_modulus = 0
            p.kn = float(self.kn)
            p.ks = float(self.ks) if self.ks is not None else float(self.kn) / float(self.kratio)
        else:
            p.from_modulus = 1
            p.emod = float(self.emod)
        p.kratio = float(self.kratio)


@dataclass(frozen=True)
class Hertz:
    """Hertz normal force Fn = 4/3 E* sqrt(R*) overlap^(3/2), R* = R1 R2 / (R1 + R2) (a wall:
    R* = R), between a body of (young, poisson) and one of (young2, poisson2) (default: the
    same material), with the effective moduli of LIGGGHTS's Hertz-Mindlin model:
    1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2 and, for a Mindlin shear spring,
    1/G* = 2 (2 - nu1)(1 + nu1)/E1 + 2 (2 - nu2)(1 + nu2)/E2.

    Args:
        young (float): Young's modulus E [Pa].
        poisson (float): Poisson's ratio nu in [0, 0.5) [-].
        young2 (float | None): the other body's E [Pa] (default: young).
        poisson2 (float | None): the other body's nu [-] (default: poisson).
    """

    young: float
    poisson: float
    young2: float | None = None
    poisson2: float | None = None
    keyword = "hertz"

    def __post_init__(self):
        positive("Hertz.young", self.young)
        in_range("Hertz.poisson", self.poisson, 0.0, 0.5, hi_open=True)
        if self.young2 is not None:
            positive("Hertz.young2", self.young2)
        if self.poisson2 is not None:
            in_range("Hertz.poisson2", self.poisson2, 0.0, 0.5, hi_open=True)

    @property
    def effective_moduli(self) -> tuple[float, float]:
        """(E*, G*) [Pa] of the pair."""
        e1, n1 = float(self.young), float(self.poisson)
        e2 = e1 if self.young2 is None else float(self.young2)
        n2 = n1 if self.poisson2 is None else float(self.poisson2)
        estar = 1.0 / ((1 - n1 * n1) / e1 + (1 - n2 * n2) / e2)
        gstar = 1.0 / (2 * (2 - n1) * (1 + n1) / e1 + 2 * (2 - n2) * (1 + n2) / e2)
        return estar, gstar

    def _apply(self, p):
        p.normal = 1
        p.estar, p.gstar = self.effective_moduli


# ---------------------------------------------------------------------------- damping


@dataclass(frozen=True)
class Viscous:
    """Viscous dashpots given as critical-damping ratios: c = 2 beta sqrt(m_c k),
    m_c = m1 m2/(m1+m2) (ball-wall: m1).  For a linear spring the restitution is
    e = exp(-beta pi / sqrt(1 - beta^2)).  The shear dashpot is inactive while sliding.

    Args:
        normal (float): beta_n in [0, 1) [-].
        shear (float): beta_s in [0, 1) [-].
    """

    normal: float = 0.0
    shear: float = 0.0
    keyword = "viscous"

    def __post_init__(self):
        in_range("Viscous.normal", self.normal, 0.0, 1.0, hi_open=True)
        in_range("Viscous.shear", self.shear, 0.0, 1.0, hi_open=True)

    @classmethod
    def from_restitution(cls, restitution: float, shear: float = 0.0) -> "Viscous":
        return cls(normal=damping_ratio(restitution), shear=shear)

    def _apply(self, p):
        p.damping = 1
        p.beta_n = float(self.normal)
        p.beta_s = float(self.shear)


@dataclass(frozen=True)
class Tsuji:
    """Hertz-consistent damping from a restitution coefficient (Tsuji et al. 1992, in the
    LIGGGHTS form): gamma = -2 sqrt(5/6) beta sqrt(S m*), beta = ln e / sqrt(ln^2 e + pi^2),
    S = dFn/d(overlap) (normal) and the Mindlin shear stiffness (tangential).

    Args:
        restitution (float): e in (0, 1] [-].
    """

    restitution: float
    keyword = "tsuji"

    def __post_init__(self):
        in_range("Tsuji.restitution", self.restitution, 0.0, 1.0, lo_open=True)

    def _apply(self, p):
        p.damping = 2
        p.restitution = float(self.restitution)


# ---------------------------------------------------------------------------- tangential


@dataclass(frozen=True)
class LinearSpring:
    """Incremental linear shear spring Fs <- rot(Fs) - ks vt dt (ks from the linear normal
    slot), Coulomb slip |Fs| <= mu Fn_elastic.

    Args:
        friction (float): mu >= 0 [-].
    """

    friction: float = 0.0
    keyword = "linear"

    def __post_init__(self):
        positive("LinearSpring.friction", self.friction, allow_zero=True)

    def _apply(self, p):
        p.tangential = 0
        p.fric = float(self.friction)


@dataclass(frozen=True)
class Mindlin:
    """Mindlin shear spring whose stiffness grows with the contact radius a = sqrt(R* overlap):
    kt = 8 G* a, G* from the Hertz slot (one material: G / (2 (2 - nu)), G = E / (2 (1 + nu)))
    (LIGGGHTS ``tangential history``
    with Hertz), Coulomb slip |Fs| <= mu Fn_elastic.

    Args:
        friction (float): mu >= 0 [-].
    """

    friction: float = 0.0
    keyword = "mindlin"

    def __post_init__(self):
        positive("Mindlin.friction", self.friction, allow_zero=True)

    def _apply(self, p):
        p.tangential = 1
        p.fric = float(self.friction)


# ---------------------------------------------------------------------------- rolling


@dataclass(frozen=True)
class RRLinear:
    """PFC rolling resistance (Iwashita & Oda 1998; Ai et al. 2011): Mr <- rot(Mr) - kr dtheta_b,
    kr = ks R_bar^2, |Mr| <= mu_r R_bar Fn, R_bar = R1 R2/(R1 + R2) (ball-wall: R).

    Args:
        friction (float): rolling friction coefficient mu_r >= 0 [-].
    """

    friction: float
    keyword = "rrlinear"

    def __post_init__(self):
        positive("RRLinear.friction", self.friction, allow_zero=True)

    def _apply(self, p):
        p.rolling = 1
        p.rfric = float(self.friction)


@dataclass(frozen=True)
class EPSD:
    """Elastic-plastic spring-dashpot rolling resistance (LIGGGHTS ``epsd``, Ai et al. 2011):
    kr = 2.25 kn mu_r^2 R*^2, |Mr| <= mu_r R* Fn, viscous part -C_r dtheta_b/dt with
    C_r = damping * 2 sqrt(I_r kr), I_r the effective rolling inertia, off while at the limit.

    Args:
        friction (float): mu_r >= 0 [-].
        damping (float): rolling viscous damping ratio >= 0 [-].
    """

    friction: float
    damping: float = 0.0
    keyword = "epsd"

    def __post_init__(self):
        positive("EPSD.friction", self.friction, allow_zero=True)
        positive("EPSD.damping", self.damping, allow_zero=True)

    def _apply(self, p):
        p.rolling = 2
        p.rfric = float(self.friction)
        p.rdamp = float(self.damping)


# ---------------------------------------------------------------------------- twisting


@dataclass(frozen=True)
class TwistSpring:
    """Coulomb-limited twisting spring (Marshall 2009): kt = 1/2 ks a^2, |Mt| <= 2/3 a mu_t Fn,
    a = sqrt(R* overlap).

    Args:
        friction (float): twisting friction mu_t >= 0 [-].
    """

    friction: float
    keyword = "spring"

    def __post_init__(self):
        positive("TwistSpring.friction", self.friction, allow_zero=True)

    def _apply(self, p):
        p.twisting = 1
        p.tfric = float(self.friction)


# ---------------------------------------------------------------------------- cohesion


@dataclass(frozen=True)
class SJKR:
    """Simplified JKR cohesion (LIGGGHTS ``cohesion sjkr``): an attractive normal force
    k_c A while touching, A the area of the contact circle
    (ball-ball: pi/4 ((d-R1-R2)(d+R1-R2)(d-R1+R2)(d+R1+R2))/d^2; ball-wall: pi (2 R overlap - overlap^2)).

    Args:
        energy_density (float): cohesion energy density k_c >= 0 [J/m^3].
    """

    energy_density: float
    keyword = "sjkr"

    def __post_init__(self):
        positive("SJKR.energy_density", self.energy_density, allow_zero=True)

    def _apply(self, p):
        p.cohesion = 1
        p.ced = float(self.energy_density)


# ---------------------------------------------------------------------------- bonds


@dataclass(frozen=True)
class ContactBond:
    """PFC ``linearcbond``: while bonded, the linear spring also carries tension and the shear
    spring does not slip; the bond breaks irreversibly when the tensile force exceeds
    ``tensile_strength`` or the shear force exceeds ``shear_strength``, after which the contact
    behaves as ``linear`` (a pair apart when its bond breaks has no contact from that step on;
    ``no_tension`` holds for a touching one).  Bonds are made with ``Model.bond``.

    Args:
        tensile_strength (float): [N], >= 0.
        shear_strength (float): [N], >= 0.
    """

    tensile_strength: float
    shear_strength: float
    keyword = "cbond"

    def __post_init__(self):
        positive("ContactBond.tensile_strength", self.tensile_strength, allow_zero=True)
        positive("ContactBond.shear_strength", self.shear_strength, allow_zero=True)

    def _apply(self, p):
        p.bond = 1
        p.cb_tension = float(self.tensile_strength)
        p.cb_shear = float(self.shear_strength)


@dataclass(frozen=True)
class ParallelBond:
    """PFC ``linearpbond`` parallel bond, acting beside the contact: a cemented disc of radius
    R_b = lambda min(R1, R2) (ball-wall: lambda R), area A = pi R_b^2, I = pi R_b^4/4, J = 2 I.
    Increments: Fn += kn A dn (tension +), Fs -= ks A dus, Mt -= ks J dtheta_t, Mb -= kn I dtheta_b.
    Stresses sigma = Fn/A + beta |Mb| R_b/I, tau = |Fs|/A + beta |Mt| R_b/J; breaks in tension
    when sigma > tensile_strength, else in shear when tau > cohesion - (Fn/A) tan(friction_angle).

    Args:
        kn (float): normal stiffness per area [N/m^3] (Pa/m).
        ks (float): shear stiffness per area [N/m^3].
        tensile_strength (float): sigma_c [Pa].
        cohesion (float): c [Pa].
        friction_angle (float): phi [degrees], in [0, 90).
        radius_multiplier (float): lambda > 0 [-].
        moment_factor (float): beta in [0, 1] [-].
    """

    kn: float
    ks: float
    tensile_strength: float
    cohesion: float
    friction_angle: float = 0.0
    radius_multiplier: float = 1.0
    moment_factor: float = 1.0
    keyword = "pbond"

    def __post_init__(self):
        positive("ParallelBond.kn", self.kn)
        positive("ParallelBond.ks", self.ks)
        positive("ParallelBond.tensile_strength", self.tensile_strength, allow_zero=True)
        positive("ParallelBond.cohesion", self.cohesion, allow_zero=True)
        in_range("ParallelBond.friction_angle", self.friction_angle, 0.0, 90.0, hi_open=True)
        positive("ParallelBond.radius_multiplier", self.radius_multiplier)
        in_range("ParallelBond.moment_factor", self.moment_factor, 0.0, 1.0)

    def _apply(self, p):
        p.bond = 2
        p.pb_kn = float(self.kn)
        p.pb_ks = float(self.ks)
        p.pb_ten = float(self.tensile_strength)
        p.pb_coh = float(self.cohesion)
        p.pb_tanfa = math.tan(math.radians(float(self.friction_angle)))
        p.pb_radmult = float(self.radius_multiplier)
        p.pb_mcf = float(self.moment_factor)


#: slot -> keyword -> sub-model class (what a case file names)
SUBMODELS: dict[str, dict[str, type]] = {
    "normal": {"linear": Linear, "hertz": Hertz},
    "damping": {"viscous": Viscous, "tsuji": Tsuji},
    "tangential": {"linear": LinearSpring, "mindlin": Mindlin},
    "rolling": {"rrlinear": RRLinear, "epsd": EPSD},
    "twisting": {"spring": TwistSpring},
    "cohesion": {"sjkr": SJKR},
    "bond": {"cbond": ContactBond, "pbond": ParallelBond},
}


@dataclass(frozen=True)
class ContactModel:
    """A contact model: one sub-model per slot (None: the slot is off).

    Compatibility is checked here, once: e.g. a Mindlin shear spring needs the Hertz normal
    model's elastic constants, bonds need the linear normal model (as PFC's linearcbond and
    linearpbond).
    """

    normal: Linear | Hertz
    damping: Viscous | Tsuji | None = None
    tangential: LinearSpring | Mindlin | None = None
    rolling: RRLinear | EPSD | None = None
    twisting: TwistSpring | None = None
    cohesion: SJKR | None = None
    bond: ContactBond | ParallelBond | None = None
    no_tension: bool = False

    def __post_init__(self):
        for f in fields(self):
            if f.name == "no_tension":
                continue
            value = getattr(self, f.name)
            allowed = SUBMODELS[f.name]
            if value is None and f.name != "normal":
                continue
            if type(value) not in allowed.values():
                names = ", ".join(f"{k} ({c.__name__})" for k, c in allowed.items())
                raise TypeError(f"ContactModel.{f.name}: got {type(value).__name__}; allowed: {names}")
        n = self.normal
        t = self.tangential if self.tangential is not None else LinearSpring(0.0)
        if isinstance(t, Mindlin) and not isinstance(n, Hertz):
            raise ValueError("Cannot use tangential model 'mindlin' with normal model 'linear': Mindlin needs "
                             "the Hertz model's young and poisson")
        if isinstance(t, LinearSpring) and isinstance(n, Hertz):
            raise ValueError("Cannot use tangential model 'linear' with normal model 'hertz': it has no ks; "
                             "use tangential 'mindlin'")
        if isinstance(self.damping, Tsuji) and not isinstance(n, Hertz):
            raise ValueError("Cannot use damping model 'tsuji' with normal model 'linear': it is Hertz-consistent; "
                             "use damping 'viscous' (a restitution gives its ratio: Viscous.from_restitution)")
        if self.bond is not None and not isinstance(n, Linear):
            raise ValueError(f"Cannot use bond model '{self.bond.keyword}' with normal model 'hertz': bonds follow "
                             "PFC's linearcbond / linearpbond and need normal model 'linear'")
        if isinstance(self.bond, ContactBond) and self.cohesion is not None:
            raise ValueError("Cannot use bond model 'cbond' with a cohesion model: both pull the contact together")
        if isinstance(self.rolling, RRLinear) and isinstance(n, Hertz):
            raise ValueError("Cannot use rolling model 'rrlinear' with normal model 'hertz': kr = ks R^2 follows PFC's "
                             "linear family; use rolling 'epsd'")

    @property
    def keywords(self) -> dict[str, str | None]:
        """Slot -> keyword of its sub-model (None when off)."""
        return {f.name: (getattr(self, f.name).keyword if getattr(self, f.name) is not None else None)
                for f in fields(self) if f.name != "no_tension"}

    @property
    def has_bond(self) -> bool:
        return self.bond is not None

    def _params(self) -> "_core.ContactParams":
        p = _core.ContactParams()
        self.normal._apply(p)
        (self.tangential or LinearSpring(0.0))._apply(p)
        for slot in (self.damping, self.rolling, self.twisting, self.cohesion, self.bond):
            if slot is not None:
                slot._apply(p)
        p.no_tension = int(bool(self.no_tension))
        return p

    def stiffness(self, r1: float, r2: float = 0.0, overlap: float = 0.0) -> tuple[float, float]:
        """(kn, ks) [N/m] between radii r1 and r2 [m] (r2 <= 0: a wall) at an overlap [m]
        (the tangent stiffness for Hertz)."""
        return _core.contact_stiffness(self._params(), float(r1), float(r2), float(overlap))


def damping_ratio(restitution: float) -> float:
    """Critical-damping ratio of a linear spring-dashpot giving restitution e in (0, 1]:
    beta = -ln e / sqrt(pi^2 + ln^2 e)."""
    e = in_range("restitution", restitution, 0.0, 1.0, lo_open=True)
    ln = math.log(e)
    return -ln / math.sqrt(math.pi**2 + ln * ln)


def LinearContact(kn: float | None = None, ks: float | None = None, emod: float | None = None,
                  kratio: float = 1.0, friction: float = 0.0, damping_normal: float = 0.0,
                  damping_shear: float = 0.0, no_tension: bool = False,
                  rolling_friction: float | None = None) -> ContactModel:
    """PFC's ``linear`` model (and ``rrlinear`` when ``rolling_friction`` is given) as a
    ContactModel: Linear normal (kn/ks [N/m] or emod [Pa] + kratio), Coulomb ``friction``,
    viscous dashpots as critical-damping ratios (``damping_normal``, ``damping_shear``), full
    dashpot unless ``no_tension``."""
    damping = Viscous(damping_normal, damping_shear) if (damping_normal or damping_shear) else None
    return ContactModel(normal=Linear(kn=kn, ks=ks, emod=emod, kratio=kratio), damping=damping,
                        tangential=LinearSpring(friction),
                        rolling=RRLinear(rolling_friction) if rolling_friction is not None else None,
                        no_tension=no_tension)


# ---------------------------------------------------------------------------- materials


@dataclass(frozen=True)
class Material:
    """What one kind of body (a group of balls, or the walls) brings to a contact.  A pair of
    groups that both have a material (``Model.set_material``) gets the model mixed from the
    two (:func:`mix`), unless ``Model.set_contact(..., between=...)`` sets the pair itself.

    Either linear springs (``kn``, ``ks``: PFC ``linear`` / ``rrlinear``) or elastic constants
    (``young``, ``poisson``: Hertz-Mindlin, LIGGGHTS), never both.

    Args:
        kn (float | None): normal stiffness of this body [N/m].
        ks (float | None): shear stiffness [N/m] (default kn).
        young (float | None): Young's modulus [Pa].
        poisson (float | None): Poisson's ratio in [0, 0.5) [-].
        friction (float): Coulomb coefficient >= 0 [-].
        rolling_friction (float | None): rolling friction mu_r >= 0 [-] (rrlinear for
            springs, epsd for Hertz); None: no rolling resistance.
        restitution (float | None): coefficient of restitution in (0, 1] [-] (viscous
            dashpot ratio for springs, Tsuji damping for Hertz); None: no dashpot.
    """

    kn: float | None = None
    ks: float | None = None
    young: float | None = None
    poisson: float | None = None
    friction: float = 0.0
    rolling_friction: float | None = None
    restitution: float | None = None

    def __post_init__(self):
        springs, elastic = self.kn is not None, self.young is not None
        if springs == elastic:
            raise ValueError("Material: give either kn (with ks) for linear springs or young (with poisson) "
                             "for Hertz-Mindlin, not both and not neither")
        if springs:
            positive("Material.kn", self.kn)
            if self.ks is not None:
                positive("Material.ks", self.ks)
            if self.poisson is not None:
                raise ValueError("Material.poisson: only with young (Hertz-Mindlin), not with kn")
        else:
            positive("Material.young", self.young)
            if self.poisson is None:
                raise ValueError("Material.poisson: required with young")
            in_range("Material.poisson", self.poisson, 0.0, 0.5, hi_open=True)
            if self.ks is not None:
                raise ValueError("Material.ks: only with kn (linear springs), not with young")
        positive("Material.friction", self.friction, allow_zero=True)
        if self.rolling_friction is not None:
            positive("Material.rolling_friction", self.rolling_friction, allow_zero=True)
        if self.restitution is not None:
            in_range("Material.restitution", self.restitution, 0.0, 1.0, lo_open=True)

    @property
    def kind(self) -> str:
        return "linear" if self.kn is not None else "hertz"


def mix(a: Material, b: Material, names: tuple[str, str] = ("a", "b")) -> ContactModel:
    """The contact model between bodies of materials ``a`` and ``b``:

    - linear springs in series, PFC's inheritance rule: kn = kn_a kn_b / (kn_a + kn_b),
      likewise ks (two equal bodies: half of each);
    - Hertz-Mindlin E* and G* from both bodies' E and nu (LIGGGHTS; see :class:`Hertz`);
    - friction and rolling friction: the smaller of the two (PFC's inheritance rule);
    - restitution: the geometric mean sqrt(e_a e_b) (LAMMPS ``pair granular`` mixing).

    A pair of a spring material with a Hertz one, or of a rolling or damped material with
    one without, has no mixing rule: it is refused with the two ``names``; set that pair's
    model with ``Model.set_contact(model, between=...)``."""
    na, nb = names
    if a.kind != b.kind:
        raise ValueError(f"no mixing rule between material of '{na}' ({a.kind}) and '{nb}' ({b.kind}): "
                         f"set this pair's model with set_contact(model, between=('{na}', '{nb}'))")
    for attr in ("rolling_friction", "restitution"):
        if (getattr(a, attr) is None) != (getattr(b, attr) is None):
            have, lack = (na, nb) if getattr(a, attr) is not None else (nb, na)
            raise ValueError(f"no mixing rule for {attr}: the material of '{have}' has it and that of "
                             f"'{lack}' does not; give both or neither, or set this pair with "
                             f"set_contact(model, between=('{na}', '{nb}'))")
    fric = min(a.friction, b.friction)
    rfric = None if a.rolling_friction is None else min(a.rolling_friction, b.rolling_friction)
    e = None if a.restitution is None else math.sqrt(a.restitution * b.restitution)
    if a.kind == "linear":
        def series(x, y):
            return x * y / (x + y)
        kn = series(a.kn, b.kn)
        ks = series(a.kn if a.ks is None else a.ks, b.kn if b.ks is None else b.ks)
        return ContactModel(normal=Linear(kn=kn, ks=ks), tangential=LinearSpring(fric),
                            damping=Viscous.from_restitution(e) if e is not None else None,
                            rolling=RRLinear(rfric) if rfric is not None else None)
    return ContactModel(normal=Hertz(a.young, a.poisson, b.young, b.poisson), tangential=Mindlin(fric),
                        damping=Tsuji(e) if e is not None else None,
                        rolling=EPSD(rfric) if rfric is not None else None)


__all__ = ["ContactModel", "LinearContact", "Linear", "Hertz", "Viscous", "Tsuji", "LinearSpring", "Mindlin",
           "RRLinear", "EPSD", "TwistSpring", "SJKR", "ContactBond", "ParallelBond", "SUBMODELS", "damping_ratio",
           "Material", "mix"]
