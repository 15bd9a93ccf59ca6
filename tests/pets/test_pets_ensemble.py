"""The probabilistic ensemble: fitting a noisy 1-D function, uncertainty away from the data,
folded normalisation, log-variance bounds, save/load."""

from __future__ import annotations

import io

import pytest
import torch

from teachbot.agents.pets.ensemble import ProbabilisticEnsemble, bound_logvar, fit_ensemble, folded_forward


@pytest.fixture(scope="module")
def fitted() -> tuple[ProbabilisticEnsemble, float]:
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    noise = 0.1
    x = torch.rand(400, 1, generator=g) * 2 - 1  # data only on [-1, 1]
    y = torch.sin(3 * x) + noise * torch.randn(400, 1, generator=g)
    m = ProbabilisticEnsemble(1, 1, members=5, hidden=32, layers=3, generator=g)
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    fit_ensemble(m, x, y, generator=g, optimizer=opt, max_epochs=150, batch_size=32, patience=15)
    return m, noise


def _predict(m: ProbabilisticEnsemble, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    with torch.no_grad():
        mean, lv = m(x.expand(m.members, *x.shape))
    return mean.mean(0), mean.var(0, unbiased=False), lv.exp().mean(0)  # mean, epistemic, aleatoric


def test_ensemble_fits_a_noisy_function(fitted) -> None:
    m, noise = fitted
    xs = torch.linspace(-0.95, 0.95, 101)[:, None]
    mean, epi, ale = _predict(m, xs)
    # the mean tracks sin(3x) well inside the noise (noise var 0.01): MSE < 0.003
    assert float(((mean - torch.sin(3 * xs)) ** 2).mean()) < 0.003
    # the learned aleatoric variance recovers the noise variance 0.01 within a factor 2
    assert 0.005 < float(ale.mean()) < 0.02


def test_predicted_variance_grows_away_from_the_data(fitted) -> None:
    m, _ = fitted
    inside = torch.linspace(-0.9, 0.9, 50)[:, None]
    outside = torch.cat([torch.linspace(-3.0, -2.0, 25), torch.linspace(2.0, 3.0, 25)])[:, None]
    _, epi_in, ale_in = _predict(m, inside)
    _, epi_out, ale_out = _predict(m, outside)
    total_in, total_out = (epi_in + ale_in).mean(), (epi_out + ale_out).mean()
    # members disagree where they saw no data: epistemic variance 10x larger 1-2 units outside
    assert float(epi_out.mean()) > 10 * float(epi_in.mean())
    assert float(total_out) > 5 * float(total_in)


def test_folded_model_equals_the_normalised_forward() -> None:
    g = torch.Generator().manual_seed(1)
    m = ProbabilisticEnsemble(3, 2, members=4, hidden=16, layers=2, num_elites=2, generator=g)
    x = torch.randn(200, 3, generator=g) * 5 + 3
    y = torch.randn(200, 2, generator=g) * 0.1 - 1
    m.fit_normaliser(x, y)
    m.elites.copy_(torch.tensor([3, 1]))
    xq = torch.randn(2, 7, 3, generator=g) * 5 + 3
    f = m.folded()
    mean_f, lv_f = folded_forward(f, xq)
    # member 3 (elite 0) gets xq[0], member 1 (elite 1) gets xq[1]; members 0 and 2 are ignored
    mean, lv = m(torch.stack([xq[0], xq[1], xq[0], xq[0]]))
    assert f.members == 2
    assert torch.allclose(mean_f[0], mean[3], atol=1e-5) and torch.allclose(mean_f[1], mean[1], atol=1e-5)
    assert torch.allclose(lv_f[0], lv[3], atol=1e-5) and torch.allclose(lv_f[1], lv[1], atol=1e-5)
    assert f.flops_per_input() == 2 * (3 * 16 + 16 * 16 + 16 * 4)


def test_logvar_soft_bounds() -> None:
    mx, mn = torch.tensor(0.5), torch.tensor(-10.0)
    lv = torch.tensor([-100.0, -5.0, 0.0, 100.0])
    b = bound_logvar(lv, mx, mn)
    # within the bounds up to softplus(10.5) - 10.5 = 2.8e-5 (the second softplus acts after the first)
    assert (b >= mn).all() and (b <= mx + 1e-4).all()
    assert abs(float(b[1]) - (-5.0)) < 0.02  # nearly the identity well inside the bounds
    assert abs(float(b[0]) - mn) < 1e-3 and abs(float(b[3]) - mx) < 1e-3


def test_gaussian_nll_matches_hand_computation() -> None:
    m = ProbabilisticEnsemble(1, 1, members=2, hidden=3, layers=1)
    xn, yn = torch.randn(2, 5, 1), torch.randn(2, 5, 1)
    with torch.no_grad():
        mean, lv = m.forward_normed(xn)
    by_hand = sum(float(((mean[e] - yn[e]) ** 2 / lv[e].exp() + lv[e]).mean()) for e in range(2))
    by_hand += 0.01 * (0.5 - (-10.0))
    assert abs(float(m.loss(xn, yn, weight_decay=())) - by_hand) < 1e-5


def test_model_saves_and_loads(fitted) -> None:
    m, _ = fitted
    buf = io.BytesIO()
    torch.save(m.state_dict(), buf)
    buf.seek(0)
    m2 = ProbabilisticEnsemble(1, 1, members=5, hidden=32, layers=3)
    m2.load_state_dict(torch.load(buf, weights_only=True))
    xq = torch.linspace(-2, 2, 9)[:, None].expand(5, 9, 1)
    with torch.no_grad():
        assert all(torch.equal(a, b) for a, b in zip(m(xq), m2(xq)))
    assert torch.equal(m.elites, m2.elites)
