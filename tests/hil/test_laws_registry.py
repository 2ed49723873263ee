"""The law registry (hil.laws.registry, hil.laws.polyakov_law): lookup, sections, and that each entry
builds the paper's
law with the configured or default gains. Defaults are checked against the characteristic polynomials
written out here, the built laws against (10) and (12) evaluated from the TBG's public reference."""

from __future__ import annotations

import re
from collections.abc import Iterator

import numpy as np
import pytest

from hil import laws
from hil.errors import ConfigError
from hil.laws.baselines.polyakov import PolyakovILF
from hil.laws.control import Sampling, TBGLemma, TBGLinear, TBGSuperTwisting
from hil.laws.polyakov_law import PolyakovConfig, RegulationLaw
from hil.laws.tbg import tbg_poly


@pytest.fixture
def scratch_law() -> Iterator[laws.LawEntry]:
    entry = laws.LawEntry("scratch", laws.LinearParams, lambda p, ctx: None, section="scratch")  # type: ignore[arg-type, return-value]
    yield entry
    laws.unregister("scratch")


def test_the_papers_laws_and_polyakovs_are_registered_by_name() -> None:
    assert {"linear", "super_twisting", "lemma", "polyakov"} <= set(laws.LAWS)
    assert laws.get("linear").params is laws.LinearParams
    assert laws.get("super_twisting").params is laws.SuperTwistingParams
    assert laws.get("polyakov").uses_tbg is False and laws.get("polyakov").section == "polyakov"
    assert laws.get("lemma").uses_tbg is True and laws.get("lemma").section == "controller"


def test_an_unknown_law_names_the_file_the_key_and_the_registered_laws() -> None:
    with pytest.raises(ConfigError) as info:
        laws.get("pid", "pendulum.toml")
    names = ", ".join(repr(n) for n in sorted(laws.LAWS))
    assert str(info.value) == f"pendulum.toml: controller.law = 'pid': use one of {names}"
    assert info.value.__suppress_context__  # one line, not a KeyError traceback behind it
    with pytest.raises(ConfigError, match=re.escape("<config>: controller.law = 'pid'")):
        laws.get("pid")
    with pytest.raises(ConfigError, match=re.escape("a.toml: arm.law = 'pid'")):
        laws.get("pid", "a.toml", "arm.law")


def test_register_adds_replaces_and_unregister_removes(scratch_law: laws.LawEntry) -> None:
    assert laws.register(scratch_law) is scratch_law and laws.get("scratch") is scratch_law
    other = laws.LawEntry("scratch", laws.LinearParams, scratch_law.build, section="controller")
    laws.register(other)
    assert laws.get("scratch") is other
    laws.unregister("scratch")
    assert "scratch" not in laws.LAWS
    laws.unregister("scratch")  # absent: nothing to do


def test_laws_are_grouped_by_the_section_their_parameters_live_in(scratch_law: laws.LawEntry) -> None:
    laws.register(scratch_law)
    sections = laws.law_sections()
    assert [e.name for e in sections["controller"]][:3] == ["linear", "super_twisting", "lemma"]
    assert [e.name for e in sections["polyakov"]] == ["polyakov"]
    assert [e.name for e in sections["scratch"]] == ["scratch"]
    # the baselines have no table (section ""): compare uses their base gains
    assert sum(len(v) for v in sections.values()) == len([e for e in laws.LAWS.values() if e.section])
    assert not any(
        e.section for e in laws.LAWS.values() if e.name in laws.names("baseline") and e.name != "polyakov"
    )


@pytest.mark.parametrize(
    ("n", "K"),
    [(1, [1.0]), (2, [2.0, 3.0]), (3, [6.0, 11.0, 6.0])],  # (s+1)(s+2)(s+3) = s^3 + 6 s^2 + 11 s + 6
)
def test_the_default_K_f_places_the_poles_at_minus_1_to_minus_n(n: int, K: list[float]) -> None:
    np.testing.assert_allclose(laws.default_K_f(n, None), K, atol=1e-12)
    assert laws.default_K_f(n, (4.0,) * n).tolist() == [4.0] * n
    with pytest.raises(ValueError, match=r"^K_f = \[-1.0, 3.0\] is not stabilizing"):
        laws.default_K_f(2, (-1.0, 3.0))


def _ctx(n: int, sampling: Sampling | None = None) -> laws.LawContext:
    return laws.LawContext(n, tbg_poly(n, 2.0, t_i=0.5), np.linspace(1.0, -0.5, n), sampling)


def test_linear_builds_theorem_3_2_with_the_given_or_default_gains() -> None:
    ctx = _ctx(2)
    law = laws.get("linear").build(laws.LinearParams(), ctx)
    assert isinstance(law, TBGLinear) and law.K_f.tolist() == [2.0, 3.0]
    e = np.array([0.2, -0.1])
    for t in (0.0, 1.0, 2.2, 3.0):
        h, ff = ctx.tbg.H(t) @ ctx.e_i, ctx.tbg.K_t(t) @ ctx.e_i  # type: ignore[union-attr]
        assert float(law.step(t, e)) == pytest.approx(ff - np.array([2.0, 3.0]) @ (e - h), abs=1e-12)
    given = laws.get("linear").build(laws.LinearParams(K_f=(11.0, 1.1)), ctx)
    assert given.K_f.tolist() == [11.0, 1.1]  # type: ignore[attr-defined]


