#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Regenerate the seed corpora of test/fuzz/corpus/ (deterministic).

step/: configurations near the defaults (every field byte 0 = keep the
default) and plausible sample sequences, for each model and duty lag; the
input format is that of fz_step_run (fuzz_step.c).
log/: small CSV logs of each documented layout (t or utc time, href or
position reference, with and without duty and sigma columns, the term
inputs, the attitude columns qw..qz with a per-axis or isotropic sigma and
hx..hz), prefixed by the option byte of fz_log_run (fuzz_log.c).
q31/: the fixed-point filter (fz_q31_run, fuzz_q31.c): each model and lag
with the default configuration, generated runs of samples (to convergence),
then every kind of call.
batch/: the batch initialiser (fz_batch_run, fuzz_batch.c): each model and
lag, generated samples, solves with each covariance buffer, get_estimate,
load, the warm start, reset.
"""
import math
import os
import random

HERE = os.path.dirname(os.path.abspath(__file__))
N_CFG_FIELDS = 37 + 9  # real fields (fuzz_step.c build_config), then the nine init_K entries


def terms_config(terms, rng):
    """The terms selector of fuzz_terms.h: 0 (no terms, nothing more read) or
    0x80 | bits, the defaults kept, then the truth (c_b, G1, G2 per axis of
    the enabled terms)."""
    if terms is None:
        return bytes([0])
    out = bytearray([0x80 | terms, 0])
    for _ in range(3):
        for bit in (1, 4, 8):
            if terms & bit:
                out += bytes([rng.randrange(-40, 41) & 0xFF])
    return bytes(out)


def term_inputs(k, rng):
    """temperature (a slow ramp, 0-40 C), then the two channels"""
    return bytes([(k % 160 - 80) & 0xFF, rng.randrange(-64, 65) & 0xFF, rng.randrange(-64, 65) & 0xFF])


def step_seed(model_byte, lag_byte, n_samples, rng, extra=b"", terms=None):
    out = bytearray([model_byte, lag_byte])
    out += bytes(N_CFG_FIELDS)       # keep every default
    out += bytes(3)                  # keep conv_min_used, divergence_rejects, integrity_check
    out += extra                     # further config bytes are consumed first if present
    out += terms_config(terms, rng)
    # truth: bias, K rows, D, start time
    for _ in range(3):
        out += bytes([rng.randrange(256)])   # bias
        out += bytes([rng.randrange(256) for _ in range(3)])  # K row
    out += bytes([rng.randrange(-3, 4) & 0xFF for _ in range(6)])  # D
    out += bytes(8)
    for _ in range(n_samples):
        out += bytes([rng.randrange(0, 180)])   # plausible sample
        out += bytes([9])                       # dt = 1 s
        out += bytes([rng.randrange(256) for _ in range(5)])  # direction, magnitude
        out += bytes([rng.randrange(256) for _ in range(3)])  # duty
        out += bytes([rng.randrange(256) for _ in range(3)])  # noise
        if terms is not None:
            out += term_inputs(_, rng)
    return bytes(out)


def truth(rng):
    """bias, K row (always read), then D, as fz_q31_run / fz_batch_run read them"""
    out = bytearray()
    for _ in range(3):
        out += bytes([rng.randrange(256)])
        out += bytes([rng.randrange(256) for _ in range(3)])
    out += bytes([rng.randrange(-3, 4) & 0xFF for _ in range(6)])
    return out


def q31_seed(model_byte, lag_byte, rng, mutations=b""):
    out = bytearray([model_byte, lag_byte, len(mutations) // 2]) + mutations + bytes([0])
    out += truth(rng) + bytes(2)                       # start time 0
    # generated runs: 1 s spacing to convergence, then a burst 5 ms apart
    out += bytes([241, 255, 130, rng.randrange(256), rng.randrange(256)])
    out += bytes([241, 255, 130, rng.randrange(256), rng.randrange(256)])
    out += bytes([240, 63, 4, rng.randrange(256), rng.randrange(256)])
    for _ in range(20):                                 # plausible samples from the input
        out += bytes([2]) + bytes(rng.randrange(256) for _ in range(11))
    out += bytes([180, 20])                              # a stuck reading, 21 times
    # a raw sample with small counts (|count| < 65536), then corrupted samples of each kind but
    # counts of INT32_MAX / INT32_MIN (finding Q1, docs/reliability.md: crashes/q31/Q1-*)
    out += bytes([160, 3]) + b"".join(bytes([rng.randrange(256), rng.randrange(256), 0, 0, 0, 64, 1])
                                      for _ in range(3)) + bytes([0, 0x40, 0x9C, 0])
    for k in range(2, 12):
        out += bytes([170 + k % 10]) + bytes(rng.randrange(256) for _ in range(12)) + bytes([k, k % 3])
    for code, extra in ((195, 13), (196, 13), (205, 0), (210, 0), (220, 3), (225, 2), (230, 0), (235, 0),
                        (250, 11), (190, 0), (240, 40)):
        out += bytes([code]) + bytes(rng.randrange(256) for _ in range(extra))
    return bytes(out)


def batch_seed(model_byte, lag_byte, rng, opt=0, fields=None, terms=None):
    out = bytearray([model_byte, lag_byte]) + (fields if fields is not None else bytes(17)) + bytes([opt])
    if opt & 2:
        out += bytes([0x2C, 0x01])                                     # min_samples 300
    out += terms_config(terms, rng)
    if terms is not None:
        out += bytes([0])                                              # the spread options kept
    out += truth(rng)
    out += bytes([180, 255, rng.randrange(256), rng.randrange(256)])   # 256 generated samples
    out += bytes([190, 0])                                             # solve, full covariance
    out += bytes([205, 215, 0, 215, 1])                                # estimate, load, load into another model
    for _ in range(10):
        out += bytes([3]) + bytes(rng.randrange(256) for _ in range(11 if terms is None else 14))
    out += bytes([171, 9]) + bytes(rng.randrange(256) for _ in range(12))  # corrupted sample
    out += bytes([191, 1, 5, 192, 2])                                  # solve: short cov, NULL cov
    for _ in range(30):                                                # the warm start
        out += bytes([230, 0]) + bytes(rng.randrange(256) for _ in range(11 if terms is None else 14))
    out += bytes([246, 252, 205, 190, 0])                              # info, reset, estimate, solve (too few)
    return bytes(out)


def write(sub, name, data):
    d = os.path.join(HERE, "corpus", sub)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def main():
    rng = random.Random(20170623)
    for mname, mb in (("m9", 0), ("m12", 100), ("m18", 200)):
        for lname, lb in (("lag0", 0), ("lag1", 130)):
            write("step", f"{mname}_{lname}", step_seed(mb, lb, 80, rng))
    # a sequence with corruptions, resets, loads and apply between samples
    s = bytearray(step_seed(200, 0, 60, rng))
    for code in (185, 190, 202, 210, 220, 226, 231, 233, 240, 250):
        s += bytes([code]) + bytes(rng.randrange(256) for _ in range(40))
    write("step", "m18_mixed_ops", bytes(s))
    # an invalid configuration (gate_nis mutated to 0)
    cfg = bytearray(step_seed(0, 0, 0, rng))
    write("step", "m9_bad_gate", bytes(cfg[:2 + 9]) + bytes([200, 0]) + bytes(cfg[2 + 9:]))

    hdr_t = "# magcal test log\nt,bx,by,bz,ux,uy,uz,href,href_sigma_nT\n"
    rows = []
    for i in range(40):
        rows.append(f"{i * 0.5:.1f},{rng.uniform(-4e4, 4e4):.1f},{rng.uniform(-4e4, 4e4):.1f},"
                    f"{rng.uniform(-4e4, 4e4):.1f},{rng.uniform(-1, 1):.3f},0,-0.5,"
                    f"{rng.uniform(2e4, 5e4):.1f},{'' if i % 3 else 150}\n")
    rows[7] = "3.5,nan,1,2,0,0,0,40000,\n"
    rows[11] = "1.0,1,2,3,0,0,0,40000,0\n"   # time going back
    rows[13] = "x,1,2,3\n"                   # wrong number of fields
    write("log", "t_href_duty", b"\x00" + (hdr_t + "".join(rows)).encode())
    hdr_u = "utc,lat,lon,alt,bx,by,bz\n"
    urows = []
    for i in range(30):
        urows.append(f"2017-06-23T07:{i // 60 + 2:02d}:{i % 60:02d}.500Z,{rng.uniform(-89, 89):.3f},"
                     f"{rng.uniform(-180, 180):.3f},{rng.uniform(400, 700):.1f},"
                     f"{rng.uniform(-4e4, 4e4):.1f},{rng.uniform(-4e4, 4e4):.1f},{rng.uniform(-4e4, 4e4):.1f}\n")
    urows[5] = "2017-13-23T07:02:05Z,0,0,500,1,2,3\n"   # bad utc
    write("log", "utc_position_igrf", bytes([2 | 64]) + (hdr_u + "".join(urows)).encode())
    hdr_m = "T , mag_x, BY,bz ,Href, extra\n"
    mrows = "".join(f"{i},{100 * i},{-200 * i},{300},{45000 + i},zz\n" for i in range(1, 30))
    write("log", "renamed_columns_scaled", bytes([1 | 4 | 8 | 32]) + (hdr_m + mrows).encode())
    write("log", "utc_time_href", bytes([64]) + (
        "utc,bx,by,bz,href\n2020-02-29 23:59:59,1,2,3,30000\n2020-03-01T00:00:00+00:00,1,2,3,30000\n"
        "2020-03-01T00:00:00.25,4,5,6,30000\n").encode())
    write("log", "binary", b"\x00t,bx\x00\x01\x02")
    # href in uT: the filter uses no sample (no verdict may be printed)
    write("log", "href_in_uT", b"\x00" + ("t,bx,by,bz,href\n" + "".join(
        f"{i},{30000 + 100 * i},{-20000 + 50 * i},{10000 - 30 * i},{38.0 + 0.01 * i:.2f}\n" for i in range(60))).encode())

    # fixed-point filter and batch (their own generator: the seeds above stay as they were)
    rng = random.Random(20261217)
    for mname, mb in (("m9", 0), ("m12", 100), ("m18", 200)):
        for lname, lb in (("lag0", 0), ("lag1", 130)):
            write("q31", f"{mname}_{lname}", q31_seed(mb, lb, rng))
            write("batch", f"{mname}_{lname}", batch_seed(mb, lb, rng))
    write("batch", "m18_lagauto_nodrop", batch_seed(200, 210, rng, opt=16))
    write("batch", "m12_min_samples_big", batch_seed(100, 0, rng, opt=2) )
    # an invalid configuration each: q31 lsb 0 (word 0, mutation 0); batch gate_nis 0
    write("q31", "m9_bad_lsb", q31_seed(0, 0, rng, mutations=bytes([0, 0])))
    write("batch", "m9_bad_gate", batch_seed(0, 0, rng, fields=bytes(16) + bytes([200, 0])))

    # the temperature and auxiliary-input terms (fuzz_terms.h; their own
    # generator: the seeds above stay as they were)
    rng = random.Random(20261218)
    for mname, mb, terms in (("m9", 0, 0x0F), ("m12", 100, 0x05), ("m18", 200, 0x0F), ("m18", 200, 0x03)):
        write("step", f"{mname}_terms{terms:x}", step_seed(mb, 0, 120, rng, terms=terms))
        write("batch", f"{mname}_terms{terms:x}", batch_seed(mb, 0, rng, terms=terms))
    hdr_a = "t,bx,by,bz,ux,uy,uz,href,temp,aux1,aux2\n"
    arows = "".join(f"{i},{rng.uniform(-4e4, 4e4):.1f},{rng.uniform(-4e4, 4e4):.1f},{rng.uniform(-4e4, 4e4):.1f},"
                    f"{rng.uniform(-1, 1):.3f},0,0.5,{rng.uniform(2e4, 5e4):.1f},{10 + 0.2 * i:.2f},"
                    f"{'' if i % 7 == 3 else f'{rng.uniform(0, 2):.3f}'},{rng.uniform(-1, 1):.3f}\n" for i in range(60))
    write("log", "terms_temp_aux", b"\x00" + (hdr_a + arows).encode())

    # the attitude columns (issue 15; their own generator: the seeds above
    # stay as they were)
    attitude_seeds(random.Random(20261219))


def quat_rotate(q, h):
    """R(q) h = (w^2 - |v|^2) h + 2 (v.h) v + 2 w v x h (src/magcal_vector.c body_field)"""
    w, x, y, z = q
    vv = x * x + y * y + z * z
    vh = x * h[0] + y * h[1] + z * h[2]
    c = (y * h[2] - z * h[1], z * h[0] - x * h[2], x * h[1] - y * h[0])
    v = (x, y, z)
    return [(w * w - vv) * h[i] + 2 * vh * v[i] + 2 * w * c[i] for i in range(3)]


def attitude_rows(rng, n, sigma_cols, duty):
    """Rows of a tumbling body in a slowly turning field: the reading is
    R(q) H + bias (+ K u) + noise, as the vector model has it; a few rows
    without an attitude (an empty cell, a nan) and a few bad lines (an
    absurd sigma, text in q, a quaternion component beyond 10)."""
    bias = (1200.0, -800.0, 2500.0)
    h0 = [rng.uniform(-1, 1) for _ in range(3)]
    rows = []
    for i in range(n):
        a = 0.05 * i
        axis = (0.6, -0.48, 0.64)
        s_, c_ = math.sin(a / 2), math.cos(a / 2)
        q = (c_, s_ * axis[0], s_ * axis[1], s_ * axis[2])
        mag = 30000.0 + 15000.0 * math.sin(0.01 * i)
        hd = [h0[0] + 0.002 * i, h0[1], h0[2] - 0.001 * i]
        hn = math.sqrt(sum(v * v for v in hd))
        h = [mag * v / hn for v in hd]
        u = [rng.uniform(-1, 1) if duty else 0.0 for _ in range(3)]
        b = [v + bias[k] + 900.0 * u[k] + rng.gauss(0.0, 100.0) for k, v in enumerate(quat_rotate(q, h))]
        sig = [f"{rng.uniform(0.01, 0.2):.3f}" for _ in range(sigma_cols)]
        qs = [f"{v:.6f}" for v in q]
        hs = [f"{v:.1f}" for v in h]
        if i % 9 == 4:
            qs[0] = ""            # no attitude for this sample
        if i % 13 == 6:
            hs[2] = "nan"
        if i == 17:
            sig[0] = "200"        # absurd sigma: a bad line
        if i == 23:
            qs[1] = "q"           # text: a bad line
        if i == 29:
            qs[3] = "12.5"        # a component beyond 10: a bad line
        cells = [f"{i}", *(f"{v:.1f}" for v in b)]
        if duty:
            cells += [f"{v:.3f}" for v in u]
        cells += [f"{mag:.1f}", *qs, *sig, *hs]
        rows.append(",".join(cells) + "\n")
    return rows


def attitude_seeds(rng):
    per_axis = "att_sigma_x_deg,att_sigma_y_deg,att_sigma_z_deg"
    hdr = "t,bx,by,bz,href,qw,qx,qy,qz," + per_axis + ",hx,hy,hz\n"
    body = hdr + "".join(attitude_rows(rng, 120, 3, False))
    write("log", "attitude_per_axis", b"\x00" + body.encode())
    # the same columns ignored (--attitude off: option bits 64 and 128)
    write("log", "attitude_off", bytes([192]) + body.encode())
    hdr_i = "t,bx,by,bz,ux,uy,uz,href,qw,qx,qy,qz,att_sigma_deg,hx,hy,hz\n"
    write("log", "attitude_isotropic_duty",
          b"\x00" + (hdr_i + "".join(attitude_rows(rng, 150, 1, True))).encode())
    # incomplete attitude columns: refused before any row (HS_LOG_ERR_COLUMN)
    rows = attitude_rows(rng, 10, 3, False)
    write("log", "attitude_no_hz", b"\x00" + (hdr.replace(",hz", "") +
                                              "".join(r.rsplit(",", 1)[0] + "\n" for r in rows)).encode())
    write("log", "attitude_no_sigma", b"\x00" + ("t,bx,by,bz,href,qw,qx,qy,qz,hx,hy,hz\n" + "".join(
        ",".join(r.split(",")[:9] + r.split(",")[12:]) for r in rows)).encode())
    # no hx,hy,hz: H is IGRF-14 at the row's position and time (J2000, and
    # ECEF with option bits 4 and 16); a row without a position is a bad line
    hdr_g = "utc,lat,lon,alt,bx,by,bz,qw,qx,qy,qz,att_sigma_deg\n"
    grows = []
    for i in range(40):
        a = 0.03 * i
        q = (math.cos(a), 0.0, math.sin(a), 0.0)
        pos = "" if i % 11 == 5 else f"{-60 + 3 * i:.2f}"
        grows.append(f"2026-12-17T21:{i // 60:02d}:{i % 60:02d}Z,{pos},{10 + 4.5 * i:.2f},{500 + i:.1f},"
                     f"{rng.uniform(-4e4, 4e4):.1f},{rng.uniform(-4e4, 4e4):.1f},{rng.uniform(-4e4, 4e4):.1f},"
                     f"{q[0]:.6f},{q[1]:.6f},{q[2]:.6f},{q[3]:.6f},0.05\n")
    body = hdr_g + "".join(grows)
    write("log", "attitude_igrf_j2000", b"\x00" + body.encode())
    write("log", "attitude_igrf_ecef", bytes([4 | 16]) + body.encode())


if __name__ == "__main__":
    main()
