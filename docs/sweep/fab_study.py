"""Figure and numbers of the README's yield study II (four sweeps of the same disks).

    tools/netns_run.sh .venv/bin/mrig-sim sweep docs/sweep/fab_open.yaml --out /tmp/fab_open
    (the same for fab_balanced.yaml, fab_trim10mv.yaml and fab_whole_angle.yaml)
    .venv/bin/python docs/sweep/fab_study.py /tmp/fab_open /tmp/fab_balanced \
        /tmp/fab_trim10mv /tmp/fab_whole_angle --out docs/images/sweep_fab_balance.png

Prints, per case, yields with their 95 % Wilson intervals: ``lock-in < 0.01 rad/s`` (the
analytic first-order lock-in, the SPEC's limit; under whole_angle the closed loop's law),
``not locked at 1 rad/s`` (simulated: mean rate output >= half the true rate, i.e.
scale_factor_error_ppm >= -5e5; a locked pattern reads -1e6 ppm), ``|drift| <= 10 deg/h, not
locked`` (simulated; a locked pattern reads 0 both ways, so its drift says nothing) and
quantiles of the lock-in rate.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib
import matplotlib.ticker
import numpy as np
import pyarrow.parquet as pq

from mrig_sim.sweep.report import wilson_interval

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

LABELS = ("no balancing", "balanced (model trims)", "balanced, ±10 mV trim error",
          "balanced, whole_angle")
LOCK_IN_LIMIT = 0.01          # rad/s, the spec
UNLOCKED_SF_PPM = -5e5        # measured rate >= 0.5 x true rate at 1 rad/s
DRIFT_LIMIT_DEG_H = 10.0      # the SPECs' drift limit


def load(path: Path) -> dict[str, np.ndarray]:
    table = pq.read_table(path / "results.parquet")
    return {name: np.array(table.column(name).to_pylist(), dtype=object if name in
                           ("status", "message") else float) for name in table.column_names}


def yields(d: dict[str, np.ndarray]) -> dict[str, tuple[int, int, float, float]]:
    ok = d["status"] == "ok"
    lock = np.nan_to_num(d["lock_in_rate_rad_s"], nan=np.inf)
    sf = np.nan_to_num(d["scale_factor_error_ppm"], nan=-np.inf)
    drift = np.abs(np.nan_to_num(d["drift_deg_h"], nan=np.inf)) <= DRIFT_LIMIT_DEG_H
    free = ok & (sf >= UNLOCKED_SF_PPM)
    out = {}
    for name, mask in (("lock-in < 0.01 rad/s", ok & (lock <= LOCK_IN_LIMIT)),
                       ("not locked at 1 rad/s", free),
                       ("|drift|<=10 deg/h, not locked", free & drift),
                       ("lock-in and drift", ok & (lock <= LOCK_IN_LIMIT) & free & drift)):
        n = int(mask.sum())
        lo, hi = wilson_interval(n, mask.size)
        out[name] = (n, int(mask.size), lo, hi)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs=4, type=Path,
                    help="sweep outputs: open, balanced, trim error, whole_angle")
    ap.add_argument("--out", type=Path, default=Path("docs/images/sweep_fab_balance.png"))
    args = ap.parse_args()
    data = [load(p) for p in args.dirs]
    full = data[0]
    n = min(d["run"].size for d in data)      # runs 0..n-1 are the same disks in each sweep
    data = [{k: v[:n] for k, v in d.items()} for d in data]
    if full["run"].size > n:
        print(f"{LABELS[0]}, all {full['run'].size} runs:")
        for spec, (k, total, lo, hi) in yields(full).items():
            print(f"  yield {spec:30s} {k / total:.4f} ({k} / {total}; 95 % CI {lo:.4f}-{hi:.4f})")
        print(f"paired comparison on runs 0..{n - 1} (the same disks in the four sweeps):")
    for label, d in zip(LABELS, data, strict=True):
        print(f"{label}: {d['run'].size} runs, status "
              + ", ".join(f"{s} {int((d['status'] == s).sum())}" for s in sorted(set(d["status"]))))
        for spec, (n, total, lo, hi) in yields(d).items():
            print(f"  yield {spec:30s} {n / total:.4f} ({n} / {total}; 95 % CI {lo:.4f}-{hi:.4f})")
        q = np.nanquantile(d["lock_in_rate_rad_s"], [0.01, 0.5, 0.99])
        print(f"  lock-in rad/s: p1 {q[0]:.4g}  p50 {q[1]:.4g}  p99 {q[2]:.4g}")
        if "drift_amplitude_after_rad_s" in d:
            t = np.abs(np.stack([d[f"trim_voltage_{g}"] for g in range(4)]))
            a = d["drift_amplitude_after_rad_s"]
            print(f"  |trim| V: p50 {np.nanmedian(t):.4g}  max {np.nanmax(t):.4g};  first-harmonic "
                  f"|F| after: p50 {np.nanmedian(a):.3g}  max {np.nanmax(a):.3g} rad/s;  split "
                  f"after p50 {np.nanmedian(d['split_after_hz']):.3g} Hz")
        ratio = 1.0 + d["scale_factor_error_ppm"] / 1e6
        print(f"  measured / true rate at 1 rad/s: p50 {np.nanmedian(ratio):.3f}, fraction < 0.5: "
              f"{np.mean(np.nan_to_num(ratio, nan=0.0) < 0.5):.3f}")

        q = np.nanquantile(d["drift_deg_h"], [0.05, 0.5, 0.95])
        print(f"  drift deg/h: p5 {q[0]:.4g}  p50 {q[1]:.4g}  p95 {q[2]:.4g}")

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    colors = ("tab:red", "tab:blue", "tab:green", "tab:purple")
    defect = np.maximum.reduce([data[0]["defects.density_amplitude"],
                                data[0]["defects.stiffness_amplitude"] / 11.0,
                                data[0]["defects.gap_amplitude"]])
    for label, d, c in zip(LABELS, data, colors, strict=True):
        lock = np.sort(d["lock_in_rate_rad_s"][np.isfinite(d["lock_in_rate_rad_s"])])
        ax[0].step(lock, np.arange(1, lock.size + 1) / d["run"].size, where="post", color=c,
                   label=label)
        ax[1].loglog(defect, d["lock_in_rate_rad_s"], ".", ms=3, color=c, label=label)
        ratio = 1.0 + d["scale_factor_error_ppm"] / 1e6
        ax[2].hist(ratio[np.isfinite(ratio)], bins=np.linspace(-0.1, 1.3, 57), histtype="step",
                   color=c, label=label)
    ax[0].axvline(LOCK_IN_LIMIT, color="k", ls="--", lw=1, label="spec 0.01 rad/s")
    ax[0].set_xscale("log")
    ax[0].set_xlabel("lock-in rate [rad/s] (analytic, first order)")
    ax[0].set_ylabel("fraction of disks with lock-in below x")
    ax[0].legend(fontsize=8)
    ax[1].axhline(LOCK_IN_LIMIT, color="k", ls="--", lw=1)
    ax[1].xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax[1].set_xlabel("largest defect: max(δρ, δE/11, g)")
    ax[1].set_ylabel("lock-in rate [rad/s]")
    ax[2].axvline(0.5, color="k", ls="--", lw=1, label="locked below 0.5")
    ax[2].set_xlabel("measured / true rate at 1 rad/s (2 s, simulated)")
    ax[2].set_ylabel("disks")
    ax[2].legend(fontsize=8)
    fig.suptitle(f"{data[0]['run'].size} as-fabricated disks (δρ, δE, g ~ lognormal 1e-5..1e-4, "
                 "1/Q mismatch ~ lognormal, median 1e-3)")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
