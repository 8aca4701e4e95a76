"""LIGGGHTS reference for the vibrated hole segment (issue 10): settle beds, vibrate the wall,
measure dissipation per cycle per metre by two routes, effective mass and wall time.

Usage (from the repository root; runs one LIGGGHTS job at a time, single-threaded, niced):

    PYTHONPATH=. python validation/dem/run_dem.py settle   DIAM_MM THETA
    PYTHONPATH=. python validation/dem/run_dem.py vibrate  DIAM_MM THETA FREQ_HZ GAMMA [--modulus E]
                                                  [--friction MU] [--restitution E]
    PYTHONPATH=. python validation/dem/run_dem.py reanalyse      # redo analysis from out/ series
    PYTHONPATH=. python validation/dem/run_dem.py collect        # -> pdjax/data/dem_segment.json

Work files (restarts, dumps, logs, time series) go to validation/dem/out/ (not committed).
Per-run results are small JSON files in validation/dem/runs/ (not committed); collect gathers
them into the shipped data file.
"""

import hashlib
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "out")
RESULTS = os.path.join(HERE, "runs")
DATA = os.path.join(HERE, "..", "..", "pdjax", "data", "dem_segment.json")
DECKS = ("in.common", "in.settle", "in.vibrate", "cylinder_stl.py")

G = 9.81
RHO = 16300.0
HOLE_RADIUS = 3e-3
NU = 0.25
RESTITUTION = 0.6
FRICTION = 0.4
MODULUS = 5e9  # reduced Young's modulus, Pa (solid WC ~600 GPa; see README)
SEGMENTS = 128  # facets of the cylinder mesh (chord error R(1 - cos(pi/128)) = 0.9 um)
FILL_G = 20.0  # gravity multiple during filling (compacts the bed like the paper's shaking)
PSI_FILL = 0.64  # solid fraction asked of a full hole (the insertion stops when no room is left)


def segment_length(diameter):
    """Periodic length of the segment: six particle diameters, m."""
    return 6.0 * diameter


def timestep(diameter, modulus):
    """~8 % of the Rayleigh time pi r sqrt(rho/G)/(0.1631 nu + 0.8766), s."""
    shear = modulus / (2 * (1 + NU))
    rayleigh = math.pi * 0.5 * diameter * math.sqrt(RHO / shear) / (0.1631 * NU + 0.8766)
    return 0.08 * rayleigh


def tag(diameter_mm, theta):
    return f"d{diameter_mm:g}_t{theta:g}"


def liggghts(deck, variables, log):
    """Run one LIGGGHTS job (niced, one MPI rank); returns wall time in s."""
    cmd = ["nice", "-n", "15", "liggghts", "-echo", "none", "-log", log]
    for k, v in variables.items():
        cmd += ["-var", k, str(v)]
    cmd += ["-in", deck]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=HERE, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    with open(log) as f:
        text = f.read()
    if proc.returncode != 0 or "ERROR" in text:
        tail = [ln for ln in text.splitlines() if "ERROR" in ln] or proc.stdout.splitlines()[-5:]
        raise RuntimeError(f"liggghts failed ({deck}): {' | '.join(tail)}")
    return wall


def stl_path(diameter):
    path = os.path.join(OUT, f"hole_L{segment_length(diameter) * 1e3:g}mm.stl")
    if not os.path.exists(path):
        sys.path.insert(0, HERE)
        from cylinder_stl import cylinder_stl

        with open(path, "w") as f:
            f.write(cylinder_stl(HOLE_RADIUS, segment_length(diameter), SEGMENTS))
    return path


