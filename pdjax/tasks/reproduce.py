"""The paper's beam experiments end to end (``pdjax reproduce``): calibrated predictions of
Tables 3–4 beside the measurements and the paper's own model, the accuracy metric, the
trends, a CSV and the figures (Figs. 17–20, damping per mode, parity).
"""

import math
import os
import subprocess
import sys
import time

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from pdjax import io, paper
from pdjax.bed.material import TUNGSTEN_CARBIDE
from pdjax.bed.packing import ParticleBed, particle_mass
from pdjax.model.bands import lines
from pdjax.model.frf import half_power_fit
from pdjax.model.linear import linear_frf, linear_response
from pdjax.paper.specimens import paper_beam
from pdjax.tasks import calibration

DIAMETERS_MM, PACKINGS, KEYS = paper.DIAMETERS_MM, paper.PACKINGS, paper.KEYS


def _evaluate(closure, beam, bands, freqs, diameter, packing):
    """ζ of modes 1–5, natural frequencies, accelerance at point #1 and the mechanisms'
    mean dissipated power for one configuration (the calibrated linearised route). The beam
    and bands must be concrete (``modal_system`` checks positions against the length):
    ``predictions`` compiles it with them as constants."""
    s = calibration.SETTINGS
    kwargs = {"force_rms": s["force_rms_n"], "band_hz": s["band_hz"], "iterations": s["iterations"]}
    sys_ = calibration.system(closure, beam, ParticleBed(TUNGSTEN_CARBIDE, diameter, packing))
    frf, power = linear_response(sys_, freqs, **kwargs)  # one solve for both
    frf = frf[0]
    fz = [half_power_fit(freqs, frf, a, b) for a, b in zip(*bands)]
    return jnp.stack([f for f, _ in fz]), jnp.stack([z for _, z in fz]), frf, power


def predictions(closure=None, keys=KEYS, progress=None):
    """Calibrated predictions for ``keys`` [(d_mm, Θ)]: {key: dict(frequency_hz, zeta, frf,
    power)} plus the lines ``freqs`` (Hz) and the empty beam's accelerance ``empty``."""
    closure = calibration.load() if closure is None else closure
    beam = paper_beam()
    bands = calibration.beam_bands(beam)
    freqs = lines(bands, calibration.SETTINGS["resolution_hz"])
    out = {}
    evaluate = eqx.filter_jit(lambda c, f, d, p: _evaluate(c, beam, bands, f, d, p))  # one compilation
    for i, key in enumerate(keys):
        if progress is not None:
            progress(f"[{i + 1}/{len(keys)}] {key[0]} mm, packing {key[1]:.0%}")
        f, z, frf, power = evaluate(closure, freqs, jnp.asarray(key[0] * 1e-3), jnp.asarray(key[1]))
        out[key] = {"frequency_hz": np.asarray(f), "zeta": np.asarray(z), "frf": np.asarray(frf),
                    "power": {k: float(v) for k, v in power.items()}}
    empty = calibration.system(closure, beam, None)
    s = calibration.SETTINGS
    empty_frf = linear_frf(empty, freqs, force_rms=s["force_rms_n"], band_hz=s["band_hz"])[0]
    return out, np.asarray(freqs), np.asarray(empty_frf)


def trends(pred):
    """The paper's three findings, measured on the predictions ``pred`` ({key: {"zeta", "power"}}).

    **Returns** {"size": mean log10 ζ per diameter (grows with size?), "mode5_max":
    fraction of configurations whose fifth mode is damped most, "shear_fraction":
    shear's share of the particles' dissipation at each (d, Θ)}.
    """
    size = {d: float(np.mean([np.log10(pred[k]["zeta"]).mean() for k in pred if k[0] == d]))
            for d in sorted({k[0] for k in pred})}
    mode5 = float(np.mean([np.argmax(pred[k]["zeta"]) == 4 for k in pred]))
    shear = {f"{k[0]} mm, {k[1]:.0%}": pred[k]["power"]["shear"] / (pred[k]["power"]["shear"]
                                                                    + pred[k]["power"]["impact"]) for k in pred}
    return {"size": size, "grows_with_size": bool(all(np.diff(list(size.values())) > 0)), "mode5_max": mode5,
            "shear_fraction": shear}


