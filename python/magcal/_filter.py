# SPDX-License-Identifier: Apache-2.0
"""The flight filter (magcal_step) and the fixed-point filter (magcal_q31_step)
with numpy in and out, and the status codes as an enum."""
from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _magcal

__all__ = ["Status", "Filter", "Q31Filter", "StepResult", "Estimate", "config_default", "q31_config_default"]


def _make_status() -> type[enum.IntEnum]:
    table = _magcal.status_table()
    members = {name[len("MAGCAL_"):]: code for code, name in table}
    return enum.IntEnum("Status", members, module=__name__)


Status = _make_status()
Status.__doc__ = ("magcal_status_t: the names of the C status table without the MAGCAL_ prefix "
                  "(Status.OK, Status.REJ_OUTLIER, ...). Compare by name: the numbers are the C "
                  "library's and may change between versions.")


def _name_of(code: int) -> str:
    try:
        return Status(code).name
    except ValueError:
        return f"UNKNOWN({code})"


Status.name_of = staticmethod(_name_of)  # type: ignore[attr-defined]
Status.is_rejection = lambda self: _magcal.reject_index(int(self)) >= 0  # type: ignore[attr-defined]


def config_default(model: int = 18) -> dict:
    """magcal_config_default(model) as a dict of magcal_config_t fields."""
    return _magcal.config_default(int(model))


def q31_config_default(model: int = 18) -> dict:
    """magcal_q31_config_default(model) as a dict of magcal_q31_config_t fields."""
    return _magcal.q31_config_default(int(model))


@dataclass
class StepResult:
    """What magcal_step did with each sample (arrays, one entry per sample;
    scalars and a :class:`Status` when one sample was given)."""

    status: Any
    flags: Any
    b_cal_nT: np.ndarray
    residual_nT: Any
    innovation_nT: Any
    nis: Any

    @property
    def status_names(self) -> list[str]:
        """The status of each sample by name (``"OK"``, ``"REJ_OUTLIER"``, ...)."""
        s = np.atleast_1d(self.status)
        return [_name_of(int(c)) for c in s]

    @property
    def statuses(self) -> list:
        """The status of each sample as :class:`Status` members."""
        return [Status(int(c)) for c in np.atleast_1d(self.status)]


@dataclass
class Estimate:
    """An estimate with one-sigma uncertainties (magcal_estimate_t)."""

    model: int
    bias_nT: np.ndarray
    bias_sigma_nT: np.ndarray
    D: np.ndarray
    D_sigma: np.ndarray
    K_nT: np.ndarray
    K_sigma_nT: np.ndarray
    converged: bool
    #: the temperature and auxiliary terms (issue 14): MAGCAL_TERM_* bits enabled and
    #: determined, c_b (nT/C), c_D (1/C), G (2 x 3, nT per unit) with their sigmas
    terms: int = 0
    determined: int = 0
    temp_bias_nT_C: np.ndarray = None  # type: ignore[assignment]
    temp_bias_sigma_nT_C: np.ndarray = None  # type: ignore[assignment]
    temp_D_C: np.ndarray = None  # type: ignore[assignment]
    temp_D_sigma_C: np.ndarray = None  # type: ignore[assignment]
    aux_G_nT: np.ndarray = None  # type: ignore[assignment]
    aux_G_sigma_nT: np.ndarray = None  # type: ignore[assignment]
    #: the misalignment (issue 15; ``terms`` has ``TERM_MISALIGN``): the angles x, y, z of
    #: M = Rz(z) Ry(y) Rx(x) (body -> sensor, rad) and their sigmas
    misalign_rad: np.ndarray = None  # type: ignore[assignment]
    misalign_sigma_rad: np.ndarray = None  # type: ignore[assignment]

    @property
    def D_matrix(self) -> np.ndarray:
        d = self.D
        return np.array([[d[0], d[3], d[4]], [d[3], d[1], d[5]], [d[4], d[5], d[2]]])