def bed_geometry(dump, diameter):
    """Achieved packing Θ (free-surface height map), solid fraction ψ, mass per metre."""
    rows = np.loadtxt(dump, skiprows=9)
    x, y, z, r, m = rows[:, 1], rows[:, 2], rows[:, 3], rows[:, 4], rows[:, 5]
    length, radius = segment_length(diameter), HOLE_RADIUS
    ny, nx = int(round(2 * radius / diameter)), int(round(length / diameter))
    yb = np.linspace(-radius, radius, ny + 1)
    filled = 0.0
    for i in range(ny):
        yy = np.linspace(yb[i], yb[i + 1], 21)[:-1] + 0.5 * (yb[1] - yb[0]) / 20
        half = np.sqrt(np.maximum(radius**2 - yy**2, 0.0))
        tops = []
        for j in range(nx):
            sel = (y >= yb[i]) & (y < yb[i + 1]) & (x >= j * length / nx) & (x < (j + 1) * length / nx)
            tops.append((z[sel] + r[sel]).max() if sel.any() else -np.inf)
        surface = np.mean([np.clip(t, -half, half) for t in tops], axis=0)
        filled += np.sum(surface + half) * (yy[1] - yy[0])
    theta = filled / (math.pi * radius**2)
    volume = np.sum(4.0 / 3.0 * math.pi * r**3)
    psi = volume / (theta * math.pi * radius**2 * length)
    return {"count": len(x), "theta": float(theta), "psi": float(psi),
            "mass_per_m": float(m.sum() / length), "z_cm": float(np.sum(m * z) / m.sum())}


def settle(diameter_mm, theta, psi_guess=None):
    os.makedirs(OUT, exist_ok=True)
    d = diameter_mm * 1e-3
    length = segment_length(d)
    vp = math.pi / 6 * d**3
    psi = PSI_FILL if theta >= 1.0 else (psi_guess or 0.60)
    count = int(round(psi * theta * math.pi * HOLE_RADIUS**2 * length / vp))
    dt = timestep(d, MODULUS)
    fill_time, settle_time = (0.045 if theta >= 1.0 else 0.02), 0.006
    base = os.path.join(OUT, tag(diameter_mm, theta))
    variables = {"L": length, "R": HOLE_RADIUS, "d": d, "N": count, "E": MODULUS, "nu": NU, "e": RESTITUTION,
                 "mu": FRICTION, "dt": dt, "stl": stl_path(d), "gfill": FILL_G * G, "seed": 49979687, "every": 2000,
                 "fillsteps": int(fill_time / dt), "settlesteps": int(settle_time / dt),
                 "rfile": base + ".restart", "ofile": base + ".dump"}
    wall = liggghts("in.settle", variables, base + "_settle.log")
    geo = bed_geometry(base + ".dump", d)
    geo.update({"requested_count": count, "settle_wall_s": wall, "dt": dt})
    with open(base + "_bed.json", "w") as f:
        json.dump(geo, f, indent=1)
    print(json.dumps(geo))
    return geo


def wall_motion(t, amplitude, omega):
    return (amplitude * np.sin(omega * t), amplitude * omega * np.cos(omega * t),
            -amplitude * omega**2 * np.sin(omega * t))


def analyse(series, dt, nav, step0, amplitude, frequency, mass, length, skip_fraction=0.35):
    """Per-cycle energy balance of the bed from the averaged time series (per metre of hole).

    Dissipation in the steady state = the wall's work on the bed per cycle, by two routes:
    (a) ∫F_w v_w dt with F_w from the mesh force; (b) from the bed's momentum,
    F_w = M dv_cm/dt + M g, so W = [M v_cm v_w] − ∫M v_cm a_w dt + M g [z_w]. The bed's
    energy change per cycle (kinetic + M g z_cm) is reported beside it: a slowly settling
    bed releases potential energy that is dissipated too but is not caused by the cycle.
    """
    step, fz, vz, zc, kt, kr = series.T
    t = (step - step0 - 0.5 * (nav - 1)) * dt  # centre of each averaging window
    omega = 2 * math.pi * frequency
    period = 1.0 / frequency
    _, vw, aw = wall_motion(t, amplitude, omega)
    force = -fz  # wall on bed (fz: bed on mesh)
    energy = kt + kr + mass * G * zc
    cycles = int(math.floor(t[-1] / period))
    first = max(1, int(math.ceil(skip_fraction * cycles)))
    per_a, per_b, per_e, windows = [], [], [], []
    h = dt * nav
    for k in range(first, cycles):
        sel = (t >= k * period) & (t < (k + 1) * period)
        t0, t1 = k * period, (k + 1) * period
        v0, v1 = np.interp(t0, t, vz), np.interp(t1, t, vz)
        zw0, vw0, _ = wall_motion(t0, amplitude, omega)
        zw1, vw1, _ = wall_motion(t1, amplitude, omega)
        per_a.append(np.sum(force[sel] * vw[sel]) * h / length)
        per_b.append((mass * (v1 * vw1 - v0 * vw0) - mass * np.sum(vz[sel] * aw[sel]) * h
                      + mass * G * (zw1 - zw0)) / length)
        per_e.append((np.interp(t1, t, energy) - np.interp(t0, t, energy)) / length)
        windows.append(sel)
    per_a, per_b, per_e = np.array(per_a), np.array(per_b), np.array(per_e)
    steady = np.any(windows, axis=0)
    m_eff = np.sum(force[steady] * aw[steady]) / np.sum(aw[steady] ** 2) / length
    n = len(per_a)

    def se(x):
        return float(x.std(ddof=1) / math.sqrt(n))

    return {
        "cycles_total": cycles, "cycles_used": n,
        "dissipation_wall_force": float(per_a.mean()), "stderr_wall_force": se(per_a),
        "dissipation_momentum": float(per_b.mean()), "stderr_momentum": se(per_b),
        "bed_energy_change_per_cycle": float(per_e.mean()),
        "dissipation_including_settling": float((per_a - per_e).mean()),
        "z_cm_drift_m": float(np.interp(cycles * period, t, zc) - np.interp(first * period, t, zc)),
        "per_cycle_wall_force": [float(x) for x in per_a],
        "effective_mass_per_m": float(m_eff), "bed_mass_per_m": float(mass / length),
    }


