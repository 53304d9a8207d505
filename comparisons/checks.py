"""Evaluate the declared checks (tolerances.toml) on run records (SPEC §6, §7).

A run is identified by its record only: method, case, resolution (SPH) and histories come
from the files, so any code that writes the record format can be checked.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path


from impact.probes import arrival_time, bottom_centre_probe, plateau_pressure
from impact.records import RecordError, read_history, read_snapshots, read_summary

from .metrics import energy_error, on_common_times, peak_time_difference, relative_peak_difference, sprague_geers

TOLERANCES = Path(__file__).with_name("tolerances.toml")


@dataclasses.dataclass
class Run:
    label: str
    method: str
    path: Path
    summary: dict
    history: object
    resolution: int | None

    @property
    def snapshots(self):
        try:
            return read_snapshots(self.path)
        except RecordError:
            return []


@dataclasses.dataclass
class Result:
    id: str
    kind: str
    run: str
    value: float | None
    limit: float | None
    status: str          # PASS | FAIL | NOT EVALUATED
    rationale: str
    detail: str = ""

    @property
    def fails_check(self):
        return self.kind == "gate" and self.status != "PASS"


# The ends of a run that comparisons accept: its end time, or the FEM's first inverted element.
FINISHED = ("complete", "element_inverted")


def load_run(path, expected_method=None) -> Run:
    path = Path(path)
    summary = read_summary(path)
    if expected_method and summary["method"] != expected_method:
        raise RecordError(f"{path}: a {summary['method']} record where a {expected_method} record was expected")
    if summary["status"] not in FINISHED:
        raise RecordError(f"{path}: status {summary['status']!r} ({summary['message']}); a comparison needs a "
                          f"finished run ({' or '.join(FINISHED)}): resume it (--resume) or run it again")
    history = read_history(path)
    resolution = None
    if summary["method"] == "sph":
        resolution = int(summary.get("resolved_case", {}).get("values", {}).get("sph.resolution", 1))
        label = f"SPH res {resolution} ({summary.get('n_particles', '?')} particles)"
    else:
        label = f"FEM ({summary.get('n_elements', '?')} elements)"
    return Run(label, summary["method"], path, summary, history, resolution)


def load_tolerances(path=TOLERANCES) -> dict:
    return tomllib.loads(Path(path).read_text())


def _relative(value, reference):
    return abs(value / reference - 1.0)


def _run_measure(measure, run, case):
    h, s = run.history, run.summary
    if measure == "mass":
        exact = case.rho0 * math.pi * case.radius**2 * case.height
        return _relative(s["mass_total"], exact), f"{s['mass_total']:.7g} g against {exact:.7g} g"
    if measure == "energy":
        return energy_error(h["t"], h["energy.total"]), f"over 0–{h['t'].iloc[-1]:.4g} µs"
    if measure == "hourglass":
        if "energy.hourglass" not in h:
            raise KeyError("no energy.hourglass column")
        sig = h["energy.internal"] > 1e-3 * h["energy.total"].iloc[0]
        ratio = (h.loc[sig, "energy.hourglass"] / h.loc[sig, "energy.internal"]).max()
        return float(ratio), "largest hourglass/internal energy"
    if measure == "plateau":
        probe = bottom_centre_probe(case.probes)
        p = plateau_pressure(h["t"], h[f"{probe}.p"], case.radius, case["material.eos.C"])
        return _relative(p, case.water_hammer_pressure()), f"{p:.5g} Mbar at {probe} against ρ0·Us·u = {case.water_hammer_pressure():.5g}"
    if measure.startswith("arrival:"):
        probe = measure.split(":", 1)[1]
        z0 = s["probes"][probe]["z0"]
        Us = case.shock_speed()
        t_arr = arrival_time(h["t"], h[f"{probe}.p"], z0, Us)
        return _relative(t_arr, z0 / Us), f"{t_arr:.4g} µs against z0/Us = {z0 / Us:.4g} µs"
    raise KeyError(f"unknown measure {measure!r}")


def _pick_sph(runs, resolution):
    sph = [r for r in runs if r.method == "sph"]
    if not sph:
        return None
    if resolution == "finest":
        return max(sph, key=lambda r: r.resolution)
    matches = [r for r in sph if r.resolution == int(resolution)]
    return matches[0] if matches else None


def agreement(sph_run, fem_run, column, window):
    """Sprague–Geers (M, P, C), peak difference and peak-time difference of SPH against FEM."""
    hf, hs = fem_run.history, sph_run.history
    t, m, c = on_common_times(hf["t"], hf[column], hs["t"], hs[column], window)
    M, P, C = sprague_geers(t, m, c)
    return {"M": M, "P": P, "C": C, "peak": relative_peak_difference(t, m, c),
            "peak_time": peak_time_difference(t, m, c), "window": (float(t[0]), float(t[-1]))}


def evaluate(case, runs, tolerances=None) -> list[Result]:
    tol = tolerances or load_tolerances()
    window = tuple(tol["window"]["compare"])
    unc = tol["uncertainty"]
    fem = next((r for r in runs if r.method == "fem"), None)
    sph_all = [r for r in runs if r.method == "sph"]
    results = []
    for entry in tol["check"]:
        measure, kind, applies = entry["measure"], entry["kind"], entry["applies"]
        base = dict(id=entry["id"], kind=kind, rationale=entry["rationale"])
        if applies in ("sph", "fem"):
            targets = [r for r in runs if r.method == applies]
            if "resolution" in entry and applies == "sph":
                targets = [r for r in targets if r.resolution == int(entry["resolution"])]
            if not targets:
                results.append(Result(run="—", value=None, limit=entry["limit"], status="NOT EVALUATED",
                                      detail=f"no {applies} run" + (f" at resolution {entry['resolution']}" if "resolution" in entry else ""), **base))
            for run in targets:
                try:
                    value, detail = _run_measure(measure, run, case)
                    status = "PASS" if value <= entry["limit"] else "FAIL"
                except (KeyError, ValueError) as exc:
                    value, detail, status = None, f"cannot evaluate: {exc}", "NOT EVALUATED"
                results.append(Result(run=run.label, value=value, limit=entry["limit"], status=status,
                                      detail=detail, **base))
            continue
        # SPH against FEM.
        kind_of, column = measure.split(":", 1)
        resolutions = sorted({r.resolution for r in sph_all})
        if fem is None or not sph_all:
            results.append(Result(run="—", value=None, limit=None, status="NOT EVALUATED",
                                  detail="needs an SPH and a FEM run", **base))
            continue
        if len(resolutions) < 2:
            results.append(Result(run="—", value=None, limit=None, status="NOT EVALUATED",
                                  detail="needs SPH runs at two resolutions (only "
                                         f"{resolutions} given)", **base))
            continue
        coarse, finest = _pick_sph(runs, 1) or _pick_sph(runs, resolutions[0]), _pick_sph(runs, "finest")
        try:
            if kind_of == "convergence":
                a_f = agreement(finest, fem, column, window)
                a_c = agreement(coarse, fem, column, window)
                value = a_f["C"] / a_c["C"]
                results.append(Result(run=f"{finest.label} vs {coarse.label}", value=value, limit=entry["limit"],
                                      status="PASS" if value < entry["limit"] else "FAIL",
                                      detail=f"C = {a_f['C']:.3f} (finest) against {a_c['C']:.3f} (resolution {coarse.resolution})",
                                      **base))
                continue
            sph_run = _pick_sph(runs, entry.get("resolution", "finest"))
            if sph_run is None:
                results.append(Result(run="—", value=None, limit=None, status="NOT EVALUATED",
                                      detail=f"no SPH run at resolution {entry.get('resolution')}", **base))
                continue
            a = agreement(sph_run, fem, column, window)
            # The SPH's own numerical uncertainty: how much it moves between resolutions.
            sph_change = agreement(finest, coarse, column, window)["C"]
            limit = unc["fem"] + sph_change + unc["methods_allowance"]
            results.append(Result(run=f"{sph_run.label} vs {fem.label}", value=a["C"], limit=limit,
                                  status="PASS" if a["C"] <= limit else "FAIL",
                                  detail=(f"M {a['M']:+.3f}, P {a['P']:.3f}; peak {100 * a['peak']:+.1f} %, "
                                          f"peak time {a['peak_time']:+.3f} µs over {a['window'][0]:.3g}–{a['window'][1]:.4g} µs; "
                                          f"limit = {unc['fem']} (FEM) + {sph_change:.3f} (SPH res {coarse.resolution}→{finest.resolution}) "
                                          f"+ {unc['methods_allowance']} (methods)"), **base))
        except (KeyError, ValueError) as exc:
            results.append(Result(run="—", value=None, limit=None, status="NOT EVALUATED",
                                  detail=f"cannot evaluate: {exc}", **base))
    return results


def failing_gates(results):
    return [r for r in results if r.fails_check]


def format_table(results) -> str:
    """Markdown table: check, kind, run, value, limit, status, why."""
    rows = ["| check | kind | run | value | limit | result | detail | why this limit |",
            "|---|---|---|---|---|---|---|---|"]
    for r in results:
        value = "—" if r.value is None else f"{r.value:.4g}"
        limit = "—" if r.limit is None else f"{r.limit:.4g}"
        rows.append(f"| {r.id} | {r.kind} | {r.run} | {value} | {limit} | **{r.status}** | {r.detail} | {r.rationale} |")
    return "\n".join(rows)
