"""The paper's beam experiments end to end (``pdjax reproduce``): calibrated predictions of
Tables 3–4 beside the measurements and the paper's own model, the accuracy metric, the
trends, a CSV and the figures (Figs. 17–20, damping per mode, parity).

Every predicted ζ carries its one-sigma uncertainty from the calibration (``zeta_std``: the
closure's Laplace covariance propagated by the delta method, ``calibration.delta_std``), in
the table, the CSV (``zeta_pdjax_std``) and as error bars on the damping and parity figures,
beside the leave-one-out predictions where the calibration record has them.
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


def _evaluate(theta, beam, bands, freqs, diameter, packing):
    """ζ of modes 1–5 under the closure of unconstrained parameters ``theta``
    (``calibration.from_unconstrained``) and, as auxiliary output, the natural frequencies,
    the accelerance at point #1 and the mechanisms' mean dissipated power for one
    configuration (the calibrated linearised route). The beam and bands must be concrete
    (``modal_system`` checks positions against the length): ``predictions`` compiles it with
    them as constants."""
    s = calibration.SETTINGS
    kwargs = {"force_rms": s["force_rms_n"], "band_hz": s["band_hz"], "iterations": s["iterations"]}
    closure = calibration.from_unconstrained(theta)
    sys_ = calibration.system(closure, beam, ParticleBed(TUNGSTEN_CARBIDE, diameter, packing))
    frf, power = linear_response(sys_, freqs, **kwargs)  # one solve for both
    frf = frf[0]
    fz = [half_power_fit(freqs, frf, a, b) for a, b in zip(*bands)]
    return jnp.stack([z for _, z in fz]), (jnp.stack([f for f, _ in fz]), frf, power)


def predictions(closure=None, keys=KEYS, progress=None, covariance=None):
    """Calibrated predictions for ``keys`` [(d_mm, Θ)]: {key: dict(frequency_hz, zeta, zeta_std,
    frf, power)} plus the lines ``freqs`` (Hz) and the empty beam's accelerance ``empty``.

    ``zeta_std`` is the one-sigma uncertainty of ``zeta`` from the closure's Laplace
    ``covariance`` of its unconstrained parameters (default: the shipped record's), by the
    delta method (``calibration.delta_std``); ``closure`` defaults to the shipped one."""
    closure = calibration.load() if closure is None else closure
    theta = calibration.to_unconstrained(closure)
    covariance = jnp.asarray(calibration.shipped_covariance()[1] if covariance is None else covariance, jnp.float64)
    beam = paper_beam()
    bands = calibration.beam_bands(beam)
    freqs = lines(bands, calibration.SETTINGS["resolution_hz"])
    out = {}

    def evaluate_with_std(t, cov, f, d, p):  # one compilation for every configuration
        return calibration.delta_std(lambda th: _evaluate(th, beam, bands, f, d, p), t, cov, has_aux=True)

    evaluate = eqx.filter_jit(evaluate_with_std)
    for i, key in enumerate(keys):
        if progress is not None:
            progress(f"[{i + 1}/{len(keys)}] {key[0]} mm, packing {key[1]:.0%}")
        z, z_std, (f, frf, power) = evaluate(theta, covariance, freqs, jnp.asarray(key[0] * 1e-3),
                                             jnp.asarray(key[1]))
        out[key] = {"frequency_hz": np.asarray(f), "zeta": np.asarray(z), "zeta_std": np.asarray(z_std),
                    "frf": np.asarray(frf), "power": {k: float(v) for k, v in power.items()}}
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
             "(experiment; paper's model; pdjax and its one-sigma uncertainty; pdjax leave-one-out)"]
    for key in pred:
        d, p = key
        rows = [("experiment", measured.get(key)), ("paper", theory.get(key)), ("pdjax", list(pred[key]["zeta"])),
                ("pdjax ± 1σ", list(pred[key]["zeta_std"])), ("pdjax LOO", loo.get(key))]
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


def _route():
    """The route and test level of every calibrated prediction, for figure titles."""
    return f"linear route, {calibration.SETTINGS['force_rms_n']:g} N RMS"


def _log_bars(zeta, std):
    """Asymmetric error bars of ``zeta`` ± ``std`` kept above zero on a log axis."""
    zeta, std = np.asarray(zeta, dtype=float), np.asarray(std, dtype=float)
    return np.stack([np.minimum(std, 0.95 * zeta), std])


def damping_figure(pred, measured, theory, loo=None):
    """ζ against mode, one panel per configuration: the experiment, the paper's model, pdjax's
    prediction with its one-sigma uncertainty (``zeta_std``, error bars) and, where given, the
    leave-one-out prediction ``loo`` {key: [ζ1..ζ5]}. **Returns** the ``Figure``."""
    from matplotlib.figure import Figure

    loo = loo or {}
    fig = Figure(figsize=(10, 8.6))  # laid out by hand: a constrained layout of nine log axes costs ~0.5 s
    axes = fig.subplots(3, 3, sharex=True, sharey=True,
                        gridspec_kw={"left": 0.07, "right": 0.985, "bottom": 0.1, "top": 0.92, "hspace": 0.25,
                                     "wspace": 0.06})
    modes = np.arange(1, 6)
    for i, d in enumerate(DIAMETERS_MM):
        for j, p in enumerate(PACKINGS):
            ax = axes[i, j]
            key = (d, p)
            ax.set_yscale("log")
            if key in measured:
                ax.plot(modes, measured[key], "ko", label="experiment", zorder=4)
            ax.plot(modes, theory[key], "s--", color="C0", mfc="none", label="paper's model")
            ax.errorbar(modes, pred[key]["zeta"], yerr=_log_bars(pred[key]["zeta"], pred[key]["zeta_std"]),
                        fmt="^-", color="C1", capsize=2, elinewidth=0.8, label="pdjax ± 1σ (calibration)")
            if key in loo:
                ax.plot(modes, loo[key], "v", color="C2", mfc="none", label="pdjax leave-one-out")
            ax.set_title(f"{d} mm, {p:.0%}" + ("" if key in measured else " (exp. withheld)"), fontsize=9)
            ax.grid(True, which="both", alpha=0.2)
            if i == 2:
                ax.set_xlabel("mode")
            if j == 0:
                ax.set_ylabel("ζ")
    handles = {}
    for ax in axes.flat:  # every kind once, whichever panels carry it
        for h, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, h)
    fig.legend(handles.values(), handles.keys(), loc="lower center", bbox_to_anchor=(0.5, 0.005),
               ncols=len(handles), fontsize=8, frameon=False)  # below the axes, off the data
    fig.suptitle(f"Damping ratio per mode at point #1, tungsten carbide ({_route()})")
    return fig


def parity_figure(pred, measured, theory, loo=None):
    """Predicted against measured ζ on the visible Table-4 values: colour by mode, marker by
    particle size; pdjax's predictions filled, with their one-sigma uncertainty (``zeta_std``,
    error bars), the leave-one-out predictions ``loo`` {key: [ζ1..ζ5]} hollow where given, the
    paper's model grey; the accuracy metric (mean |log10(ζ/ζ_exp)|, ``paper.score``) of each
    written on the plot. **Returns** the ``Figure``."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    loo = loo or {}
    keys = [k for k in pred if k in measured]
    sizes = sorted({k[0] for k in keys})
    marker = dict(zip(sizes, "osD^v<>"))
    fig = Figure(figsize=(8.4, 5.6), layout="constrained")
    ax = fig.add_subplot()
    values = []
    for d in sizes:
        group = [k for k in keys if k[0] == d]
        exp = np.array([measured[k] for k in group])  # (configurations, modes)
        zeta = np.array([pred[k]["zeta"] for k in group])
        std = np.array([pred[k]["zeta_std"] for k in group])
        ax.plot(exp.ravel(), np.array([theory[k] for k in group]).ravel(), marker[d], color="0.6", mfc="none",
                ms=5, ls="none", zorder=1)
        for m in range(exp.shape[1]):
            ax.errorbar(exp[:, m], zeta[:, m], yerr=_log_bars(zeta[:, m], std[:, m]), fmt=marker[d],
                        color=f"C{m}", ms=6, capsize=2, elinewidth=0.8, zorder=3)
            held = [i for i, k in enumerate(group) if k in loo]
            if held:
                ax.plot(exp[held, m], [loo[group[i]][m] for i in held], marker[d], color=f"C{m}", mfc="none", ms=10,
                        mew=1.0, ls="none", zorder=2)
        values += [exp.ravel(), zeta.ravel(), (zeta + std).ravel()]
    values = np.concatenate(values) if values else np.array([1e-3, 0.3])
    lim = [0.6 * float(np.min(values)), 1.6 * float(np.max(values))]
    ax.plot(lim, lim, "k-", lw=0.8)
    for f in (2.0, 0.5):
        ax.plot(lim, [f * x for x in lim], "k:", lw=0.6)
    ax.set(xscale="log", yscale="log", xlim=lim, ylim=lim, xlabel="measured ζ", ylabel="predicted ζ",
           title=f"Parity, visible Table-4 values ({_route()})")
    ax.grid(True, which="both", alpha=0.2)
    metric = [f"pdjax {paper.score({k: list(pred[k]['zeta']) for k in keys})['overall']:.3f}"]
    if any(k in loo for k in keys):
        metric.append(f"leave-one-out {paper.score({k: loo[k] for k in keys if k in loo})['overall']:.3f}")
    metric.append(f"paper's model {paper.score({k: theory[k] for k in keys})['overall']:.3f}")
    ax.text(0.03, 0.97, "mean |log10(ζ/ζ_exp)|\n" + "\n".join(metric), transform=ax.transAxes, va="top",
            fontsize=8, bbox={"fc": "white", "ec": "0.8", "alpha": 0.9})
    handles = [Line2D([], [], color=f"C{m}", lw=3, label=f"mode {m + 1}") for m in range(5)]
    handles += [Line2D([], [], marker=marker[d], color="k", ls="none", label=f"{d} mm") for d in sizes]
    handles.append(Line2D([], [], marker="o", color="k", ls="none", label="filled: pdjax ± 1σ (calibration)"))
    if any(k in loo for k in keys):
        handles.append(Line2D([], [], marker="o", color="k", mfc="none", ms=10, ls="none",
                              label="large hollow: leave-one-out"))
    handles += [Line2D([], [], marker="o", color="0.6", mfc="none", ms=5, ls="none", label="grey: paper's model"),
                Line2D([], [], color="k", lw=0.8, label="equality"),
                Line2D([], [], color="k", ls=":", lw=0.6, label="factor 2")]
    fig.legend(handles=handles, loc="outside right upper", fontsize=8, frameon=False)
    return fig


