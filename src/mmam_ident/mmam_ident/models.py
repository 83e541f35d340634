"""Discrete-time black-box models fitted to input/output records: ARX, ARMAX, OE (Ljung 1987).

Pure module (numpy/scipy). Polynomials in the delay operator q^-1 (Eq. 21 of the paper is the
na = nb = 2, nk = 1 case)::

    ARX    A(q) y(t) = B(q) u(t) + e(t)
    ARMAX  A(q) y(t) = B(q) u(t) + C(q) e(t)
    OE     y(t)      = B(q) / F(q) u(t) + e(t)

    A(q) = 1 + a_1 q^-1 + ... + a_na q^-na           (F and C alike, monic)
    B(q) = b_1 q^-nk + ... + b_nb q^-(nk + nb - 1)

ARX is a linear least-squares problem. ARMAX and OE are fitted by prediction-error
minimisation (``scipy.optimize.least_squares`` with analytic Jacobians). The noise and
transfer-function denominators (C, F) must be stable for the predictor to exist: every
residual evaluation reflects roots outside the unit circle to their inverse (same spectrum,
stable filter) and the final estimate is reported stabilised. OE is started twice, from an
instrumental-variable fit (:func:`fit_iv`: delayed inputs, then the simulated noise-free
output as instruments) and from a Steiglitz-McBride iteration (ARX on data prefiltered by
1/F), and keeps the lower cost: both are consistent under output noise, where an ARX start
is biased towards the noise and stalls on lightly damped or integrating dynamics (IV alone
fails near z = 1, the slide base; SM alone under strongly coloured noise). ARMAX is started
from ARX (C = 1) and from Steiglitz-McBride with C = F (output-error noise), the lower cost
winning.

All records are 1-D float arrays on a uniform grid of period ``sample_time_s`` [s]; the
models start from rest (zero initial conditions), as the rig does at the start of an
experiment.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeAlias, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, signal

from mmam_common.rig.arrays import FloatArray
from mmam_common.rig.validation import RenamedAttribute, renamed_keywords

__all__ = [
    "IdentificationError",
    "PolynomialModel",
    "check_record",
    "fit_arx",
    "fit_iv",
    "fit_armax",
    "fit_oe",
    "fit_model",
    "fit_percent",
    "MODEL_KINDS",
]

MODEL_KINDS = ("arx", "armax", "oe")

_ResidualAndJacobian: TypeAlias = Callable[[FloatArray], tuple[FloatArray, FloatArray]]
"""theta -> (residuals, Jacobian of the residuals) of a prediction-error problem."""


class IdentificationError(ValueError):
    """The data or the requested model cannot give an estimate (message says why)."""


@dataclasses.dataclass(frozen=True)
class PolynomialModel:
    """A fitted discrete-time model ``A y = B/F u + C/D e`` (the general polynomial form, Ljung 1987).

    Attributes
    ----------
    kind : str
        ``"arx"``, ``"armax"``, ``"oe"`` (or ``"iv"`` for the instrumental-variable fit).
    a, b, c, f : ndarray
        Coefficient arrays. ``a``, ``c``, ``f`` are monic polynomials in q^-1 including the
        leading 1 (``[1, a_1, ..., a_na]``); ``b`` is ``[b_1, ..., b_nb]``, the first one
        multiplying ``u(t - nk)``. Unused polynomials are ``[1.0]``.
    nk : int
        Input delay [samples].
    sample_time_s : float
        Sampling period [s].
    covariance : ndarray, shape (p, p)
        Covariance of the free parameters in :attr:`parameter_names` order (from the
        least-squares normal matrix or the PEM Jacobian, scaled by the residual variance).
    noise_variance : float
        Variance of the estimation residuals [output unit^2].
    """

    kind: str
    a: FloatArray
    b: FloatArray
    c: FloatArray
    f: FloatArray
    nk: int
    sample_time_s: float
    covariance: FloatArray
    noise_variance: float
    n_iterations: int = 0


    sample_time = RenamedAttribute("sample_time_s")
    """Deprecated: :attr:`sample_time_s`."""

    @property
    def parameter_names(self) -> list[str]:
        """Names of the free parameters, e.g. ``["a1", "a2", "b1", "b2"]``."""
        names = [f"a{i}" for i in range(1, len(self.a))]
        names += [f"b{i}" for i in range(1, len(self.b) + 1)]
        names += [f"c{i}" for i in range(1, len(self.c))]
        names += [f"f{i}" for i in range(1, len(self.f))]
        return names

    @property
    def parameters(self) -> FloatArray:
        """Free parameters in :attr:`parameter_names` order."""
        return np.concatenate([self.a[1:], self.b, self.c[1:], self.f[1:]])

    @property
    def standard_errors(self) -> FloatArray:
        """Standard deviation of each free parameter."""
        return cast(FloatArray, np.sqrt(np.clip(np.diag(self.covariance), 0.0, None)))

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        """The deterministic part ``G(q) = B / (A F)`` as (num, den) in powers of z^-1.

        Returns
        -------
        num, den : ndarray
            ``num`` includes the ``nk`` leading zeros; both have the same length.
        """
        num = np.concatenate([np.zeros(self.nk), self.b])
        den = np.convolve(self.a, self.f)
        size = max(len(num), len(den))
        return np.pad(num, (0, size - len(num))), np.pad(den, (0, size - len(den)))

    def simulate(self, u: ArrayLike) -> FloatArray:
        """Simulated (noise-free) output ``B / (A F) u`` from rest."""
        num, den = self.transfer_function()
        return cast(FloatArray, signal.lfilter(num, den, np.asarray(u, dtype=float)))

    def predict(self, u: ArrayLike, y: ArrayLike) -> FloatArray:
        """One-step-ahead prediction ``y_hat(t | t-1)`` from measured ``u`` and ``y``.

        For ARX ``(1 - A) y + B u``; ARMAX ``y - (A y - B u) / C``; OE (noise model 1) the
        simulation ``B / F u``.
        """
        u = np.asarray(u, dtype=float)
        y = np.asarray(y, dtype=float)
        bu = signal.lfilter(np.concatenate([np.zeros(self.nk), self.b]), [1.0], u)
        if len(self.f) > 1:
            bu = signal.lfilter([1.0], self.f, bu)
        ay = signal.lfilter(self.a, [1.0], y)
        innovation = signal.lfilter([1.0], self.c, ay - bu)
        return cast(FloatArray, y - innovation)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: coefficients, their standard errors, nk, sample time."""
        return {
            "kind": self.kind,
            "A": self.a.tolist(),
            "B": self.b.tolist(),
            "C": self.c.tolist(),
            "F": self.f.tolist(),
            "nk": self.nk,
            "sample_time_s": self.sample_time_s,
            "parameters": dict(zip(self.parameter_names, self.parameters.tolist())),
            "standard_errors": dict(zip(self.parameter_names, self.standard_errors.tolist())),
            "noise_variance": self.noise_variance,
            "iterations": self.n_iterations,
        }