def _table(pred, measured, theory, loo):
    lines = ["Table 4: damping ratio at measurement point #1, modes 1-5 "
             "(experiment; paper's model; pdjax; pdjax leave-one-out)"]
    for key in pred:
        d, p = key
        rows = [("experiment", measured.get(key)), ("paper", theory.get(key)), ("pdjax", list(pred[key]["zeta"])),
                ("pdjax LOO", loo.get(key))]
        for j, (label, values) in enumerate(rows):
            head = f"{d:>4} mm {p:>5.0%}" if j == 0 else " " * 13
            text = "  ".join(f"{v:8.5f}" for v in values) if values is not None else "  (withheld)" \
                if label == "experiment" else "  -"
            lines.append(f"{head}  {label:<11}{text}")
    return "\n".join(lines)


def _metric_lines(pred, loo):
    ours = paper.score({k: list(v["zeta"]) for k, v in pred.items()})
    theirs = paper.score(paper.table4("theory"))
    rows = [("paper's model", theirs), ("pdjax", ours)]
    if loo:
        rows.append(("pdjax leave-one-out", paper.score(loo)))
    sizes = sorted(ours["by_diameter"])
    head = "metric mean|log10(zeta/zeta_exp)|  " + "  ".join(f"{d} mm" for d in sizes) + "  visible"
    out = [head]
    for label, sc in rows:
        out.append(f"{label:<34}" + "  ".join(f"{sc['by_diameter'][d]:6.3f}" for d in sizes)
                   + f"  {sc['overall']:7.3f}")
    return out, ours, theirs


def _figures(out_dir, pred, freqs, empty_frf, measured, theory):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def db(h):
        return 20.0 * np.log10(np.abs(h))

    paths = []
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(freqs, db(empty_frf), lw=0.8, label="empty holes")
    ax.plot(freqs, db(pred[(0.5, 1.0)]["frf"]), lw=0.8, label="0.5 mm WC, packing 100 %")
    ax.set(xlabel="frequency (Hz)", ylabel="accelerance (dB re 1 m/s²/N)",
           title="Point #1, empty vs filled (cf. paper Fig. 17)")
    ax.legend()
    paths.append(os.path.join(out_dir, "fig17_empty_vs_filled.png"))
    io.save_figure(fig, paths[-1])
    plt.close(fig)

    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, d in zip(axes, DIAMETERS_MM):
        ax.plot(freqs, db(empty_frf), lw=0.6, color="0.6", label="empty holes")
        ax.plot(freqs, db(pred[(d, 1.0)]["frf"]), lw=0.8, label=f"{d} mm, packing 100 % (pdjax)")
        ax.set(ylabel="dB")
        ax.legend(loc="lower right", fontsize=8)
    axes[-1].set(xlabel="frequency (Hz)")
    axes[0].set_title("Predicted accelerance at point #1 by particle size (cf. paper Figs. 18-20)")
    paths.append(os.path.join(out_dir, "fig18_20_frf_by_size.png"))
    io.save_figure(fig, paths[-1])
    plt.close(fig)

    fig, axes = plt.subplots(3, 3, figsize=(10, 8), sharex=True, sharey=True)
    modes = np.arange(1, 6)
    for i, d in enumerate(DIAMETERS_MM):
        for j, p in enumerate(PACKINGS):
            ax = axes[i, j]
            key = (d, p)
            if key in measured:
                ax.semilogy(modes, measured[key], "ko", label="experiment")
            ax.semilogy(modes, theory[key], "s--", mfc="none", label="paper's model")
            ax.semilogy(modes, pred[key]["zeta"], "^-", label="pdjax")
            ax.set_title(f"{d} mm, {p:.0%}" + ("" if key in measured else " (exp. withheld)"), fontsize=9)
            if i == 2:
                ax.set_xlabel("mode")
            if j == 0:
                ax.set_ylabel("ζ")
    axes[0, 0].legend(fontsize=7)
    paths.append(os.path.join(out_dir, "damping_per_mode.png"))
    io.save_figure(fig, paths[-1])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5, 5))
    exp = np.concatenate([measured[k] for k in measured])
    ax.loglog(exp, np.concatenate([theory[k] for k in measured]), "s", mfc="none", label="paper's model")
    ax.loglog(exp, np.concatenate([pred[k]["zeta"] for k in measured]), "^", label="pdjax")
    lim = [1e-3, 0.3]
    ax.plot(lim, lim, "k-", lw=0.8)
    for f in (2.0, 0.5):
        ax.plot(lim, [f * x for x in lim], "k:", lw=0.6)
    ax.set(xlim=lim, ylim=lim, xlabel="measured ζ", ylabel="predicted ζ", title="Parity, visible Table-4 values")
    ax.legend()
    paths.append(os.path.join(out_dir, "parity.png"))
    io.save_figure(fig, paths[-1])
    plt.close(fig)
    return paths