def test_the_sampling_of_the_plant_reaches_the_built_law() -> None:
    """With Sampling(dt, "zoh") the feed-forward is K_t(t + dt/2) e_i (see hil.laws.control.Sampling)."""
    dt = 0.1
    ctx = _ctx(2, Sampling(dt, "zoh"))
    tbg = ctx.tbg
    assert tbg is not None
    for name, params in (("linear", laws.LinearParams()), ("super_twisting", laws.SuperTwistingParams())):
        law = laws.get(name).build(params, ctx)
        _, ff = law.reference(1.0)  # type: ignore[attr-defined]
        assert float(ff) == pytest.approx(float(tbg.K_t(1.0 + dt / 2) @ ctx.e_i), abs=1e-12), name


def test_super_twisting_builds_theorem_3_3_with_the_papers_default_surface() -> None:
    """Default K_fr: poles -2..-n, for n = 3 (s+2)(s+3) = s^2 + 5 s + 6, the paper's K_fr = (6, 5)."""
    ctx = _ctx(3)
    law = laws.get("super_twisting").build(laws.SuperTwistingParams(), ctx)
    assert isinstance(law, TBGSuperTwisting)
    np.testing.assert_allclose(law.K_fr, [6.0, 5.0], atol=1e-12)
    assert (law.k1, law.k2) == (5.0, 3.0)  # the paper's Sec. IV.A.3 gains
    given = laws.get("super_twisting").build(laws.SuperTwistingParams(k1=2.0, k2=7.0, K_fr=(4.0, 4.0)), ctx)
    assert (given.k1, given.k2, given.K_fr.tolist()) == (2.0, 7.0, [4.0, 4.0])  # type: ignore[attr-defined]
    one = laws.get("super_twisting").build(laws.SuperTwistingParams(), _ctx(1))
    assert one.K_fr.size == 0  # type: ignore[attr-defined]
    # (12) at the first step (v = 0): u = K_t e_i - K_fr eps_2:n - k1 |s|^1/2 sign s
    e = np.array([0.9, -0.3, 0.1])
    eps = e - ctx.tbg.H(0.7) @ ctx.e_i  # type: ignore[union-attr]
    s = np.array([6.0, 5.0, 1.0]) @ eps
    expected = (
        ctx.tbg.K_t(0.7) @ ctx.e_i - np.array([6.0, 5.0]) @ eps[1:] - 5.0 * np.sqrt(abs(s)) * np.sign(s)
    )  # type: ignore[union-attr]
    assert float(law.step(0.7, e)) == pytest.approx(expected, abs=1e-10)


def test_lemma_builds_lemma_3_1_regulating_with_the_default_K_f() -> None:
    ctx = _ctx(2)
    law = laws.get("lemma").build(laws.LinearParams(), ctx)
    assert isinstance(law, TBGLemma) and law.K_f.tolist() == [2.0, 3.0]
    assert float(law.step(9.0, np.array([1.0, 1.0]))) == pytest.approx(-5.0)  # past t_f: -K_f e
    given = laws.get("lemma").build(laws.LinearParams(K_f=(1.0, 1.0)), ctx)
    assert float(given.step(9.0, np.array([1.0, 1.0]))) == pytest.approx(-2.0)


def test_polyakov_builds_its_ilf_law_with_the_configured_parameters() -> None:
    p = PolyakovConfig(K=(3.0, 4.0), mu0=0.4, mu_inf=-0.3, alpha=0.8)
    law = laws.get("polyakov").build(p, laws.LawContext(2, None, np.array([1.0, 0.0])))
    assert isinstance(law, RegulationLaw)
    ilf = law.law
    assert (tuple(ilf.K), ilf.mu0, ilf.mu_inf, ilf.alpha) == (p.K, p.mu0, p.mu_inf, p.alpha)
    ref = PolyakovILF(p.K, p.mu0, p.mu_inf, p.alpha)
    for t, e in ((0.0, np.array([1.0, 0.0])), (0.001, np.array([0.9, -0.2])), (0.002, np.array([-3.0, 1.0]))):
        u = law.step(t, e)
        assert isinstance(u, float) and u == pytest.approx(float(ref.step(t, e)), rel=1e-12)
    e_ref, u_ff = law.reference(1.0)
    assert e_ref.tolist() == [0.0, 0.0] and u_ff == 0.0  # no trajectory: regulation to the target


def test_polyakov_uses_the_prepared_time_scale_on_a_fresh_copy() -> None:
    """A prepared (tuned) law's time scale w is kept (u_w = w^2 u(x1, x2/w)), and each build is a new
    object, so no warm start carries over from one segment to the next."""

    class Prepared:
        law = PolyakovILF((2.0, 3.0), 0.5, -0.5, 1.0).time_scaled(2.5)

    ctx = laws.LawContext(2, None, np.array([1.0, 0.0]), prepared=Prepared())
    first = laws.get("polyakov").build(PolyakovConfig(), ctx)
    second = laws.get("polyakov").build(PolyakovConfig(), ctx)
    assert first.law is not Prepared.law and first.law is not second.law  # type: ignore[attr-defined]
    e = np.array([0.8, 0.4])
    unscaled = PolyakovILF((2.0, 3.0), 0.5, -0.5, 1.0)
    expected = 2.5**2 * float(unscaled.step(0.0, np.array([0.8, 0.4 / 2.5])))
    assert first.step(0.0, e) == pytest.approx(expected, rel=1e-9)
