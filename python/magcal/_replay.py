# SPDX-License-Identifier: Apache-2.0
"""calibrate(): host_sim's replay engine on a log file, a DataFrame or arrays."""
from __future__ import annotations

import io
import json
import os
import re
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _magcal
from ._data import write_log as _write_log

__all__ = ["calibrate", "calibrate_many", "Result", "replay_help", "option_names", "to_args"]

_CONST = _magcal.constants()

# Options of `host_sim replay` that write files or talk to the terminal: no
# meaning for a call that returns its results.
_NOT_FOR_PYTHON = {"out", "quiet", "plots", "no_plots", "progress", "no_progress", "help"}


def replay_help() -> str:
    """The option table of ``host_sim replay`` (its ``--help``), from the C code."""
    return _magcal.replay_help()


def option_names() -> list[str]:
    """Every option ``host_sim replay --help`` names, as keyword names (``ref_sigma_rel``)."""
    found = re.findall(r"(?<![\w-])--([a-z][a-z0-9-]*)", replay_help())
    out: list[str] = []
    for name in found:
        key = name.replace("-", "_")
        if key not in out:
            out.append(key)
    return out


def _value(key: str, v: Any) -> str:
    if isinstance(v, bool):
        raise TypeError(f"{key}: True/False only for flags")
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    if isinstance(v, str):
        return v
    if isinstance(v, Mapping):
        return ",".join(f"{k}={w}" for k, w in v.items())
    if isinstance(v, (list, tuple, np.ndarray)):
        return ",".join(_value(key, x) for x in v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    raise TypeError(f"{key}: cannot pass {type(v).__name__} as an option value")


def to_args(options: dict[str, Any]) -> list[str]:
    """The ``host_sim replay`` command-line strings for keyword options.

    ``ref_sigma=50`` gives ``--ref-sigma 50``; ``noise=(120, 100, 90)`` gives
    ``--noise 120,100,90``; ``map={"bx": "mag1X"}`` gives ``--map bx=mag1X``;
    ``batch=True`` gives ``--batch`` (``False`` and ``None`` give nothing).
    The strings then go to host_sim's own parser, which checks them.
    """
    known = set(option_names())
    args: list[str] = []
    for key, v in options.items():
        if key in _NOT_FOR_PYTHON:
            raise TypeError(f"option '{key}' writes files or terminal output in host_sim replay; "
                            "calibrate() returns its results instead (see Result.to_json, magcal.plots)")
        if key not in known:
            raise TypeError(f"calibrate() got an unexpected option '{key}'; the options are those of "
                            f"host_sim replay: {', '.join(sorted(known - _NOT_FOR_PYTHON))}")
        flag = "--" + key.replace("_", "-")
        if v is None or v is False:
            continue
        if v is True:
            args.append(flag)
        else:
            args += [flag, _value(key, v)]
    return args


@dataclass
class Result:
    """What one replay found: everything ``summary.json`` holds, and arrays.

    Attributes
    ----------
    summary : dict
        ``summary.json`` parsed (the same keys; see docs/replay.md).
    model, lag : int
        Number of states (9, 12, 18) and duty lag used.
    state_names : list[str]
        ``b_x ... D23, K11 ...`` in state order.
    estimate, sigma : numpy.ndarray
        Final estimate and its one-sigma, in state order (``pandas.Series`` via :meth:`parameters`).
    covariance : numpy.ndarray
        Full covariance of the final estimate, model x model, state order.
    bias_nT, bias_sigma_nT, D, D_sigma, K_nT, K_sigma_nT : numpy.ndarray
        The estimate by group (D as D11 D22 D33 D12 D13 D23; K 3 x 3, row = sensor axis).
    terms, temp_bias_nT_C, temp_D_C, aux_G_nT
        The temperature and auxiliary terms (``terms`` is ``summary["terms"]``); their
        states (``cb_x ... cD11 ... G1_x ... G2_z``) follow K in ``state_names``,
        ``estimate``, ``covariance`` and :meth:`parameters`.
    misalignment, misalign_deg, misalign_sigma_deg
        The attitude-aided mode (issue 15; a log with ``qw,qx,qy,qz``, a sigma and
        ``hx,hy,hz``): ``misalignment`` is ``summary["misalignment"]`` (None for a log
        without attitude columns); its states ``m_x, m_y, m_z`` (rad) come last in
        ``state_names``, ``estimate``, ``covariance`` and :meth:`parameters`.
    residuals : pandas.DataFrame
        One row per sample given to the filter (residuals.csv and more: status, flags,
        raw/online/final residuals, the normalised innovation, the mapped field and duty,
        ``temp_C``, ``aux1``, ``aux2`` (NaN without the column) and ``base_nT`` (with terms:
        the final estimate without them, T = T0, a = 0; else NaN)).
    estimates : pandas.DataFrame or None
        Per-sample estimates and sigmas (estimates.csv), when ``per_sample=True``.
    text : str
        The human summary ``host_sim replay`` prints.
    """

    summary: dict
    json_text: str
    text: str
    model: int
    lag: int
    state_names: list[str]
    covariance: np.ndarray
    backward_covariance: np.ndarray
    residuals: Any
    estimates: Any
    config: dict
    crb_sigma: np.ndarray | None
    messages: str = ""
    source: str = ""
    have_duty: bool = False
    _est: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    _sig: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]

    # ---- values --------------------------------------------------------------
    @property
    def bias_nT(self) -> np.ndarray:
        return np.array(self.summary["bias_nT"], dtype=float)

    @property
    def bias_sigma_nT(self) -> np.ndarray:
        return np.array(self.summary["bias_sigma_nT"], dtype=float)

    @property
    def D(self) -> np.ndarray:
        return np.array(self.summary["D"], dtype=float)

    @property
    def D_sigma(self) -> np.ndarray:
        return np.array(self.summary["D_sigma"], dtype=float)

    @property
    def D_matrix(self) -> np.ndarray:
        """D as the symmetric 3 x 3 matrix."""
        d = self.D
        return np.array([[d[0], d[3], d[4]], [d[3], d[1], d[5]], [d[4], d[5], d[2]]])

    @property
    def K_nT(self) -> np.ndarray:
        return np.array(self.summary["K_nT"], dtype=float)

    @property
    def K_sigma_nT(self) -> np.ndarray:
        return np.array(self.summary["K_sigma_nT"], dtype=float)

    @property
    def terms(self) -> dict:
        """The temperature and auxiliary terms (``summary.json`` ``terms``): ``enabled``,
        ``determined``, ``not_determined``, ``temp_ref_C``, the coefficients with their
        sigmas (``temp_bias_nT_C``, ``temp_D_C``, ``aux_G_nT``, ...) and, per state,
        value, sigma, verdict (and with ``truth=`` the truth, error in sigmas, bound)."""
        return self.summary["terms"]

    @property
    def temp_bias_nT_C(self) -> np.ndarray:
        """c_b (nT/C), zeros when the term is off."""
        return np.array(self.summary["terms"]["temp_bias_nT_C"], dtype=float)

    @property
    def temp_D_C(self) -> np.ndarray:
        """c_D, the temperature coefficients of D11, D22, D33 (1/C), zeros when off."""
        return np.array(self.summary["terms"]["temp_D_C"], dtype=float)

    @property
    def aux_G_nT(self) -> np.ndarray:
        """G (2 x 3, row = channel aux1, aux2; nT per unit), zeros when off."""
        return np.array(self.summary["terms"]["aux_G_nT"], dtype=float)

    @property
    def misalignment(self) -> dict | None:
        """The misalignment (``summary.json`` ``misalignment``, issue 15): ``enabled``,
        ``attitude_rows``, ``vector_updates``, ``angles_deg``, ``sigma_deg``, ``verdict``,
        ``determined``, the ``vector_residual`` per axis against its floor and, with
        ``truth=``, ``truth_deg``, ``error_sigmas``, the bounds (``crb_sigma_deg`` with the
        filter's noise model, ``crb_truth_noise_sigma_deg`` with the truth's). None when the
        log has no attitude columns."""
        return self.summary.get("misalignment")

    @property
    def misalign_deg(self) -> np.ndarray:
        """The angles (x, y, z) of M = Rz Ry Rx in degrees (NaN when not estimated)."""
        m = self.misalignment
        return np.array([_num(v) for v in m["angles_deg"]] if m else [np.nan] * 3, dtype=float)

    @property
    def misalign_sigma_deg(self) -> np.ndarray:
        """Their one-sigma in degrees (NaN when not estimated)."""
        m = self.misalignment
        return np.array([_num(v) for v in m["sigma_deg"]] if m else [np.nan] * 3, dtype=float)

    @property
    def estimate(self) -> np.ndarray:
        return self._est.copy()

    @property
    def sigma(self) -> np.ndarray:
        return self._sig.copy()

    @property
    def converged(self) -> bool:
        return bool(self.summary["converged"])

    @property
    def truth(self) -> np.ndarray | None:
        """The true parameters in state order (``truth=`` given), else None."""
        t = self.summary.get("truth")
        if not t:
            return None
        return np.array([_num(t["values"][n]) for n in self.state_names])

    # ---- verdicts (read from the C result, not recomputed) ---------------------
    @property
    def not_determined(self) -> list[str]:
        return list(self.summary["not_determined"])

    @property
    def weakly_determined(self) -> list[str]:
        return list(self.summary["weakly_determined"])

    @property
    def determined(self) -> list[str]:
        bad = set(self.not_determined) | set(self.weakly_determined)
        return [n for n in self.state_names if n not in bad]

    def verdict(self, name: str) -> tuple[str, list[str]]:
        """(``"determined"``, ``"weakly determined"`` or ``"not determined"``, reasons) of a state."""
        s = self.summary
        reasons = []
        ratio = _num(s["sigma_over_prior"][name])
        if name in s["not_determined"] and ratio > _CONST["DET_NONE_RATIO"]:
            reasons.append(f"sigma {ratio:.2f} of its prior (above {_CONST['DET_NONE_RATIO']:g})")
        if name in s["inconsistent_forward_backward"]:
            z = _num(s["fwd_bwd_z"][name])
            if z > _CONST["DET_FWD_BWD_Z"]:
                reasons.append(f"forward and backward runs disagree ({z:.1f} combined sigmas)")
            else:
                reasons.append("the backward run left its sigma near the prior")
        if name in s["outside_prior"]:
            reasons.append(f"more than {_CONST['DET_PRIOR_Z']:g} prior sigmas from the initial value")
        if name in s.get("input_hardly_varied", ()):
            reasons.append("its input (the temperature) hardly varied: fitted to telemetry noise at best")
        if name in s["not_determined"]:
            return "not determined", reasons
        if name in s["weakly_determined"]:
            return "weakly determined", [f"sigma {ratio:.2f} of its prior (above {_CONST['DET_WEAK_RATIO']:g})"]
        return "determined", []

    def parameters(self):
        """A pandas DataFrame, one row per state: value, sigma, verdict, reasons, diagnostics."""
        import pandas as pd
        s = self.summary
        rows = []
        truth = self.truth
        for i, n in enumerate(self.state_names):
            v, why = self.verdict(n)
            row = {"value": self._est[i], "sigma": self._sig[i], "verdict": v, "why": "; ".join(why),
                   "sigma_over_prior": _num(s["sigma_over_prior"][n]), "fwd_bwd_z": _num(s["fwd_bwd_z"][n])}
            if truth is not None:
                row["truth"] = truth[i]
                row["error_sigma"] = _num(s["truth"]["z"][n])
            if self.crb_sigma is not None:
                row["crb_sigma"] = self.crb_sigma[i]
            rows.append(row)
        return pd.DataFrame(rows, index=pd.Index(self.state_names, name="state"))

    # ---- outputs ----------------------------------------------------------------
    def to_json(self) -> str:
        """The text of ``summary.json``, written by host_sim's own writer."""
        return self.json_text

    def to_dict(self) -> dict:
        """``summary.json`` as a dict."""
        return json.loads(self.json_text)

    def __str__(self) -> str:
        return self.text

    def __repr__(self) -> str:
        und = self.not_determined
        rr = self.summary["residual_rms_nT"]
        return (f"<magcal.Result {self.source!r}: model {self.model}, {self.summary['samples']} samples, "
                f"used {self.summary['used']}, residual {_num(rr['raw']):.1f} -> {_num(rr['final']):.1f} nT, "
                f"converged {self.converged}, not determined: {', '.join(und) if und else 'none'}>")

    def _repr_html_(self) -> str:  # notebooks
        import html
        return f"<pre>{html.escape(self.text)}</pre>"