def _rows3(x: Any, name: str, n: int | None = None) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype.kind not in "fiub":
        raise TypeError(f"{name}: dtype {a.dtype}; expected numbers")
    a = np.atleast_2d(a.astype(np.float64, copy=False))
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name}: shape {np.shape(x)}; expected (3,) or (n, 3)")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name}: {a.shape[0]} rows; expected {n}")
    return np.ascontiguousarray(a)


def _col(x: Any, name: str, n: int, dtype=np.float64) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype.kind not in "fiub":
        raise TypeError(f"{name}: dtype {a.dtype}; expected numbers")
    a = np.atleast_1d(a)
    if a.ndim != 1:
        raise ValueError(f"{name}: shape {np.shape(x)}; expected a scalar or (n,)")
    if a.shape[0] == 1 and n > 1:
        a = np.repeat(a, n)
    if a.shape[0] != n:
        raise ValueError(f"{name}: {a.shape[0]} values; expected {n}")
    if dtype == np.int64 and a.dtype.kind == "f":
        if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
            raise ValueError(f"{name}: integer microseconds expected")
    return np.ascontiguousarray(a.astype(dtype))


class Filter:
    """The float64 flight filter (``magcal_filter_t``; host reference build).

    ``Filter(model=18, duty_lag=0, sensor_noise_nT=(120, 100, 90), ...)``:
    keyword arguments are fields of ``magcal_config_t`` (include/magcal/magcal.h),
    starting from ``magcal_config_default(model)``; ``magcal_init`` validates
    them (ValueError with the MAGCAL_ERR_CFG_* name).

    :meth:`step` feeds one sample or arrays of samples through ``magcal_step``
    in order; the state is kept between calls, as on board. With an attitude
    (``q``, ``att_sigma_rad``, ``href_vec_nT``) and the misalignment states
    (``aux={"terms": Filter.TERM_MISALIGN}``) a sample makes the vector update
    of ``magcal_step_att`` (docs/attitude.md).
    """

    #: MAGCAL_TERM_MISALIGN: the bit of ``aux["terms"]`` that adds the three misalignment states
    TERM_MISALIGN = _magcal.constants()["TERM_MISALIGN"]
    #: MAGCAL_FLAG_VECTOR: the flag of a step that made a vector update (``StepResult.flags``)
    FLAG_VECTOR = _magcal.constants()["FLAG_VECTOR"]
    #: MAGCAL_FLAG_BIAS_JUMP: a bias jump was detected at this step (its covariance opened)
    FLAG_BIAS_JUMP = _magcal.constants()["FLAG_BIAS_JUMP"]
    #: MAGCAL_FLAG_BIAS_MOVED: the jump handling moved the bias at this step, even when the
    #: sample was rejected (the only change a rejection can make to the estimate)
    FLAG_BIAS_MOVED = _magcal.constants()["FLAG_BIAS_MOVED"]

    def __init__(self, model: int = 18, **config: Any):
        # the terms' settings (magcal_config_t.aux) as aux={"terms": 3, "temp_ref_C": 20, ...}
        # or by their field names "aux.terms", ... (as config_default() lists them)
        aux = config.pop("aux", None)
        if aux is not None:
            if not isinstance(aux, Mapping):
                raise TypeError("aux must be a mapping of magcal_terms_config_t fields")
            config.update({f"aux.{k}": v for k, v in aux.items()})
        self._f = _magcal.Filter(int(model), {k: _plain(v) for k, v in config.items()})

    def step(self, t_us: Any, b_nT: Any, href_nT: Any, duty: Any = None,
             href_sigma_nT: Any = 0.0, temp_C: Any = np.nan, aux: Any = None, *,
             q: Any = None, att_sigma_rad: Any = None, href_vec_nT: Any = None) -> StepResult:
        """``magcal_step`` for each sample: ``t_us`` integer microseconds (n,),
        ``b_nT`` raw field (3,) or (n, 3), ``href_nT`` |H| (n,), ``duty`` (n, 3)
        or None (zeros), ``href_sigma_nT`` per-sample reference sigma (0: the
        configured one), ``temp_C`` sensor temperature (n,) and ``aux`` (n, 2)
        auxiliary channels for the terms (``aux={"terms": ...}``; NaN / None:
        not available).

        With an attitude (issue 15), ``magcal_step_att``: ``q`` (4,) or (n, 4)
        body from the frame of H, scalar first, Hamilton (``v_body = R(q) v_ref``),
        ``att_sigma_rad`` its one sigma (a scalar or (n,) isotropic, (n, 3) per
        body axis; (3,) per axis for one sample), ``href_vec_nT`` H in that
        frame (3,) or (n, 3): all three or none. A sample with a NaN in any of
        them has no attitude (the magnitude update, as a star-tracker outage).
        Without ``TERM_MISALIGN`` in the filter's terms the attitude is ignored."""
        single = np.ndim(b_nT) == 1
        b = _rows3(b_nT, "b_nT")
        n = b.shape[0]
        t = _col(t_us, "t_us", n, np.int64)
        u = np.zeros((n, 3)) if duty is None else _rows3(duty, "duty", n)
        h = _col(href_nT, "href_nT", n)
        hs = _col(href_sigma_nT, "href_sigma_nT", n)
        tc = _col(temp_C, "temp_C", n)
        if aux is None:
            ax = np.full((n, 2), np.nan)
        else:
            ax = np.ascontiguousarray(np.broadcast_to(np.asarray(aux, dtype=np.float64), (n, 2)))
        st = np.empty(n, np.int32)
        fl = np.empty(n, np.uint32)
        bc = np.empty((n, 3))
        res = np.empty(n)
        inn = np.empty(n)
        nis = np.empty(n)
        att = _attitude(q, att_sigma_rad, href_vec_nT, n, single)
        self._f.step_many(t, b, u, h, hs, st, fl, bc, res, inn, nis, tc, ax, *att)
        if single and n == 1:
            return StepResult(Status(int(st[0])), int(fl[0]), bc[0], float(res[0]), float(inn[0]), float(nis[0]))
        return StepResult(st, fl, bc, res, inn, nis)

    def apply(self, b_nT: Any, duty: Any = None) -> np.ndarray:
        """``magcal_apply``: the calibrated field for raw readings (NaN where it refuses)."""
        single = np.ndim(b_nT) == 1
        b = _rows3(b_nT, "b_nT")
        u = None if duty is None else _rows3(duty, "duty", b.shape[0])
        out = np.empty_like(b)
        st = np.empty(b.shape[0], np.int32)
        self._f.apply_many(b, u, out, st)
        return out[0] if single else out

    @property
    def estimate(self) -> Estimate:
        """``magcal_get_estimate``."""
        e = self._f.estimate()
        return Estimate(e["model"], np.array(e["bias_nT"]), np.array(e["bias_sigma_nT"]), np.array(e["D"]),
                        np.array(e["D_sigma"]), np.array(e["K_nT"]).reshape(3, 3),
                        np.array(e["K_sigma_nT"]).reshape(3, 3), bool(e["converged"]), int(e["terms"]),
                        int(e["determined"]), np.array(e["temp_bias_nT_C"]), np.array(e["temp_bias_sigma_nT_C"]),
                        np.array(e["temp_D_C"]), np.array(e["temp_D_sigma_C"]),
                        np.array(e["aux_G_nT"]).reshape(2, 3), np.array(e["aux_G_sigma_nT"]).reshape(2, 3),
                        np.array(e["misalign_rad"]), np.array(e["misalign_sigma_rad"]))

    @property
    def covariance(self) -> np.ndarray:
        """``magcal_get_covariance``: model x model, physical units, state order."""
        c = np.array(self._f.covariance())
        m = int(round(np.sqrt(c.size)))
        return c.reshape(m, m)

    @property
    def counters(self) -> dict:
        """``magcal_get_counters``: samples, used, rejected by status name, recoveries, inflations."""
        return self._f.counters()

    @property
    def config(self) -> dict:
        """The configuration the filter validated and keeps."""
        return self._f.config()

    def reset(self) -> None:
        """``magcal_reset``: back to the initial estimate."""
        self._f.reset()

    def load(self, bias_nT: Any, D: Any, K_nT: Any = None, *, sigma: tuple[float, float, float] | None = None,
             covariance: Any = None) -> None:
        """``magcal_load`` (with ``sigma=(bias, D, K)``) or ``magcal_load_covariance``
        (``covariance=`` model x model). Raises ValueError with the status name if refused."""
        b = np.ascontiguousarray(np.asarray(bias_nT, float).reshape(3))
        d = np.ascontiguousarray(np.asarray(D, float).reshape(6))
        k = np.ascontiguousarray(np.zeros(9) if K_nT is None else np.asarray(K_nT, float).reshape(9))
        if (sigma is None) == (covariance is None):
            raise TypeError("give exactly one of sigma=(bias, D, K) and covariance=")
        if covariance is not None:
            c = np.ascontiguousarray(np.asarray(covariance, float).reshape(-1))
            st = self._f.load(b, d, k, c, 0.0, 0.0, 0.0)
        else:
            st = self._f.load(b, d, k, None, float(sigma[0]), float(sigma[1]), float(sigma[2]))
        if st != Status.OK:
            raise ValueError(f"magcal_load: MAGCAL_{_name_of(st)}")

    def save(self) -> bytes:
        """``magcal_save``: the non-volatile-memory image."""
        return self._f.save()

    def restore(self, buf: bytes) -> None:
        """``magcal_restore``; ValueError with the status name if refused."""
        st = self._f.restore(bytes(buf))
        if st != Status.OK:
            raise ValueError(f"magcal_restore: MAGCAL_{_name_of(st)}")


