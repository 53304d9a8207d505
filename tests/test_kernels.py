"""Kernel normalisation in 3D (design §2 correction 1) and gradient consistency."""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from sph.kernels import KERNEL_IDS, kernel_dwdr, kernel_value


@pytest.mark.parametrize("name", list(KERNEL_IDS))
@pytest.mark.parametrize("h", [0.01, 0.06, 1.0])
def test_kernel_integrates_to_one(name, h):
    kid = KERNEL_IDS[name]
    integral, _ = quad(lambda r: 4 * math.pi * r * r * kernel_value(r / h, h, kid), 0.0, 2.0 * h,
                       points=[h], epsabs=0, epsrel=1e-12)
    # A partition of unity: ∫W dV = 1 (quad is accurate to ~1e-12 on these polynomials).
    assert integral == pytest.approx(1.0, abs=1e-6)


def test_paper_kernel_normalisation_was_wrong():
    # Eq. (11) is 1/(πh³)·2·(3q²/16 − 3q/4 + 3/4) = (8/5)·W_corrected: it integrates to 1.6.
    h = 1.0
    paper = lambda r: 4 * math.pi * r * r / (math.pi * h ** 3) * (3 / 8 * r * r - 1.5 * r + 1.5)
    integral, _ = quad(paper, 0.0, 2.0)
    assert integral == pytest.approx(1.6, rel=1e-12)


@pytest.mark.parametrize("name", list(KERNEL_IDS))
def test_gradient_is_derivative_of_kernel(name):
    kid = KERNEL_IDS[name]
    h = 0.05
    # Central differences have error O(δ²·W'''); δ = 1e-6 h makes that ~1e-12 of the scale,
    # far below the 1e-6 relative tolerance (round-off ~1e-10).
    for q in np.linspace(0.05, 1.95, 39):
        r, d = q * h, 1e-6 * h
        fd = (kernel_value((r + d) / h, h, kid) - kernel_value((r - d) / h, h, kid)) / (2 * d)
        scale = abs(kernel_dwdr(0.5, h, kid))
        assert kernel_dwdr(q, h, kid) == pytest.approx(fd, abs=1e-6 * scale)
    assert kernel_value(2.0, h, kid) == 0.0 and kernel_dwdr(2.0, h, kid) == 0.0


def test_the_printed_kernel_is_eq_11_as_printed():
    """sph.formulation = "paper_as_printed" uses eq. (11) as printed: 1.6 times the quadratic
    (it integrates to 1.6, as above), and its gradient is its derivative (central difference,
    error O(δ²) ≈ 1e-10)."""
    from sph.kernels import PRINTED_QUADRATIC

    h = 0.06
    integral, _ = quad(lambda r: 4 * math.pi * r * r * kernel_value(r / h, h, PRINTED_QUADRATIC), 0.0, 2.0 * h,
                       epsabs=0, epsrel=1e-12)
    assert integral == pytest.approx(1.6, rel=1e-9)
    for q in (0.3, 1.1, 1.9):
        assert kernel_value(q, h, PRINTED_QUADRATIC) == pytest.approx(1.6 * kernel_value(q, h, KERNEL_IDS["quadratic"]),
                                                                       rel=1e-14)
        d = 1e-6 * h
        numeric = (kernel_value((q * h + d) / h, h, PRINTED_QUADRATIC) - kernel_value((q * h - d) / h, h, PRINTED_QUADRATIC)) / (2 * d)
        assert kernel_dwdr(q, h, PRINTED_QUADRATIC) == pytest.approx(numeric, rel=1e-6)