def _rows_of(text: str, tmp: str, source: str) -> str:
    """The reader's messages about the temporary file, in rows of the data."""
    text = re.sub(re.escape(tmp) + r":(\d+): ", lambda m: f"row {int(m.group(1)) - 2}: ", text)
    text = text.replace(tmp, source).replace("; line skipped", "")
    return text


def _num(v: Any) -> float:
    return float("nan") if v is None else float(v)


def _result(raw: dict, source: str, first_line: int | None = None) -> Result:
    import pandas as pd
    summary = json.loads(raw["json"])
    names = list(raw["state_names"])
    m = len(names)
    pts = raw["points"]
    n = len(pts["t_s"]) // 8
    frame = {}
    for key in ("t_s", "href_nT", "raw_nT", "online_nT", "final_nT", "norm_innovation", "bcal_norm_nT",
                "href_sigma_nT", "temp_C", "aux1", "aux2", "base_nT"):
        frame[key] = np.frombuffer(pts[key], dtype=np.float64)
    for key in ("status", "measured", "valid", "flagged", "line"):
        frame[key] = np.frombuffer(pts[key], dtype=np.int32)
    b = np.frombuffer(pts["b_nT"], dtype=np.float64).reshape(n, 3)
    u = np.frombuffer(pts["duty"], dtype=np.float64).reshape(n, 3)
    from ._filter import Status
    res = pd.DataFrame(frame)
    uniq, inv = np.unique(res["status"].to_numpy(), return_inverse=True)
    res["status"] = pd.Categorical.from_codes(inv.reshape(-1), [Status.name_of(int(c)) for c in uniq])
    for key in ("measured", "valid", "flagged"):
        res[key] = res[key].astype(bool)
    res["used"] = res["status"] == "OK"
    for i, ax in enumerate("xyz"):
        res[f"b{ax}_nT"] = b[:, i]
    for i, ax in enumerate("xyz"):
        res[f"u{ax}"] = u[:, i]
    est = None
    if raw["estimates_csv"] is not None:
        est = pd.read_csv(io.BytesIO(raw["estimates_csv"]))
    if first_line is not None:  # a DataFrame: row positions instead of file lines
        res["line"] -= first_line
        if est is not None:
            est["line"] -= first_line
        res = res.rename(columns={"line": "row"})
        if est is not None:
            est = est.rename(columns={"line": "row"})
    values, sigmas = [], []
    for name in names:
        v, s = _state(summary, name)
        values.append(v)
        sigmas.append(s)
    crb = np.array(raw["crb_sigma"], dtype=float) if raw["crb_sigma"] else None
    return Result(summary=summary, json_text=raw["json"], text=raw["text"], model=int(summary["model"]),
                  lag=int(summary["lag"]), state_names=names,
                  covariance=np.array(raw["cov"], dtype=float).reshape(m, m),
                  backward_covariance=np.array(raw["bwd_cov"], dtype=float).reshape(m, m),
                  residuals=res, estimates=est, config=raw["config"], crb_sigma=crb,
                  messages=raw["messages"], source=source, have_duty=bool(raw["have_duty"]),
                  _est=np.array(values), _sig=np.array(sigmas))