def fit_percent(measured: ArrayLike, model_output: ArrayLike) -> float:
    """Normalised fit, ``100 (1 - ||y - y_hat|| / ||y - mean(y)||)`` [%] (MATLAB ``compare``).

    Raises
    ------
    IdentificationError
        If the measured record is constant (the fit is undefined).
    """
    y = np.asarray(measured, dtype=float)
    spread = np.linalg.norm(y - y.mean())
    if spread == 0.0:
        raise IdentificationError("fit: the measured output is constant; the fit is undefined")
    return float(100.0 * (1.0 - np.linalg.norm(y - np.asarray(model_output, dtype=float)) / spread))


def _check_orders(na: int, nb: int, nk: int, nc: int = 0) -> None:
    for name, value, low in (("na", na, 0), ("nb", nb, 1), ("nk", nk, 0), ("nc", nc, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise IdentificationError(f"{name}: must be an integer >= {low}, got {value!r}")


def check_record(u: ArrayLike, y: ArrayLike, n_parameters: int) -> tuple[FloatArray, FloatArray]:
    """Validate an estimation record; return it as float arrays.

    Raises
    ------
    IdentificationError
        If the arrays are not 1-D of equal length, hold NaN/inf, the input is constant
        (no excitation), the output is constant, or there are too few samples for
        ``n_parameters`` (fewer than ``10 * n_parameters``).
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.ndim != 1 or y.ndim != 1:
        raise IdentificationError(f"data: input and output must be 1-D, got shapes {u.shape} and {y.shape}")
    if u.shape != y.shape:
        raise IdentificationError(f"data: input has {u.size} samples but output has {y.size}")
    for name, arr in (("input", u), ("output", y)):
        bad = np.count_nonzero(~np.isfinite(arr))
        if bad:
            raise IdentificationError(f"data: the {name} has {bad} non-finite (NaN/inf) samples")
    needed = 10 * n_parameters
    if u.size < needed:
        raise IdentificationError(
            f"data: {u.size} samples are too few for {n_parameters} parameters (need at least {needed})"
        )
    if np.ptp(u) == 0.0:
        raise IdentificationError("data: the input is constant (no excitation); nothing can be identified")
    if np.ptp(y) == 0.0:
        raise IdentificationError("data: the output is constant (the sensor saw nothing)")
    return u, y


def _lagged(x: FloatArray, lag: int) -> FloatArray:
    """x(t - lag) with zeros before the start (rest initial conditions)."""
    if lag == 0:
        return x.copy()
    out = np.zeros_like(x)
    out[lag:] = x[:-lag]
    return out


def _regressors(u: FloatArray, y: FloatArray, na: int, nb: int, nk: int) -> FloatArray:
    columns = [-_lagged(y, i) for i in range(1, na + 1)]
    columns += [_lagged(u, nk + j) for j in range(nb)]
    return np.column_stack(columns)


def _stabilise(poly: FloatArray) -> FloatArray:
    """Reflect roots of a monic polynomial in q^-1 outside the unit circle to 1/conj(root)."""
    if len(poly) <= 1:
        return poly
    roots = np.roots(poly)
    outside = np.abs(roots) > 1.0
    if not np.any(outside):
        return poly
    roots[outside] = 1.0 / np.conj(roots[outside])
    return cast(FloatArray, np.real(np.poly(roots)))


def _scale(n_data: int, residuals: FloatArray, n_par: int) -> float:
    dof = max(n_data - n_par, 1)
    return float(residuals @ residuals / dof)


def _covariance(jacobian: FloatArray, variance: float) -> FloatArray:
    return cast(FloatArray, variance * np.linalg.pinv(jacobian.T @ jacobian))


@renamed_keywords(sample_time="sample_time_s")
def fit_arx(u: ArrayLike, y: ArrayLike, na: int = 2, nb: int = 2, nk: int = 1, sample_time_s: float = 0.002) -> PolynomialModel:
    """Least-squares ARX fit (Ljung 1987).

    Parameters
    ----------
    u, y : array_like, shape (N,)
        Input [V] and output (any unit) on a uniform grid, from rest.
    na, nb, nk : int
        Orders: poles, numerator coefficients, input delay [samples].
    sample_time_s : float
        Sampling period [s].

    Returns
    -------
    PolynomialModel
        With the least-squares covariance ``sigma^2 (Phi^T Phi)^-1``.
    """
    _check_orders(na, nb, nk)
    u, y = check_record(u, y, na + nb)
    phi = _regressors(u, y, na, nb, nk)
    theta, *_ = np.linalg.lstsq(phi, y, rcond=None)
    if np.linalg.matrix_rank(phi) < phi.shape[1]:
        raise IdentificationError("data: the regression is rank deficient (input not exciting enough for these orders)")
    return _equation_error_model("arx", np.concatenate([[1.0], theta[:na]]), theta, phi, y, na, nk, sample_time_s)


@renamed_keywords(sample_time="sample_time_s")
def fit_iv(
    u: ArrayLike, y: ArrayLike, na: int = 2, nb: int = 2, nk: int = 1, sample_time_s: float = 0.002, iterations: int = 3
) -> PolynomialModel:
    """Instrumental-variable fit of ``A y = B u`` (Ljung 1987, IV with model instruments).

    Instruments are the lagged noise-free output ``x = B/A u`` of the previous estimate
    (starting from ARX), so the estimate is consistent for any output noise colour that is
    uncorrelated with the input. Used as the OE starting point.
    """
    _check_orders(na, nb, nk)
    u, y = check_record(u, y, na + nb)
    phi = _regressors(u, y, na, nb, nk)
    # First pass: delayed inputs as instruments (needs no prior model, so it is not pulled
    # by the ARX noise bias); then instruments simulated from the current estimate.
    zeta = np.column_stack([_lagged(u, nk + j) for j in range(na + nb)])
    try:
        theta = np.linalg.solve(zeta.T @ phi, zeta.T @ y)
    except np.linalg.LinAlgError:
        theta = fit_arx(u, y, na, nb, nk, sample_time_s).parameters
    for _ in range(max(int(iterations), 1)):
        a = _stabilise(np.concatenate([[1.0], theta[:na]]))
        x = signal.lfilter(np.concatenate([np.zeros(nk), theta[na:]]), a, u)
        zeta = _regressors(u, x, na, nb, nk)
        try:
            theta_new = np.linalg.solve(zeta.T @ phi, zeta.T @ y)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(theta_new)):
            break
        theta = theta_new
    return _equation_error_model("iv", _stabilise(np.concatenate([[1.0], theta[:na]])), theta, phi, y, na, nk,
                                 sample_time_s)


def _equation_error_model(kind: str, a: FloatArray, theta: NDArray[np.floating[Any]], phi: FloatArray, y: FloatArray, na: int,
                          nk: int, sample_time_s: float) -> PolynomialModel:
    """The model ``A y = B u`` with parameters ``theta`` (``a_1..a_na, b_0..``) fitted on the
    regressors ``phi``: A as given, the residual variance and the covariance ``sigma^2 (Phi^T Phi)^-1``."""
    residuals = y - phi @ theta
    variance = _scale(y.size, residuals, theta.size)
    return PolynomialModel(
        kind=kind,
        a=a,
        b=cast(FloatArray, theta[na:].copy()),
        c=np.ones(1),
        f=np.ones(1),
        nk=nk,
        sample_time_s=float(sample_time_s),
        covariance=_covariance(phi, variance),
        noise_variance=variance,
    )


def _steiglitz_mcbride(u: FloatArray, y: FloatArray, na: int, nb: int, nk: int, iterations: int = 20) -> PolynomialModel:
    """Steiglitz-McBride: ARX on data prefiltered by 1/A of the previous pass (Ljung 1987).

    Its fixed point is the OE estimate for white noise; it converges from ``A = 1``, where a
    local PEM search started from a biased ARX fit can stall.
    """
    a = np.ones(1)
    model: PolynomialModel | None = None
    for _ in range(iterations):
        model = fit_arx(signal.lfilter([1.0], a, u), signal.lfilter([1.0], a, y), na, nb, nk)
        a_new = _stabilise(model.a)
        if a_new.shape == a.shape and np.allclose(a_new, a, rtol=1e-9, atol=1e-12):
            break
        a = a_new
    assert model is not None  # the callers pass iterations >= 1
    return dataclasses.replace(model, a=_stabilise(model.a))


def _run_least_squares(residual_and_jacobian: _ResidualAndJacobian, theta0: FloatArray, max_iterations: int) -> Any:
    """``scipy.optimize.least_squares`` (Levenberg-Marquardt); its ``OptimizeResult``."""
    cache: dict[bytes, tuple[FloatArray, FloatArray]] = {}

    def evaluated(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        # The residual and the Jacobian come from one pass; least_squares asks for them apart.
        key = theta.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = residual_and_jacobian(theta)
        return cache[key]

    def fun(theta: FloatArray) -> FloatArray:
        return evaluated(theta)[0]

    def jac(theta: FloatArray) -> FloatArray:
        return evaluated(theta)[1]

    result = optimize.least_squares(
        fun, theta0, jac=jac, method="lm", x_scale="jac", xtol=1e-10, ftol=1e-10, gtol=1e-10,
        max_nfev=max_iterations * 10,
    )
    return result


@renamed_keywords(sample_time="sample_time_s")
def fit_oe(
    u: ArrayLike, y: ArrayLike, nb: int = 2, nf: int = 2, nk: int = 1, sample_time_s: float = 0.002, max_iterations: int = 100
) -> PolynomialModel:
    """Output-error fit ``y = B/F u + e`` by prediction-error minimisation.

    Starts from :func:`fit_iv` and from Steiglitz-McBride (keeping the lower final cost),
    then minimises
    ``sum (y - B/F u)^2`` with Levenberg-Marquardt and the analytic gradient
    ``d y_hat / d b_j = q^-(nk+j-1) u / F``, ``d y_hat / d f_i = -q^-i y_hat / F``
    (Ljung 1987). F is kept stable by root reflection.

    Returns
    -------
    PolynomialModel
        ``kind="oe"``, ``a = [1]``, covariance ``sigma^2 (J^T J)^-1`` from the final Jacobian.
    """
    _check_orders(nf, nb, nk)
    u, y = check_record(u, y, nf + nb)
    iv = fit_iv(u, y, nf, nb, nk, sample_time_s)
    sm = _steiglitz_mcbride(u, y, nf, nb, nk)
    starts = [np.concatenate([iv.b, iv.a[1:]]), np.concatenate([sm.b, sm.a[1:]])]
    delays = np.concatenate([np.zeros(nk), [1.0]])

    def parts(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        b = theta[:nb]
        f = _stabilise(np.concatenate([[1.0], theta[nb:]]))
        return b, f

    def residual_and_jacobian(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        b, f = parts(theta)
        y_hat = signal.lfilter(np.concatenate([np.zeros(nk), b]), f, u)
        u_f = signal.lfilter(delays, f, u)  # q^-nk u / F
        yh_f = signal.lfilter([1.0], f, y_hat)
        columns = [_lagged(u_f, j) for j in range(nb)]
        columns += [-_lagged(yh_f, i) for i in range(1, nf + 1)]
        return y - y_hat, -np.column_stack(columns)

    # Two consistent starts, each a few milliseconds: IV fails when the poles sit near
    # z = 1 (an integrating base), Steiglitz-McBride when the noise is strongly coloured.
    def settled(theta: FloatArray) -> tuple[FloatArray, dict[str, FloatArray]]:
        b, f = parts(theta)
        return np.concatenate([b, f[1:]]), {"b": b.copy(), "f": f}

    return _prediction_error_model("oe", residual_and_jacobian, starts, settled, max_iterations, y.size, nk,
                                   sample_time_s)


@renamed_keywords(sample_time="sample_time_s")
def fit_armax(
    u: ArrayLike,
    y: ArrayLike,
    na: int = 2,
    nb: int = 2,
    nc: int = 2,
    nk: int = 1,
    sample_time_s: float = 0.002,
    max_iterations: int = 100,
) -> PolynomialModel:
    """ARMAX fit ``A y = B u + C e`` by prediction-error minimisation.

    The prediction error is ``e = (A y - B u) / C`` with gradients ``de/da_i = q^-i y / C``,
    ``de/db_j = -q^-(nk+j-1) u / C``, ``de/dc_i = -q^-i e / C`` (Ljung 1987). It starts
    from ARX with ``C = 1`` and from Steiglitz-McBride with ``C = A`` and keeps the lower
    cost; C is kept stable (minimum phase) by root reflection.
    """
    _check_orders(na, nb, nk, nc)
    u, y = check_record(u, y, na + nb + nc)
    # Two starts: ARX with C = 1 (equation-error noise) and Steiglitz-McBride with C = A (output-error
    # noise, which ARMAX contains when nc = na); the lower cost wins.
    arx = fit_arx(u, y, na, nb, nk, sample_time_s)
    sm = _steiglitz_mcbride(u, y, na, nb, nk)
    c_sm = np.zeros(nc)
    c_sm[: min(nc, na)] = sm.a[1 : 1 + min(nc, na)]
    starts = [np.concatenate([arx.a[1:], arx.b, np.zeros(nc)]), np.concatenate([sm.a[1:], sm.b, c_sm])]
    delays = np.concatenate([np.zeros(nk), [1.0]])

    def parts(theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        a = np.concatenate([[1.0], theta[:na]])
        b = theta[na : na + nb]
        c = _stabilise(np.concatenate([[1.0], theta[na + nb :]]))
        return a, b, c

    def residual_and_jacobian(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        a, b, c = parts(theta)
        e = signal.lfilter([1.0], c, signal.lfilter(a, [1.0], y) - signal.lfilter(np.concatenate([np.zeros(nk), b]), [1.0], u))
        y_c = signal.lfilter([1.0], c, y)
        u_c = signal.lfilter(delays, c, u)
        e_c = signal.lfilter([1.0], c, e)
        columns = [_lagged(y_c, i) for i in range(1, na + 1)]
        columns += [-_lagged(u_c, j) for j in range(nb)]
        columns += [-_lagged(e_c, i) for i in range(1, nc + 1)]
        return e, np.column_stack(columns)

    def settled(theta: FloatArray) -> tuple[FloatArray, dict[str, FloatArray]]:
        a, b, c = parts(theta)
        return np.concatenate([a[1:], b, c[1:]]), {"a": a, "b": b.copy(), "c": c}

    return _prediction_error_model("armax", residual_and_jacobian, starts, settled, max_iterations, y.size, nk,
                                   sample_time_s)


def _prediction_error_model(
    kind: str,
    residual_and_jacobian: Callable[[FloatArray], tuple[FloatArray, FloatArray]],
    starts: list[FloatArray],
    settled: Callable[[FloatArray], tuple[FloatArray, dict[str, FloatArray]]],
    max_iterations: int,
    n_samples: int,
    nk: int,
    sample_time_s: float,
) -> PolynomialModel:
    """The model of the lowest-cost least-squares run from ``starts``. ``settled(theta)`` gives the
    parameters with the stabilised polynomials and those polynomials by name (the others are 1);
    the covariance is the Gauss-Newton one at the settled parameters."""
    results = [_run_least_squares(residual_and_jacobian, theta0, max_iterations) for theta0 in starts]
    result = min(results, key=lambda r: r.cost)
    theta, polynomials = settled(result.x)
    residuals, jacobian = residual_and_jacobian(theta)
    variance = _scale(n_samples, residuals, result.x.size)
    return PolynomialModel(
        kind=kind,
        a=polynomials.get("a", np.ones(1)),
        b=polynomials["b"],
        c=polynomials.get("c", np.ones(1)),
        f=polynomials.get("f", np.ones(1)),
        nk=nk,
        sample_time_s=float(sample_time_s),
        covariance=_covariance(jacobian, variance),
        noise_variance=variance,
        n_iterations=sum(int(r.nfev) for r in results),
    )


@renamed_keywords(sample_time="sample_time_s")
def fit_model(
    kind: str, u: ArrayLike, y: ArrayLike, na: int = 2, nb: int = 2, nk: int = 1, sample_time_s: float = 0.002
) -> PolynomialModel:
    """Fit one model by name (``"arx"``, ``"armax"``, ``"oe"``); ``na`` is the order of A
    (ARX, ARMAX), of C (ARMAX: ``nc = na``) and of F (OE)."""
    if kind == "arx":
        return fit_arx(u, y, na, nb, nk, sample_time_s)
    if kind == "armax":
        return fit_armax(u, y, na, nb, na, nk, sample_time_s)
    if kind == "oe":
        return fit_oe(u, y, nb, na, nk, sample_time_s)
    raise IdentificationError(f"model: unknown kind {kind!r}; use one of {', '.join(MODEL_KINDS)}")
