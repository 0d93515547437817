"""Student's t quantiles against scipy's."""

from __future__ import annotations

import pytest
from scipy import special

from impplan_cli.core.identification.student_t import EXPANSION_DOF, t_quantile


@pytest.mark.parametrize("p", [0.5, 0.6, 0.9, 0.975, 0.995, 0.9999])
def test_equals_scipys_for_every_whole_dof(p: float) -> None:
    dofs = [*range(1, 80), *range(80, EXPANSION_DOF + 50, 37), EXPANSION_DOF - 1, EXPANSION_DOF]
    dofs += [10**4, 43_000, 10**6, 10**9]
    if p == 0.5:
        assert all(t_quantile(n, p) == 0.0 for n in dofs)
        return
    worst = max(abs(t_quantile(n, p) / float(special.stdtrit(n, p)) - 1) for n in dofs)
    assert worst < (1e-13 if p <= 0.975 else 5e-12)


def test_closed_forms_at_one_and_two_degrees_of_freedom() -> None:
    assert t_quantile(1) == pytest.approx(12.706204736174698, rel=1e-15)
    assert t_quantile(2) == pytest.approx(4.302652729749464, rel=1e-15)


@pytest.mark.parametrize(("dof", "p"), [(0, 0.975), (-3, 0.975), (5, 0.4), (5, 1.0)])
def test_outside_its_domain_is_an_error(dof: int, p: float) -> None:
    with pytest.raises(ValueError, match="t quantile needs"):
        t_quantile(dof, p)