_D_ORDER = ["D11", "D22", "D33", "D12", "D13", "D23"]


# The term states (issue 14): name -> (term, key of summary["terms"]["states"][term]).
_TERM_OF = {**{f"cb_{a}": "temp_bias" for a in "xyz"}, **{f"cD{i}{i}": "temp_scale" for i in "123"},
            **{f"G1_{a}": "aux1" for a in "xyz"}, **{f"G2_{a}": "aux2" for a in "xyz"}}


# The misalignment states (issue 15), rad, in summary["misalignment"]["states"].
_MISALIGN_STATES = ("m_x", "m_y", "m_z")


def _state(summary: dict, name: str) -> tuple[float, float]:
    if name in _MISALIGN_STATES:
        st = summary["misalignment"]["states"][name]
        return _num(st["value"]), _num(st["sigma"])
    if name in _TERM_OF:
        st = summary["terms"]["states"][_TERM_OF[name]][name]
        return _num(st["value"]), _num(st["sigma"])
    if name.startswith("b_"):
        i = "xyz".index(name[2])
        return _num(summary["bias_nT"][i]), _num(summary["bias_sigma_nT"][i])
    if name.startswith("D"):
        i = _D_ORDER.index(name)
        return _num(summary["D"][i]), _num(summary["D_sigma"][i])
    r, c = int(name[1]) - 1, int(name[2]) - 1
    return _num(summary["K_nT"][r][c]), _num(summary["K_sigma_nT"][r][c])