def reproduce(out_dir="out/reproduce", recalibrate=False, leave_one_out=False, progress=None, stream=None):
    """Run the whole comparison; write ``out_dir``/{table4.csv, summary.json, *.png}.

    **Arguments:** ``recalibrate`` refits the closure (``calibration.calibrate``) instead of
    loading the shipped one, ``leave_one_out`` also refits it without each configuration;
    ``progress(text)`` receives progress lines; the report is printed to ``stream`` (default
    the ``sys.stdout`` of the call, not of the import). **Returns** the summary dict.
    """
    stream = sys.stdout if stream is None else stream
    clock = time.time()
    say = progress or (lambda text: None)
    record = calibration.record()
    if recalibrate:
        # A fresh process with EQX_ON_ERROR=nan: repeated jitted fits deadlock on equinox's host
        # callbacks otherwise (docs/MODEL.md §13).
        say("calibrating the closure (L-BFGS over the visible Table-4 values) ...")
        path = os.path.join(out_dir, "calibration.json")
        command = [sys.executable, "-m", "pdjax.app.cli", "--no-cache", "calibrate", "--out", path]
        if leave_one_out:
            command.append("--leave-one-out")
        proc = subprocess.Popen(command, env={**os.environ, "EQX_ON_ERROR": "nan"}, stderr=subprocess.PIPE, text=True)
        tail = []
        for line in proc.stderr:
            tail = (tail + [line.rstrip()])[-5:]
            say(line.rstrip())
        if proc.wait() != 0:
            raise RuntimeError("calibration failed: " + (tail[-1] if tail else f"exit status {proc.returncode}"))
        record = calibration.record(path)
        closure = calibration.load(path)
    else:
        closure = calibration.load()
    loo = {tuple(row[:2]): row[2] for row in record.get("leave_one_out", {}).get("predictions", [])}
    pred, freqs, empty_frf = predictions(closure, progress=say)
    measured, theory = paper.table4("experiment"), paper.table4("theory")
    metric_lines, ours, theirs = _metric_lines(pred, loo)
    found = trends(pred)
    print(_table(pred, measured, theory, loo), file=stream)
    print("", *metric_lines, sep="\n", file=stream)
    print("\ntrends: mean log10 zeta by size " + ", ".join(f"{d} mm {v:.2f}" for d, v in found["size"].items())
          + f" (grows with size: {found['grows_with_size']}); fifth mode damped most in "
          f"{found['mode5_max']:.0%} of configurations; shear share of particle dissipation at packing 100 %: "
          + ", ".join(f"{d} mm {found['shear_fraction'][f'{d} mm, 100%']:.0%}" for d in DIAMETERS_MM), file=stream)
    beam = paper_beam()
    rows = []
    for key, value in pred.items():
        mass = sum(float(particle_mass(ParticleBed(TUNGSTEN_CARBIDE, key[0] * 1e-3, key[1]), h))
                   for h in beam.section.holes)
        for m in range(5):
            rows.append([key[0], key[1], m + 1, value["frequency_hz"][m],
                         measured[key][m] if key in measured else math.nan, theory[key][m], value["zeta"][m],
                         loo[key][m] if key in loo else math.nan, mass])
    rows = np.array(rows, dtype=float)
    config = {"closure": record["closure"], "settings": calibration.SETTINGS, "recalibrated": recalibrate}
    header = ["diameter_mm", "packing", "mode", "frequency_hz", "zeta_experiment", "zeta_paper", "zeta_pdjax",
              "zeta_pdjax_loo", "particle_mass_kg"]
    io.write_csv(os.path.join(out_dir, "table4.csv"), header, rows.T)
    io.write_provenance(out_dir, config)
    figures = _figures(out_dir, pred, freqs, empty_frf, measured, theory)
    summary = {"score": ours, "paper_score": theirs, "trends": found, "closure": record["closure"],
               "std": record.get("std"), "leave_one_out_score": record.get("leave_one_out", {}).get("score"),
               "figures": figures, "seconds": time.time() - clock, **io.provenance(config)}
    io.write_json(os.path.join(out_dir, "summary.json"), summary)
    print(f"\nwrote {out_dir}/table4.csv, summary.json and {len(figures)} figures in {summary['seconds']:.0f} s",
          file=stream)
    return summary