def _attitude(q: Any, sigma: Any, h: Any, n: int, single: bool) -> tuple:
    """The attitude arrays of Filter.step: () without one, else (q (n, 4),
    sigma (n, 3), H (n, 3)) as contiguous float64."""
    given = [x is not None for x in (q, sigma, h)]
    if not any(given):
        return ()
    if not all(given):
        raise TypeError("an attitude needs q, att_sigma_rad and href_vec_nT (all three, or none)")
    qa = np.asarray(q)
    if qa.dtype.kind not in "fiub":
        raise TypeError(f"q: dtype {qa.dtype}; expected numbers")
    qa = np.atleast_2d(qa.astype(np.float64))
    if qa.shape != (n, 4):
        raise ValueError(f"q: shape {np.shape(q)}; expected (4,) or ({n}, 4)")
    sa = np.asarray(sigma)
    if sa.dtype.kind not in "fiub":
        raise TypeError(f"att_sigma_rad: dtype {sa.dtype}; expected numbers")
    sa = sa.astype(np.float64)
    if sa.ndim == 0 or (sa.ndim == 1 and sa.shape[0] == n):
        sa = np.repeat(np.broadcast_to(sa, (n,))[:, None], 3, axis=1)  # isotropic
    elif sa.ndim == 1 and sa.shape[0] == 3 and single:
        sa = sa[None, :]
    if sa.shape != (n, 3):
        raise ValueError(f"att_sigma_rad: shape {np.shape(sigma)}; expected a scalar, ({n},) or ({n}, 3)")
    return np.ascontiguousarray(qa), np.ascontiguousarray(sa), _rows3(h, "href_vec_nT", n)


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.reshape(-1).tolist()
    if isinstance(v, (list, tuple)) and v and isinstance(v[0], (list, tuple, np.ndarray)):
        return [x for row in v for x in np.asarray(row).reshape(-1).tolist()]
    if isinstance(v, np.generic):
        return v.item()
    return v