def calibrate(data: Any, model: int | str | None = None, lag: int | None = None, *,
              args: Sequence[str] = (), name: str | None = None, per_sample: bool = True,
              **options: Any) -> Result:
    """Run host_sim's replay engine on a log and return what it found.

    Parameters
    ----------
    data
        A path to a CSV log (read by host_sim's own reader, exactly as
        ``host_sim replay LOG``), or a pandas DataFrame, a mapping of column
        name to array, or a numpy structured array with the log's columns:
        ``t`` (seconds, float) or ``utc`` (ISO 8601 strings or datetime64; a
        datetime64 ``t`` column or a DatetimeIndex counts as ``utc``);
        ``bx, by, bz`` (nT; a mapping may give ``b`` of shape (n, 3)); optional
        ``ux, uy, uz`` (duty in [-1, 1]; or ``duty`` (n, 3)); ``href`` (nT) or
        ``lat, lon, alt`` (deg, deg, km) with ``utc`` for IGRF-14; optional
        ``href_sigma_nT``. NaN in ``bx, by, bz`` or a duty is a missing sample,
        as in a CSV file; a missing column, a non-numeric column, a column of
        another length, NaN in the time or the reference, time not increasing
        raise ``TypeError``/``ValueError`` naming the column (and row).
    model, lag
        ``--model`` (9, 12, 18 or "auto") and ``--lag`` (0 or 1); None leaves
        them to ``args``/``options`` files or host_sim's defaults (automatic
        model: 18 if the duties vary, else 9; lag 0).
    args
        Further ``host_sim replay`` command-line strings, read first (e.g.
        ``["--options", "examples/skcube/replay.opts"]``); keyword options
        after them override them, as on the command line.
    name
        For a DataFrame or arrays, the log name written into ``summary.json``
        (default ``"<DataFrame>"``, ``"<dict>"``, ...); a path is written as given.
    per_sample
        Also return the per-sample estimates (``estimates.csv``) as
        ``Result.estimates``.
    **options
        Any other ``host_sim replay`` option by its name with ``_`` for
        ``-``: ``noise``, ``ref_sigma``, ``ref_sigma_rel``, ``process_noise``,
        ``bias_rw``, ``d_rw``, ``k_rw``, ``gate``, ``init_sigma``,
        ``sensor_range``, ``max_gap``, ``warm_start``, ``batch``, ``truth``,
        ``options``, ``map``, ``scale``, ``duty_scale``, ``axes``,
        ``duty_axes``, ``ref``; the temperature and auxiliary terms
        ``terms`` (``"auto"``, ``"none"`` or a list such as
        ``["temp_bias", "aux1"]``), ``temp_ref``, ``temp_scale``,
        ``temp_offset``, ``aux_scale``, ``term_sigma``, ``aux_hold`` (columns
        ``temp``, ``aux1``, ``aux2``, or ``map={"temp": "T_board"}``); the
        attitude-aided mode ``attitude`` (``"auto"`` or ``"off"``; columns
        ``qw, qx, qy, qz``, ``att_sigma_deg`` or ``att_sigma_x_deg ...``,
        ``hx, hy, hz``, or ``map={"qw": "q0"}``). Names,
        defaults and checks are those of the C option parser
        (``magcal.replay_help()`` prints its table).

    Returns
    -------
    Result
        ``Result.to_json()`` is the text of ``summary.json``.
    """
    opts: dict[str, Any] = {}
    if model is not None:
        opts["model"] = model
    if lag is not None:
        opts["lag"] = lag
    opts.update(options)
    argv = [str(a) for a in args] + to_args(opts)
    if isinstance(data, (str, os.PathLike)):
        path = os.fspath(data)
        raw = _magcal.replay(argv, path, None, per_sample)
        source = path
        first_line = None
    else:
        parsed = _magcal.parse_options(argv)  # option errors first, with the parser's message
        source = name or f"<{type(data).__name__}>"
        tmp, _ = _write_log(data, parsed["names"])
        try:
            raw = _magcal.replay(argv, tmp, source, per_sample)
        except ValueError as e:
            raise ValueError(_rows_of(str(e), tmp, source)) from None
        finally:
            os.unlink(tmp)
        raw["messages"] = _rows_of(raw["messages"], tmp, source)
        first_line = 2  # the temporary file: line 1 is the header, row 0 is line 2
    for line in raw["messages"].splitlines():
        if "warning" in line:
            warnings.warn(line, stacklevel=2)
    res = _result(raw, source, first_line)
    if res.summary["used"] == 0:
        # host_sim replay writes its outputs and exits with status 6 here
        warnings.warn(f"{source}: no sample was used by the filter (all {res.summary['samples']} rejected); "
                      "nothing is determined", stacklevel=2)
    return res