def _figures(out_dir, pred, freqs, empty_frf, measured, theory, loo=None):
    from pdjax.plot import frf_figure

    paths = [os.path.join(out_dir, name) for name in
             ("fig17_empty_vs_filled.png", "fig18_20_frf_by_size.png", "damping_per_mode.png", "parity.png")]
    best = pred[(0.5, 1.0)]
    frf_figure(freqs, [("empty holes", empty_frf), ("0.5 mm WC, packing 100 %", best["frf"])],
               title=f"Point #1, empty vs filled, {_route()} (cf. paper Fig. 17)",
               resonances_hz=best["frequency_hz"], path=paths[0])
    frf_figure(freqs, [("empty holes", empty_frf)] + [(f"{d} mm WC, packing 100 %", pred[(d, 1.0)]["frf"])
                                                      for d in DIAMETERS_MM],
               title=f"Point #1 by particle size, {_route()} (cf. paper Figs. 18-20)",
               resonances_hz=best["frequency_hz"], path=paths[1])
    io.save_figure(damping_figure(pred, measured, theory, loo), paths[2])
    io.save_figure(parity_figure(pred, measured, theory, loo), paths[3])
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
    pred, freqs, empty_frf = predictions(closure, progress=say, covariance=record["covariance"])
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
                         value["zeta_std"][m], loo[key][m] if key in loo else math.nan, mass])
    rows = np.array(rows, dtype=float)
    config = {"closure": record["closure"], "settings": calibration.SETTINGS, "recalibrated": recalibrate}
    header = ["diameter_mm", "packing", "mode", "frequency_hz", "zeta_experiment", "zeta_paper", "zeta_pdjax",
              "zeta_pdjax_std", "zeta_pdjax_loo", "particle_mass_kg"]
    io.write_csv(os.path.join(out_dir, "table4.csv"), header, rows.T)
    io.write_provenance(out_dir, config)
    figures = _figures(out_dir, pred, freqs, empty_frf, measured, theory, loo)
    summary = {"score": ours, "paper_score": theirs, "trends": found, "closure": record["closure"],
               "std": record.get("std"), "leave_one_out_score": record.get("leave_one_out", {}).get("score"),
               "figures": figures, "seconds": time.time() - clock, **io.provenance(config)}
    io.write_json(os.path.join(out_dir, "summary.json"), summary)
    print(f"\nwrote {out_dir}/table4.csv, summary.json and {len(figures)} figures in {summary['seconds']:.0f} s",
          file=stream)
    return summary