class Q31Filter:
    """The fixed-point flight filter (``magcal_q31_filter_t``), integers in and out.

    Keyword arguments are fields of ``magcal_q31_config_t``
    (include/magcal/magcal_q31.h; units and Q formats in the names).
    :meth:`step` takes raw counts, duties in Q15 (``MAGCAL_Q31_DUTY_ONE`` =
    full duty) and |H| in nT Q8, exactly as the flight code.
    """

    DUTY_ONE = _magcal.constants()["Q31_DUTY_ONE"]

    def __init__(self, model: int = 18, **config: Any):
        self._f = _magcal.Q31Filter(int(model), {k: _plain(v) for k, v in config.items()})

    def step(self, t_us: Any, b_counts: Any, href_nT_q8: Any, duty_q15: Any = None) -> StepResult:
        """``magcal_q31_step`` for each sample. Results in the C units: b_cal,
        residual and innovation in nT Q8, NIS in Q16."""
        single = np.ndim(b_counts) == 1
        b = np.asarray(b_counts)
        if b.dtype.kind not in "iu":
            raise TypeError(f"b_counts: dtype {b.dtype}; expected integers")
        b = np.ascontiguousarray(np.atleast_2d(b).astype(np.int32))
        if b.shape[1] != 3:
            raise ValueError(f"b_counts: shape {np.shape(b_counts)}; expected (3,) or (n, 3)")
        n = b.shape[0]
        t = _col(t_us, "t_us", n, np.int64)
        if duty_q15 is None:
            u = np.zeros((n, 3), np.int32)
        else:
            u = np.asarray(duty_q15)
            if u.dtype.kind not in "iu":
                raise TypeError(f"duty_q15: dtype {u.dtype}; expected integers")
            u = np.ascontiguousarray(np.atleast_2d(u).astype(np.int32))
            if u.shape != (n, 3):
                raise ValueError(f"duty_q15: shape {np.shape(duty_q15)}; expected ({n}, 3)")
        h = np.asarray(href_nT_q8)
        if h.dtype.kind not in "iu":
            raise TypeError(f"href_nT_q8: dtype {h.dtype}; expected integers")
        h = _col(h, "href_nT_q8", n, np.uint32)
        st = np.empty(n, np.int32)
        fl = np.empty(n, np.uint32)
        bc = np.empty((n, 3), np.int32)
        res = np.empty(n, np.int32)
        inn = np.empty(n, np.int32)
        nis = np.empty(n, np.uint32)
        self._f.step_many(t, b, u, h, st, fl, bc, res, inn, nis)
        if single and n == 1:
            return StepResult(Status(int(st[0])), int(fl[0]), bc[0], int(res[0]), int(inn[0]), int(nis[0]))
        return StepResult(st, fl, bc, res, inn, nis)

    @property
    def estimate(self) -> Estimate:
        """``magcal_q31_get_estimate`` converted to physical units (nT, -, nT per duty)."""
        e = self._f.estimate()
        q8, q30 = 2.0 ** -8, 2.0 ** -30
        return Estimate(e["model"], np.array(e["bias_nT_q8"]) * q8, np.array(e["bias_sigma_nT_q8"]) * q8,
                        np.array(e["D_q30"]) * q30, np.array(e["D_sigma_q30"]) * q30,
                        np.array(e["K_nT_q8"]).reshape(3, 3) * q8, np.array(e["K_sigma_nT_q8"]).reshape(3, 3) * q8,
                        bool(e["converged"]))

    @property
    def raw_estimate(self) -> dict:
        """``magcal_q31_get_estimate`` as the C integers (Q8 nT, Q30)."""
        return self._f.estimate()

    @property
    def counters(self) -> dict:
        return self._f.counters()

    @property
    def config(self) -> dict:
        return self._f.config()

    def reset(self) -> None:
        self._f.reset()