# help(calibrate) lists the option table of the C code itself.
calibrate.__doc__ = (calibrate.__doc__ or "") + (
    "\n    The options of host_sim replay (its --help, from the C option table;\n"
    "    keyword names are these with '_' for '-')::\n\n"
    + "".join("        " + line + "\n" for line in replay_help().splitlines()))


def _one(job: tuple[Any, dict]) -> Result:
    data, options = job
    return calibrate(data, **options)


def calibrate_many(items: Iterable[Any], workers: int | None = None, *, errors: str = "raise",
                   **options: Any) -> list[Any]:
    """calibrate() over many logs in parallel processes, results in input order.

    Parameters
    ----------
    items
        Paths, DataFrames or mappings, each as for :func:`calibrate`; or
        ``(data, dict_of_options)`` pairs whose options are added to the
        common ones.
    workers
        Number of processes (default: the CPUs of this machine). ``workers=1``
        runs in this process.
    errors
        ``"raise"`` re-raises the first failure; ``"return"`` puts the
        exception object in place of that log's result.
    **options
        Options for every log, as for :func:`calibrate`.
    """
    jobs = []
    for it in items:
        if isinstance(it, tuple) and len(it) == 2 and isinstance(it[1], dict):
            jobs.append((it[0], {**options, **it[1]}))
        else:
            jobs.append((it, dict(options)))
    if errors not in ("raise", "return"):
        raise ValueError("errors must be 'raise' or 'return'")
    if workers is None:
        workers = os.cpu_count() or 1
    if workers <= 1 or len(jobs) <= 1:
        out = []
        for j in jobs:
            try:
                out.append(_one(j))
            except Exception as e:  # noqa: BLE001 - reported per log
                if errors == "raise":
                    raise
                out.append(e)
        return out
    import concurrent.futures as cf
    import multiprocessing as mp
    ctx = mp.get_context("spawn")  # no fork of a process that may hold threads (matplotlib, BLAS)
    with cf.ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool:
        futures = [pool.submit(_one, j) for j in jobs]
        out = []
        for f in futures:
            try:
                out.append(f.result())
            except Exception as e:  # noqa: BLE001
                if errors == "raise":
                    for g in futures:
                        g.cancel()
                    raise
                out.append(e)
        return out
