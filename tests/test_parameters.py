"""Parameters: defaults are the paper's Table 1, Theta matches model-notes.md, validation names
the field and the value, flat round trip, immutability.

The expected numbers are typed in from paper.md (Table 1, section II.A) and model-notes.md
(section 2), not taken from rapm_cosim.model.parameters.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import replace

import numpy as np
import pytest

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.model.parameters import Chain, Link, ManipulatorParams

# paper.md, Table 1: link -> (mass kg, length m, mass-centre distance m, inertia kg m^2)
TABLE1 = {
    "a1": (1.2525, 0.2440, 0.1156, 0.0124),
    "b1": (1.0771, 0.2440, 0.1621, 0.0098),
    "a2": (1.3663, 0.2440, 0.0657, 0.0122),
    "b2": (0.4132, 0.2440, 0.1096, 0.0036),
    "a3": (1.3663, 0.2440, 0.0657, 0.0122),
    "b3": (0.4132, 0.2440, 0.1096, 0.0036),
}
# paper.md section II.A: A1, A2, A3
BASES = [(0.0, 0.250), (0.4330, 0.0), (0.4330, 0.5000)]
# model-notes.md section 2, printed to 5 decimals
THETA_PRINTED = (0.09326, 0.04260, 0.03810, 0.04270, 0.01105, 0.00856, 0.04270, 0.01105, 0.00856)


def test_defaults_are_table_1():
    p = ManipulatorParams()
    assert len(p.chains) == 3
    for i, chain in enumerate(p.chains, start=1):
        assert chain.index == i
        assert (chain.base_x, chain.base_y) == BASES[i - 1]
        for name, link in (("a", chain.a), ("b", chain.b)):
            m, l, lc, inertia = TABLE1[f"{name}{i}"]
            # exact: the table values are stored, not recomputed
            assert (link.m, link.l, link.lc, link.I) == (m, l, lc, inertia), f"{name}{i}"
        assert chain.mode == 1
        assert chain.fc == 0.0 and chain.fv == 0.0
    assert p.m_payload == 0.0


def test_theta_matches_model_notes_to_printed_digits():
    theta = np.array(ManipulatorParams().theta())
    assert theta.shape == (9,)
    # half a unit of the last printed digit (5 decimals)
    np.testing.assert_allclose(theta, THETA_PRINTED, rtol=0, atol=0.5e-5)


def test_theta_follows_the_link_data():
    """Theta for modified link data, from p1 = I_a + m_a lc_a^2 + m_b l_a^2, p2 = m_b l_a lc_b,
    p3 = I_b + m_b lc_b^2 typed in here (model-notes section 2): a swapped or mis-indexed
    field would show up as a mismatch for data with no symmetry between chains."""
    rng = np.random.default_rng(7)
    flat = {}
    raw = {}
    for n in TABLE1:
        m, l = rng.uniform(0.2, 2.0), rng.uniform(0.15, 0.3)
        lc, inertia = rng.uniform(0.0, l), rng.uniform(1e-3, 2e-2)
        raw[n] = (m, l, lc, inertia)
        flat.update({f"m_{n}": m, f"l_{n}": l, f"lc_{n}": lc, f"I_{n}": inertia})
    p = ManipulatorParams.from_flat(flat)
    expected = []
    for i in (1, 2, 3):
        ma, la, lca, Ia = raw[f"a{i}"]
        mb, _lb, lcb, Ib = raw[f"b{i}"]
        expected += [Ia + ma * lca**2 + mb * la**2, mb * la * lcb, Ib + mb * lcb**2]
    np.testing.assert_allclose(p.theta(), expected, rtol=1e-14, atol=0)  # a few round-offs


# ------------------------------------------------------------------ validation

def _assert_names(err: pytest.ExceptionInfo, field: str, value: object) -> None:
    msg = str(err.value)
    assert isinstance(err.value, ValueError)
    assert err.value.field == field
    assert field in msg, msg
    assert repr(value) in msg, msg


@pytest.mark.parametrize("field, value", [
    ("m_a1", 0.0), ("m_a1", -1.0), ("m_b3", -0.5), ("m_a2", math.nan), ("m_b1", math.inf),
    ("l_a1", 0.0), ("l_b2", -0.244), ("l_a3", math.nan),
    ("I_a1", 0.0), ("I_b2", -0.0036), ("I_a3", math.nan),
    ("lc_a1", -0.01), ("lc_b2", 0.2441), ("lc_b3", math.nan), ("lc_a2", 1.0),
    ("mode_1", 0), ("mode_2", 2), ("mode_3", -2), ("mode_1", 0.5), ("mode_2", math.nan),
    ("fc_1", -0.1), ("fv_2", -1e-9), ("fc_3", math.nan), ("fv_1", math.inf),
    ("m_payload", -0.1), ("m_payload", math.nan),
    ("base_x1", math.nan), ("base_y3", math.inf),
])
def test_invalid_flat_value_names_field_and_value(field, value):
    with pytest.raises(ParameterError, match=f"^{field} = .* is invalid: expected") as err:
        ManipulatorParams.from_flat({field: value})
    _assert_names(err, field, value)


def test_bool_mode_rejected():
    # True == 1 in Python, but a bool is not a working mode
    with pytest.raises(ParameterError, match=r"^mode_2 = True is invalid: expected \+1 or -1$") as err:
        ManipulatorParams.from_flat({"mode_2": True})
    _assert_names(err, "mode_2", True)


def test_invalid_link_and_chain_constructed_directly():
    with pytest.raises(ParameterError, match=r"^m_a1 = -1\.2525 is invalid: expected a finite number > 0$") as err:
        Link(-1.2525, 0.244, 0.1156, 0.0124, name="a1")
    _assert_names(err, "m_a1", -1.2525)
    with pytest.raises(ParameterError, match=r"^lc_b2 = 0\.25 is invalid: expected a distance within the link") as err:
        Link(1.0, 0.2, 0.25, 0.01, name="b2")  # lc beyond the link's end
    _assert_names(err, "lc_b2", 0.25)
    a, b = Link(*TABLE1["a1"], name="a1"), Link(*TABLE1["b1"], name="b1")
    with pytest.raises(ParameterError, match=r"^mode_1 = 3 is invalid: expected \+1 or -1$") as err:
        Chain(0.0, 0.25, a, b, mode=3, index=1)
    _assert_names(err, "mode_1", 3)
    with pytest.raises(ParameterError, match=r"^fv_1 = -0\.2 is invalid: expected a finite number >= 0$") as err:
        Chain(0.0, 0.25, a, b, fv=-0.2, index=1)
    _assert_names(err, "fv_1", -0.2)
    with pytest.raises(ParameterError, match=r"^m_payload = -2\.0 is invalid: expected a finite number >= 0$") as err:
        ManipulatorParams(m_payload=-2.0)
    _assert_names(err, "m_payload", -2.0)


def test_boundary_values_accepted():
    # lc may sit at either joint, friction and payload may be zero, mode -1 is legal
    p = ManipulatorParams.from_flat({"lc_a1": 0.0, "lc_b1": 0.244, "fc_2": 0.0, "fv_3": 0.0,
                                     "m_payload": 0.0, "mode_3": -1, "mode_2": -1.0})
    assert p.chains[0].a.lc == 0.0 and p.chains[0].b.lc == 0.244
    assert p.chains[2].mode == -1 and p.chains[1].mode == -1
    assert isinstance(p.chains[1].mode, int)


def test_unknown_flat_name_rejected():
    with pytest.raises(ParameterError, match=r"^m_a4 = 1\.0 is invalid: expected one of m_a1, ") as err:
        ManipulatorParams.from_flat({"m_a4": 1.0})
    assert "m_a4" in str(err.value)
    with pytest.raises(ParameterError, match=r"^payload = 0\.3 is invalid: expected one of m_a1, ") as err:
        ManipulatorParams.from_flat({"m_a1": 1.0, "payload": 0.3})
    assert "payload" in str(err.value)


# ------------------------------------------------------------------ flat round trip, immutability

def test_flat_round_trip():
    rng = np.random.default_rng(3)
    flat = ManipulatorParams().to_flat()
    changed = {}
    for name, value in flat.items():
        if name.startswith("mode_"):
            changed[name] = int(rng.choice([-1, 1]))
        elif name.startswith("lc_"):
            changed[name] = 0.5 * value
        else:
            changed[name] = value * rng.uniform(0.5, 1.5) + (0.01 if value == 0 else 0.0)
    p = ManipulatorParams.from_flat(changed)
    back = p.to_flat()
    assert set(back) == set(flat)  # same names as the defaults
    assert back == pytest.approx(changed, rel=0, abs=0)
    assert ManipulatorParams.from_flat(back) == p
    # partial update keeps the base's other values
    q = ManipulatorParams.from_flat({"m_payload": 0.7}, base=p)
    assert q.m_payload == 0.7
    assert {k: v for k, v in q.to_flat().items() if k != "m_payload"} == \
        {k: v for k, v in back.items() if k != "m_payload"}
    # the default round trip is the identity too
    assert ManipulatorParams.from_flat(ManipulatorParams().to_flat()) == ManipulatorParams()


def test_frozen():
    p = ManipulatorParams()
    with pytest.raises(dataclasses.FrozenInstanceError, match=r"^cannot assign to field 'm_payload'$"):
        p.m_payload = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError, match=r"^cannot assign to field 'mode'$"):
        p.chains[0].mode = -1  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError, match=r"^cannot assign to field 'm'$"):
        p.chains[1].a.m = 2.0  # type: ignore[misc]
    assert p == ManipulatorParams()


def test_variants_validate_and_do_not_mutate():
    p = ManipulatorParams()
    q = p.with_friction(0.1, 0.05).with_modes((1, -1, 1))
    assert [(c.fc, c.fv, c.mode) for c in q.chains] == [(0.1, 0.05, 1), (0.1, 0.05, -1), (0.1, 0.05, 1)]
    assert p == ManipulatorParams()
    s = p.scaled(mass=2.0, inertia=3.0)
    assert s.chains[0].a.m == pytest.approx(2 * 1.2525) and pytest.approx(3 * 0.0036) == s.chains[2].b.I
    with pytest.raises(ParameterError, match=r"^fc_1 = -1\.0 is invalid: expected a finite number >= 0$") as err:
        p.with_friction(-1.0, 0.0)
    assert "fc_1" in str(err.value)
    with pytest.raises(ParameterError, match=r"^mode_2 = 0 is invalid: expected \+1 or -1$"):
        p.with_modes((1, 0, 1))


# ------------------------------------------------------------------ mutation-run survivors
# Written for the survivors of the mutmut run (docs/testing.md; until now in tests/test_mutants_model.py),
# each against an independent expectation (exact messages, unequal or asymmetric values).

PARAMS = ManipulatorParams()


def _exact(message: str) -> str:
    return "^" + re.escape(message) + "$"


def test_with_modes_needs_three_values():
    with pytest.raises(ParameterError, match=_exact("modes = (1, 1) is invalid: expected three values, each +1 or -1")):
        PARAMS.with_modes((1, 1))  # type: ignore[arg-type]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"mass": 0.0}, "mass factor = 0.0 is invalid: expected a finite number > 0"),
    ({"inertia": -1.0}, "inertia factor = -1.0 is invalid: expected a finite number > 0"),
])
def test_scaled_names_the_bad_factor(kwargs, message):
    with pytest.raises(ParameterError, match=_exact(message)):
        PARAMS.scaled(**kwargs)


def test_scaled_defaults_leave_the_other_factor_alone():
    heavier = PARAMS.scaled(mass=2.0)
    stiffer = PARAMS.scaled(inertia=3.0)
    assert PARAMS.scaled() == PARAMS
    for c0, cm, ci in zip(PARAMS.chains, heavier.chains, stiffer.chains):
        for l0, lm, li in ((c0.a, cm.a, ci.a), (c0.b, cm.b, ci.b)):
            assert (lm.m, lm.I) == (2.0 * l0.m, l0.I)
            assert (li.m, li.I) == (l0.m, 3.0 * l0.I)


def test_replace_keeps_validation():
    with pytest.raises(ParameterError, match=_exact("mode_1 = 0 is invalid: expected +1 or -1")):
        replace(PARAMS.chains[0], mode=0)


def test_link_values_are_stored_as_floats():
    from rapm_cosim.model.parameters import Link
    link = Link(np.int64(2), 1, np.float32(0.5), 3, name="a1")
    assert (link.m, link.l, link.lc, link.I) == (2.0, 1.0, 0.5, 3.0)
    assert all(type(v) is float for v in (link.m, link.l, link.lc, link.I))


def test_manipulator_params_name_bad_chains():
    c = PARAMS.chains
    with pytest.raises(ParameterError, match=_exact(
            f"chains = {list(c)!r} is invalid: expected a tuple of 3 Chain objects")):
        ManipulatorParams(chains=list(c))  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=_exact(
            f"chains = {c[:2]!r} is invalid: expected a tuple of 3 Chain objects")):
        ManipulatorParams(chains=c[:2])  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match=_exact("chains[1] = 'chain' is invalid: expected a Chain")):
        ManipulatorParams(chains=(c[0], "chain", c[2]))  # type: ignore[arg-type]


def test_chain_values_are_stored_as_floats():
    from rapm_cosim.model.parameters import Chain
    a, b = PARAMS.chains[0].a, PARAMS.chains[0].b
    c = Chain(np.int64(0), 1, a, b, mode=np.int64(-1), fc=np.int64(2), fv=1, index=1)
    assert (c.base_x, c.base_y, c.fc, c.fv, c.mode) == (0.0, 1.0, 2.0, 1.0, -1)
    assert all(type(v) is float for v in (c.base_x, c.base_y, c.fc, c.fv)) and type(c.mode) is int


@pytest.mark.parametrize("which", ["a", "b"])
def test_chain_names_a_link_that_is_not_a_link(which):
    from rapm_cosim.model.parameters import Chain
    links = {"a": PARAMS.chains[1].a, "b": PARAMS.chains[1].b, which: "rod"}
    with pytest.raises(ParameterError, match=_exact(f"chain 2 link {which} = 'rod' is invalid: expected a Link")):
        Chain(0.4, 0.0, links["a"], links["b"], index=2)


def test_manipulator_params_check_the_chain_order_and_store_the_payload_as_float():
    c = PARAMS.chains
    with pytest.raises(ParameterError, match=_exact("chains[1].index = 3 is invalid: expected 2")):
        ManipulatorParams(chains=(c[0], c[2], c[1]))
    p = ManipulatorParams(m_payload=np.int64(2))
    assert p.m_payload == 2.0 and type(p.m_payload) is float
