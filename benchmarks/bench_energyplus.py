"""EnergyPlus adapter targets (issue 9), both sides of each in one process.

1. Adapter overhead: one evaluation of the small office (one July day) through
   :class:`EnergyPlusModel` against the same run of the bare engine through ``pyenergyplus``
   (same epJSON, weather and callbacks: the cooling setpoint actuator set every timestep and
   the HVAC electricity meter read). Target: at most 15 % more wall time. Measured in-process
   (``isolate = false``) and with the default isolated child process.
2. The slab model of chapter 5 (``RadLoTempHydrCoolTower.idf``, 48 h horizon from 21:00 with
   the timed radiant control): per-evaluation time with the once-per-worker set-up (epJSON
   converted and stripped once, one reused state) and without it (a new adapter, set-up and
   close per evaluation, as a script that starts EnergyPlus from the IDF would).
3. Parallel efficiency of EnergyPlus evaluations on 2 worker processes: ``T1 / (2 T2)`` for
   the same N evaluations in one process and split over 2 (target >= 85 %).
4. Annual co-simulation of the office with the lookup controller at an hourly step against the
   annual run of the same IDF without the controller (target: at most 1.5x).

Medians of interleaved repetitions. The machine's load average is printed: other processes
on a shared machine inflate every figure and, above all, parallel efficiency.

Run: ``.venv/bin/python benchmarks/bench_energyplus.py [--quick]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import lookupmpc
from lookupmpc.cases import office
from lookupmpc.cases import slab as slab_case
from lookupmpc.models.energyplus import EnergyPlusModel, EnergyPlusPlant, engine_data_dir

SLAB = Path(slab_case.IDF)  # the slab model of chapter 5: package data of the slab case
CHICAGO = "bundled:USA_IL_Chicago-OHare.Intl.AP.725300_TMY3.epw"
SF = "bundled:USA_CA_San.Francisco.Intl.AP.724940_TMY3.epw"
CLG = ["Schedule:Compact", "Schedule Value", "CLGSETP_SCH"]


def office_model(isolate: bool) -> EnergyPlusModel:
    return EnergyPlusModel(
        idf=office.IDF,
        weather=CHICAGO,
        start="07-15 00:00",
        horizon=24,
        day_of_week="Tuesday",
        isolate=isolate,
        actuators=[{"actuator": CLG, "value": "clg"}],
        outputs={
            "hvac": {"meter": "Electricity:HVAC", "reduce": "sum", "scale": 1 / 3.6e6,
                     "units": "kWh"}
        },
    )  # fmt: skip


def bare_run(api, epjson: Path, epw: Path, out: Path, value: float) -> float:  # type: ignore[no-untyped-def]
    """The same run with pyenergyplus directly: new state, actuator, meter, delete state."""
    state = api.state_manager.new_state()
    api.runtime.set_console_output_status(state, False)
    handles: dict[str, int] = {}
    total = [0.0]

    def begin(s):  # type: ignore[no-untyped-def]
        if not handles:
            if not api.exchange.api_data_fully_ready(s):
                return
            handles["a"] = api.exchange.get_actuator_handle(s, *CLG)
            handles["m"] = api.exchange.get_meter_handle(s, "Electricity:HVAC")
        if api.exchange.kind_of_sim(s) == 3 and not api.exchange.warmup_flag(s):
            api.exchange.set_actuator_value(s, handles["a"], value)

    def end(s):  # type: ignore[no-untyped-def]
        if handles and api.exchange.kind_of_sim(s) == 3 and not api.exchange.warmup_flag(s):
            total[0] += api.exchange.get_meter_value(s, handles["m"])

    api.runtime.callback_begin_zone_timestep_before_set_current_weather(state, begin)
    api.runtime.callback_end_zone_timestep_after_zone_reporting(state, end)
    rc = api.runtime.run_energyplus(state, ["-w", str(epw), "-d", str(out), str(epjson)])
    api.state_manager.delete_state(state)
    assert rc == 0
    return total[0] / 3.6e6


def overhead(reps: int) -> None:
    print("\n1. Adapter overhead: small office, 1 July day, setpoint actuator + meter")
    models = {"in-process": office_model(False), "isolated": office_model(True)}
    for m in models.values():
        m.evaluate({}, {"clg": np.array([24.0])})  # set-up and first run outside the timing
    ref = models["in-process"]
    ref.setup()
    assert ref.work_dir is not None
    epjson = next(ref.work_dir.glob("model-*.epJSON"))
    epw = engine_data_dir() / "weather" / CHICAGO.split(":")[1]
    api = ref._api_obj
    times: dict[str, list[float]] = {"bare": [], **{k: [] for k in models}}
    values: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(reps):
            t = time.perf_counter()
            values["bare"] = bare_run(api, epjson, epw, Path(tmp) / f"b{i}", 24.0)
            times["bare"].append(time.perf_counter() - t)
            for name, m in models.items():
                t = time.perf_counter()
                values[name] = float(m.evaluate({}, {"clg": np.array([24.0])}).outputs["hvac"][0])
                times[name].append(time.perf_counter() - t)
    bare = statistics.median(times["bare"])
    print(f"   bare pyenergyplus  {bare:.3f} s  (HVAC {values['bare']:.3f} kWh)")
    for name in models:
        med = statistics.median(times[name])
        print(
            f"   adapter {name:10s} {med:.3f} s  ({100 * (med / bare - 1):+.1f} %, target <= +15 %;"
            f" HVAC {values[name]:.3f} kWh)"
        )
    for m in models.values():
        m.close()


def slab_spec() -> dict:  # type: ignore[type-arg]
    def act(key: str, on: float, off: float | None = None) -> dict:  # type: ignore[type-arg]
        d = {"actuator": ["Schedule:Compact", "Schedule Value", key], "value": on,
             "start": "start", "length": "length", "partial": "nearest"}  # fmt: skip
        if off is not None:
            d["otherwise"] = off
        return d

    return dict(
        idf=str(SLAB),
        weather=SF,
        start="07-01 21:00",
        horizon=48,
        isolate=False,
        actuators=[
            act("RadiantSysAvailSched", 1.0, 0.0),
            act("Radiant Heating Setpoints", 0.0),
            act("Radiant Cooling Setpoints", 10.0),
        ],
        outputs={
            "ppd": {
                "variable": ["Zone Thermal Comfort Fanger Model PPD", "EAST ZONE"],
                "reduce": "mean",
                "start": 3,
                "length": 24,
                "where": ["People Occupant Count", "EAST ZONE", ">", 0],
                "units": "%",
            }
        },
    )


def slab(reps: int) -> None:
    print("\n2. Slab model (RadLoTempHydrCoolTower.idf), 48 h horizon, timed radiant control")
    if not SLAB.is_file():
        print(f"   skipped: {SLAB} not found")
        return
    kept = EnergyPlusModel(**slab_spec())
    x = {"start": np.array([2.0]), "length": np.array([5.0])}
    kept.evaluate({}, x)
    with_setup, without = [], []
    for _ in range(reps):
        t = time.perf_counter()
        ppd = float(kept.evaluate({}, x).outputs["ppd"][0])
        with_setup.append(time.perf_counter() - t)
        t = time.perf_counter()
        fresh = EnergyPlusModel(**slab_spec())
        ppd2 = float(fresh.evaluate({}, x).outputs["ppd"][0])
        fresh.close()
        without.append(time.perf_counter() - t)
    kept.close()
    hard = EnergyPlusModel(**slab_spec(), hard_size=True)
    hard.evaluate({}, x)
    with_hard = []
    for _ in range(reps):
        t = time.perf_counter()
        ppd3 = float(hard.evaluate({}, x).outputs["ppd"][0])
        with_hard.append(time.perf_counter() - t)
    fixed = hard.hard_sized
    hard.close()
    print(f"   with set-up and hard sizing   {statistics.median(with_hard):.3f} s per evaluation"
          f" (fixed fields, sizing off: {fixed}; PPD {ppd3:.4f} %)")  # fmt: skip
    print(f"   with once-per-worker set-up   {statistics.median(with_setup):.3f} s per evaluation")
    print(f"   set-up in every evaluation    {statistics.median(without):.3f} s per evaluation")
    print(f"   (same result: PPD {ppd:.4f} vs {ppd2:.4f} %)")


def _worker_batch(n: int) -> tuple[float, float]:
    m = office_model(False)
    m.evaluate({}, {"clg": np.array([24.0])})  # set-up, as a pool initializer would
    t, c = time.perf_counter(), time.process_time()
    m.evaluate({}, {"clg": np.linspace(22.0, 26.0, n)})
    dt, dc = time.perf_counter() - t, time.process_time() - c
    m.close()
    return dt, dc


def parallel(n: int) -> None:
    print(f"\n3. Parallel efficiency, {n} office evaluations, 1 vs 2 worker processes")
    with ProcessPoolExecutor(1) as pool:
        t1, c1 = pool.submit(_worker_batch, n).result()
    with ProcessPoolExecutor(2) as pool:
        t = time.perf_counter()
        futures = [pool.submit(_worker_batch, n // 2) for _ in range(2)]
        inner = [f.result() for f in futures]
        wall = time.perf_counter() - t
    t2 = max(x[0] for x in inner)
    c2 = sum(x[1] for x in inner)
    print(f"   1 worker: {t1:.2f} s; 2 workers: {t2:.2f} s (slowest worker; wall with set-up"
          f" {wall:.2f} s)")  # fmt: skip
    print(f"   efficiency T1 / (2 T2) = {100 * t1 / (2 * t2):.0f} % (target >= 85 %)")
    # CPU time per evaluation: unchanged with 2 workers if nothing is shared between them; on
    # a machine loaded by other processes this is what the wall-time figure cannot show
    print(
        f"   CPU s per evaluation: {c1 / n:.3f} (1 worker), {c2 / n:.3f} (2 workers):"
        f" CPU efficiency {100 * c1 / c2:.0f} %"
    )


def annual(days: int) -> None:
    period = ("01-01", "12-31") if days >= 365 else ("07-01", f"07-{days:02d}")
    print(f"\n4. Co-simulation, lookup controller hourly, period {period[0]}..{period[1]}")
    problem = office.problem(
        day_of_year=(172.0, 213.0),
        temp_max=(24.0, 34.0),
        temp_range=(10.0,),
        optimizer=lookupmpc.OptimizerSettings(number_of_step_reduction=0, max_evaluations=2),
    )
    table = lookupmpc.solve(problem, executor=None, progress=False)
    problem.model.close()
    controller = lookupmpc.LookupController(table)
    conditions = office.daily_conditions()

    def observe(t, last):  # type: ignore[no-untyped-def]
        start = 1 if days >= 365 else 182
        row = conditions.loc[min(365, start + int(t // 24))]
        return {k: float(row[k]) for k in ("day_of_year", "temp_max", "temp_range")}

    spec = {k: v for k, v in office.model_spec().items() if k not in ("type", "timeout")}
    plant = EnergyPlusPlant(
        EnergyPlusModel(**spec),
        step_hours=1.0,
        period=period,
        weather=CHICAGO,
        warmup_controls={"precool_setpoint": 24.0, "peak_setpoint": 24.0},
    )
    bare_spec = {k: v for k, v in spec.items() if k != "actuators"}
    bare_spec.update(weather=CHICAGO, isolate=False)
    for k in ("weather_inputs", "weather_base", "start_day", "day_of_week"):
        bare_spec.pop(k, None)
    n_days = 365 if days >= 365 else days
    bare_spec.update(start=f"{period[0]} 00:00", horizon=24.0 * n_days)
    bare = EnergyPlusModel(**bare_spec)
    bare.setup()
    t = time.perf_counter()
    ev = bare.evaluate({}, {})
    t_bare = time.perf_counter() - t
    bare.close()
    plant.model.setup()  # once per worker, as for the bare model above
    t = time.perf_counter()
    ds = plant.run(controller, observe)
    t_plant = time.perf_counter() - t
    model_kwh = float(ev.outputs["hvac_kwh"][0])
    print(f"   EnergyPlus alone (no controller, same outputs): {t_bare:.2f} s,"
          f" HVAC {model_kwh:.0f} kWh")  # fmt: skip
    ctrl = ds.attrs["controller_seconds"]
    print(
        f"   co-simulation, {ds.sizes['time']} hourly steps: {t_plant:.2f} s"
        f" ({t_plant / t_bare:.2f}x, target <= 1.5x; controller {ctrl:.2f} s),"
        f" HVAC {float(ds['hvac_kwh'].sum()):.0f} kWh"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions, 7-day plant")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    reps = 3 if args.quick else 7
    overhead(reps)
    slab(reps)
    parallel(8 if args.quick else 16)
    annual(7 if args.quick else 365)
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