def reanalyse():
    """Recompute every runs/*.json from its time series in out/ (after a change of analysis)."""
    for name in sorted(os.listdir(RESULTS)):
        path = os.path.join(RESULTS, name)
        with open(path) as f:
            r = json.load(f)
        series = np.loadtxt(os.path.join(OUT, name[:-5] + ".txt"), comments="#")
        nav = 5
        length = r["segment_length_m"]
        r.update(analyse(series, r["timestep_s"], nav, series[0, 0] - nav, r["amplitude_m"], r["frequency_hz"],
                         r["bed_mass_per_m"] * length, length))
        with open(path, "w") as f:
            json.dump(r, f, indent=1)
    print(f"reanalysed {len(os.listdir(RESULTS))} runs")


def vibrate(diameter_mm, theta, frequency, gamma, modulus=MODULUS, cycles=None, friction=FRICTION,
            restitution=RESTITUTION):
    d = diameter_mm * 1e-3
    base = os.path.join(OUT, tag(diameter_mm, theta))
    with open(base + "_bed.json") as f:
        bed = json.load(f)
    omega = 2 * math.pi * frequency
    amplitude = gamma * G / omega**2
    dt = timestep(d, modulus)
    cycles = cycles or (30 if frequency < 3000 else 60)
    steps = int(round(cycles / frequency / dt))
    nav = 5
    run = f"{tag(diameter_mm, theta)}_f{frequency:g}_G{gamma:g}_E{modulus:.3g}"
    if friction != FRICTION or restitution != RESTITUTION:
        run += f"_mu{friction:g}_e{restitution:g}"
    series_file = os.path.join(OUT, run + ".txt")
    variables = {"E": modulus, "nu": NU, "e": restitution, "mu": friction, "dt": dt, "stl": stl_path(d),
                 "rfile": base + ".restart", "A": amplitude, "T": 1.0 / frequency, "steps": steps, "nav": nav,
                 "ofile": series_file, "d": d}
    wall = liggghts("in.vibrate", variables, os.path.join(OUT, run + ".log"))
    series = np.loadtxt(series_file, comments="#")
    step0 = series[0, 0] - nav
    mass = bed["mass_per_m"] * segment_length(d)
    res = analyse(series, dt, nav, step0, amplitude, frequency, mass, segment_length(d))
    res.update({"diameter_mm": diameter_mm, "theta_nominal": theta, "theta": bed["theta"], "psi": bed["psi"],
                "count": bed["count"], "frequency_hz": frequency, "gamma": gamma, "amplitude_m": amplitude,
                "modulus_pa": modulus, "friction": friction, "restitution": restitution, "timestep_s": dt,
                "steps": steps, "wall_s": wall,
                "wall_s_per_ms": wall / (steps * dt * 1e3), "segment_length_m": segment_length(d)})
    os.makedirs(RESULTS, exist_ok=True)
    with open(os.path.join(RESULTS, run + ".json"), "w") as f:
        json.dump(res, f, indent=1)
    short = {k: res[k] for k in ("dissipation_wall_force", "stderr_wall_force", "dissipation_momentum",
                                 "effective_mass_per_m", "bed_mass_per_m", "wall_s")}
    print(run, json.dumps(short))
    return res


