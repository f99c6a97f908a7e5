"""Physical parameters of the manipulator: geometry, Table 1 link data, payload, friction, modes.

All parameter objects are frozen dataclasses validated on construction; make
variants with :func:`dataclasses.replace` or the helpers below. A bad value
raises :class:`~rapm_cosim.common.errors.ParameterError` naming the field, the value
and what is allowed.

Conventions (model-notes.md, section 1): chain i has an actuated base joint at
A_i, link a_i, a passive elbow, link b_i, tip at the end-effector P. Joint
angles are absolute (from the x axis). ``lc`` is the distance of the link's
centre of mass from its proximal joint, ``I`` the moment of inertia about the
centre of mass.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import cast

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.common.validation import finite, non_negative, positive

LINK_NAMES = ("a1", "b1", "a2", "b2", "a3", "b3")


@dataclass(frozen=True)
class Link:
    """One rigid link: mass m [kg], length l [m], centre-of-mass distance lc [m]
    from the proximal joint (0 <= lc <= l), moment of inertia I [kg m^2] about
    the centre of mass."""

    m: float
    l: float
    lc: float
    I: float
    name: str = "link"

    def __post_init__(self) -> None:
        object.__setattr__(self, "m", positive(f"m_{self.name}", self.m))
        object.__setattr__(self, "l", positive(f"l_{self.name}", self.l))
        object.__setattr__(self, "I", positive(f"I_{self.name}", self.I))
        lc = finite(f"lc_{self.name}", self.lc)
        if not 0.0 <= lc <= self.l:
            raise ParameterError(f"lc_{self.name}", self.lc, f"a distance within the link, 0 <= lc <= l = {self.l}")
        object.__setattr__(self, "lc", lc)


@dataclass(frozen=True)
class Chain:
    """One 2R chain: base point A = (base_x, base_y) [m], proximal (actuated)
    link a, distal link b, working mode (+1 or -1, the elbow side), Coulomb
    friction fc [N m] and viscous friction fv [N m s/rad] at the actuated joint."""

    base_x: float
    base_y: float
    a: Link
    b: Link
    mode: int = 1
    fc: float = 0.0
    fv: float = 0.0
    index: int = 1

    def __post_init__(self) -> None:
        i = self.index
        object.__setattr__(self, "base_x", finite(f"base_x{i}", self.base_x))
        object.__setattr__(self, "base_y", finite(f"base_y{i}", self.base_y))
        if self.mode not in (1, -1) or isinstance(self.mode, bool):
            raise ParameterError(f"mode_{i}", self.mode, "+1 or -1")
        object.__setattr__(self, "mode", int(self.mode))
        object.__setattr__(self, "fc", non_negative(f"fc_{i}", self.fc))
        object.__setattr__(self, "fv", non_negative(f"fv_{i}", self.fv))
        for name, link in (("a", self.a), ("b", self.b)):
            if not isinstance(link, Link):
                raise ParameterError(f"chain {i} link {name}", link, "a Link")

    @property
    def p1(self) -> float:
        """p1 = I_a + m_a lc_a^2 + m_b l_a^2 (model-notes section 2)."""
        a, b = self.a, self.b
        return a.I + a.m * a.lc**2 + b.m * a.l**2

    @property
    def p2(self) -> float:
        """p2 = m_b l_a lc_b."""
        return self.b.m * self.a.l * self.b.lc

    @property
    def p3(self) -> float:
        """p3 = I_b + m_b lc_b^2."""
        return self.b.I + self.b.m * self.b.lc**2


#: Table 1 of the paper: (m [kg], l [m], lc [m], I [kg m^2] about the centre of mass).
TABLE1: Mapping[str, tuple[float, float, float, float]] = {
    "a1": (1.2525, 0.244, 0.1156, 0.0124),
    "b1": (1.0771, 0.244, 0.1621, 0.0098),
    "a2": (1.3663, 0.244, 0.0657, 0.0122),
    "b2": (0.4132, 0.244, 0.1096, 0.0036),
    "a3": (1.3663, 0.244, 0.0657, 0.0122),
    "b3": (0.4132, 0.244, 0.1096, 0.0036),
}

#: Base points A1, A2, A3 [m] (paper section II.A).
BASES: tuple[tuple[float, float], ...] = ((0.0, 0.25), (0.4330, 0.0), (0.4330, 0.5))


def _default_chains() -> tuple[Chain, Chain, Chain]:
    chains = []
    for i, (bx, by) in enumerate(BASES, start=1):
        a = Link(*TABLE1[f"a{i}"], name=f"a{i}")
        b = Link(*TABLE1[f"b{i}"], name=f"b{i}")
        chains.append(Chain(bx, by, a, b, mode=1, index=i))
    return (chains[0], chains[1], chains[2])


@dataclass(frozen=True)
class ManipulatorParams:
    """The whole mechanism: three chains and a payload point mass [kg] at P.

    ``ManipulatorParams()`` is the paper's mechanism (Table 1, modes +1, no
    payload, no friction).
    """

    chains: tuple[Chain, Chain, Chain] = field(default_factory=_default_chains)
    m_payload: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.chains, tuple) or len(self.chains) != 3:
            raise ParameterError("chains", self.chains, "a tuple of 3 Chain objects")
        for i, c in enumerate(self.chains, start=1):
            if not isinstance(c, Chain):
                raise ParameterError(f"chains[{i - 1}]", c, "a Chain")
            if c.index != i:
                raise ParameterError(f"chains[{i - 1}].index", c.index, f"{i}")
        object.__setattr__(self, "m_payload", non_negative("m_payload", self.m_payload))

    # ------------------------------------------------------------------ views
    def theta(self) -> tuple[float, ...]:
        """The 9 dynamic parameters Theta = (p1, p2, p3) of chains 1, 2, 3 (paper eq. 8)."""
        out: list[float] = []
        for c in self.chains:
            out += [c.p1, c.p2, c.p3]
        return tuple(out)

    def to_flat(self) -> dict[str, float | int]:
        """Flat name -> value mapping, the names the FMU parameters use."""
        flat: dict[str, float | int] = {}
        for c in self.chains:
            for link in (c.a, c.b):
                n = link.name
                flat[f"m_{n}"] = link.m
                flat[f"l_{n}"] = link.l
                flat[f"lc_{n}"] = link.lc
                flat[f"I_{n}"] = link.I
        for c in self.chains:
            i = c.index
            flat[f"base_x{i}"] = c.base_x
            flat[f"base_y{i}"] = c.base_y
        flat["m_payload"] = self.m_payload
        for c in self.chains:
            flat[f"fc_{c.index}"] = c.fc
            flat[f"fv_{c.index}"] = c.fv
        for c in self.chains:
            flat[f"mode_{c.index}"] = c.mode
        return flat

    @classmethod
    def from_flat(cls, values: Mapping[str, float | int], base: ManipulatorParams | None = None) -> ManipulatorParams:
        """Build from flat names (see :meth:`to_flat`); names not given keep ``base``'s values.

        An unknown name raises ParameterError listing the known ones.
        """
        flat = (base or cls()).to_flat()
        unknown = sorted(set(values) - set(flat))
        if unknown:
            raise ParameterError(unknown[0], values[unknown[0]], f"one of {', '.join(flat)}")
        flat.update(values)
        chains = []
        for i in (1, 2, 3):
            links = [
                Link(flat[f"m_{n}"], flat[f"l_{n}"], flat[f"lc_{n}"], flat[f"I_{n}"], name=n)
                for n in (f"a{i}", f"b{i}")
            ]
            mode = flat[f"mode_{i}"]
            if isinstance(mode, float) and mode.is_integer():
                mode = int(mode)
            chains.append(
                Chain(flat[f"base_x{i}"], flat[f"base_y{i}"], links[0], links[1], mode=cast(int, mode),
                      fc=flat[f"fc_{i}"], fv=flat[f"fv_{i}"], index=i)
            )
        return cls(chains=(chains[0], chains[1], chains[2]), m_payload=flat["m_payload"])

    # --------------------------------------------------------------- variants
    def scaled(self, mass: float = 1.0, inertia: float = 1.0) -> ManipulatorParams:
        """Every link mass multiplied by ``mass`` and every inertia by ``inertia``."""
        positive("mass factor", mass)
        positive("inertia factor", inertia)
        chains = tuple(
            replace(c, a=replace(c.a, m=c.a.m * mass, I=c.a.I * inertia),
                    b=replace(c.b, m=c.b.m * mass, I=c.b.I * inertia))
            for c in self.chains
        )
        return replace(self, chains=_three(chains))

    def with_friction(self, fc: float, fv: float) -> ManipulatorParams:
        """The same mechanism with Coulomb fc [N m] and viscous fv [N m s/rad] at every actuated joint."""
        return replace(self, chains=_three(tuple(replace(c, fc=fc, fv=fv) for c in self.chains)))

    def with_modes(self, modes: tuple[int, int, int]) -> ManipulatorParams:
        """The same mechanism with the given working modes."""
        if len(modes) != 3:
            raise ParameterError("modes", modes, "three values, each +1 or -1")
        return replace(self, chains=_three(tuple(replace(c, mode=m) for c, m in zip(self.chains, modes))))


def _three(chains: tuple[Chain, ...]) -> tuple[Chain, Chain, Chain]:
    return chains[0], chains[1], chains[2]