def deck_hash():
    h = hashlib.sha256()
    for name in DECKS:
        with open(os.path.join(HERE, name), "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:16]


def file_hash(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()[:16]


def merged_with_runs(points):
    """``points`` with the results in runs/ (not committed) added: a run replaces the point it
    redoes (same size, packing, frequency, Γ, modulus, friction and restitution)."""
    def key(r):
        return tuple(r[k] for k in ("diameter_mm", "theta_nominal", "frequency_hz", "gamma", "modulus_pa", "friction",
                                    "restitution"))

    merged = {key(r): r for r in points}
    for name in sorted(os.listdir(RESULTS)) if os.path.isdir(RESULTS) else []:
        with open(os.path.join(RESULTS, name)) as f:
            r = json.load(f)
        r.setdefault("friction", FRICTION)  # runs before the --friction/--restitution options
        r.setdefault("restitution", RESTITUTION)
        merged[key(r)] = r
    return list(merged.values())


def collect():
    version = subprocess.run(["liggghts", "-log", "none", "-in", "/dev/null"], capture_output=True, text=True,
                             check=False).stdout.splitlines()
    version = next((ln for ln in version if "LIGGGHTS" in ln), "LIGGGHTS-PUBLIC 3.8.0")
    dpkg = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "liggghts"], capture_output=True, text=True,
                          check=False).stdout
    shipped = json.load(open(DATA))["points"] if os.path.exists(DATA) else []
    points = merged_with_runs(shipped)
    data = {
        "description": "LIGGGHTS DEM reference: periodic segment of a horizontal 6 mm hole filled with WC spheres, "
                       "wall vibrated across the hole z = A sin(2 pi f t); energy dissipated per cycle per metre "
                       "of hole (J/m) after the transient = the wall's work on the bed per cycle, by the "
                       "wall-force route and the bed-momentum route, mean and standard error over cycles; the "
                       "bed's own energy change per cycle (settling) beside it; effective in-phase mass per "
                       "metre (kg/m).",
        "engine": version.strip(), "debian_package": f"liggghts {dpkg}", "deck_sha256_16": deck_hash(),
        "driver_sha256_16": file_hash(__file__),
        "parameters": {"hole_diameter_m": 2 * HOLE_RADIUS, "particle_density": RHO, "poisson": NU,
                       "restitution": RESTITUTION, "friction": FRICTION, "default_modulus_pa": MODULUS,
                       "contact": "pair_style gran model hertz tangential history (Hertz-Mindlin)",
                       "wall": "STL cylinder, fix mesh/surface/stress + fix move/mesh wiggle",
                       "fill": f"insert/pack under {FILL_G:g} g, then settled at 1 g",
                       "timestep": "0.08 Rayleigh time", "transient_skipped": "first 35 % of cycles"},
        "points": points,
    }
    with open(DATA, "w") as f:
        json.dump(data, f, indent=1)
        f.write("\n")
    print(f"wrote {len(points)} points to {os.path.relpath(DATA)}")


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "settle":
        psi = float(sys.argv[4]) if len(sys.argv) > 4 else None
        settle(float(sys.argv[2]), float(sys.argv[3]), psi)
    elif cmd == "vibrate":
        modulus = float(sys.argv[sys.argv.index("--modulus") + 1]) if "--modulus" in sys.argv else MODULUS
        def option(name, default):
            return float(sys.argv[sys.argv.index(name) + 1]) if name in sys.argv else default

        vibrate(float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]), modulus,
                friction=option("--friction", FRICTION), restitution=option("--restitution", RESTITUTION))
    elif cmd == "reanalyse":
        reanalyse()
    elif cmd == "collect":
        collect()
    else:
        raise SystemExit(__doc__)
