# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 — Dynamic contact: what a walking foot feels on floor and on foam
#
# **Hypothesis 2** (thesis 5.3.4; design matrix 8.1, row 2): *the force profiles a foot measures
# while the robot walks differ between terrains of different stiffness.*
#
# The thesis walked the real Daisy the same number of steps on the lab floor and on foam and
# plotted the front-right foot's GRF (Figs 5 and 6). The two traces looked alike; what told the
# terrains apart was hidden in the short transitions between swing and stance, which is why the
# thesis split the stance into landing (LND), weight acceptance (WAS) and take-off (TKO)
# (5.3.5, Fig 7) and built the end-effector state machine (EFSM, 5.3.7-5.3.11) to find them.
#
# **Set-up.** The simulated Daisy walks a straight line with the tripod gait on `flat_floor` and on
# `foam`. The diagram is wired here stage by stage (`tercap_drake.diagrams.pipeline`): the
# simulated robot, the observer, localisation, perception (contact estimator, EFSM, stiffness
# extractor), the gait and a fixed path. Drake's `VectorLogSink`s record, every 4 ms (the EFSM's
# 250 Hz), the observer's GRF in B and foot position in the map frame M, the contact estimate
# and the EFSM phase of the front-right leg (leg 1 in HEBI's order, mounted at -30 degrees),
# the leg of Figs 5-7 and 17.

# %%
import matplotlib.pyplot as plt
import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from tercap_drake.diagrams.pipeline import (AddFixedPath, AddGait, AddLocalisation, AddObserver, AddPerception,
                                            AddRobot, Pipeline, RobotSpec)
from tercap_drake.locomotion import paths
from tercap_drake.robot import scenario as scn
from tercap_drake.run_config import RunConfig
from tercap_drake.runs import notebooks as nb
from tercap_drake.runs.plots import words
from tercap_drake.runs.walking import estimate_duration

SHORT = nb.start()
config = RunConfig().validate()
g = config.gait
print(f"gait: cycle T = {g.period} s, weight shift {g.double_support} s after each swing, "
      f"steps up to {g.max_step} m, control period {g.dt * 1000:.2f} ms")
LEG = 1            # front right
PERIOD = 0.004     # the EFSM's tick
LENGTH = 0.45 if SHORT else 1.2  # [m] of straight walking per terrain

# %%
def record_walk(name: str, length: float) -> dict:
    """Walk ``length`` m straight on scenario ``name``; the traces of every leg at 250 Hz."""
    sc = scn.load_scenario(name)
    pipe = Pipeline(DiagramBuilder())
    AddRobot(pipe, RobotSpec("sim", scenario=sc, sim=config.sim))
    AddObserver(pipe, config.perception.observer)
    AddLocalisation(pipe, config.perception)
    AddPerception(pipe, config.perception, config.gait)
    AddGait(pipe, config.gait)
    path = paths.make_path("straight", sc, length=length)
    AddFixedPath(pipe, path)
    sinks = {key: LogVectorOutput(system.GetOutputPort(port), pipe.builder, PERIOD)
             for key, system, port in (("F_B", pipe.observer, "F_B"), ("p_MF", pipe.observer, "p_MF"),
                                       ("contact", pipe.contact, "contact"), ("phase", pipe.efsm, "phase"))}
    pipe.Build()
    duration = estimate_duration(path, config.gait)
    pipe.simulator.AdvanceTo(duration)
    context = pipe.simulator.get_context()
    logs = {k: s.FindLog(context) for k, s in sinks.items()}
    t = logs["phase"].sample_times()
    F = logs["F_B"].data().T.reshape(-1, 6, 3)
    p = logs["p_MF"].data().T.reshape(-1, 6, 3)
    return {"t": t, "fz": F[:, :, 2], "z": p[:, :, 2], "contact": logs["contact"].data().T,
            "phase": logs["phase"].data().T.astype(int), "duration": duration}

traces = {}
for name in ("flat_floor", "foam"):
    traces[name] = record_walk(name, LENGTH)
    A = traces[name]
    print(f"{name}: {LENGTH} m straight, {len(A['t'])} samples over {A['t'][-1]:.1f} s simulated "
          f"({nb.elapsed():.0f} s wall so far)")

# %% [markdown]
# ## GRF and foot height over time, shaded by the EFSM's phase (Figs 5, 6 and 17)

# %%
fig, axes = plt.subplots(2, 2, figsize=(15, 7), sharex=True)
for col, (name, A) in enumerate(traces.items()):
    for row, (key, label, scale) in enumerate((("fz", "normal GRF $F_z$ in B [N]", 1.0),
                                              ("z", "foot height z in M [mm]", 1000.0))):
        ax = axes[row, col]
        nb.shade_phases(ax, A["t"], A["phase"][:, LEG])
        ax.plot(A["t"], scale * A[key][:, LEG], "k", lw=1)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0, col].set_title(f"{words(name).capitalize()}: leg {LEG} (front right)")
    axes[1, col].set_xlabel("time [s]")
nb.phase_legend(axes[0, 0], fontsize=8, loc="upper right")
nb.show(fig, "02_dynamic_contact")

# %% [markdown]
# ## The stance decomposed (Fig 7)
#
# Every complete stance of the front-right leg, from the EFSM's SWG -> LND to its TKO -> SWG: how
# long each phase lasted, the largest GRF, and how far the foot sank below where it touched down.
# The first stance starts from standing and is left out.

# %%
stats = {}
for name, A in traces.items():
    st = nb.stances(A["t"], A["phase"][:, LEG], A["fz"][:, LEG], A["z"][:, LEG])[1:]
    stats[name] = {k: float(np.median([s[k] for s in st])) for k in st[0] if k not in ("t0", "t1")}
    stats[name]["n"] = len(st)
    stats[name]["stances"] = st
print(f"{'median over stances':20s} " + " ".join(f"{k:>12s}" for k in ("n", "duration_s", "LND_s", "WAS_s", "TKO_s",
                                                                         "peak_N", "sinkage_mm")))
for name, s in stats.items():
    print(f"{name:20s} {s['n']:12d} {s['duration_s']:12.3f} {s['LND_s']:12.3f} {s['WAS_s']:12.3f} "
          f"{s['TKO_s']:12.3f} {s['peak_N']:12.1f} {1000 * s['sinkage_m']:12.2f}")

fig, axes = plt.subplots(1, 3, figsize=(15, 4))
for name, color in (("flat_floor", "tab:blue"), ("foam", "tab:red")):
    A, s = traces[name], stats[name]["stances"][len(stats[name]["stances"]) // 2]
    k = (A["t"] >= s["t0"]) & (A["t"] <= s["t1"])
    t = A["t"][k] - s["t0"]
    z0 = A["z"][k][0, LEG]
    axes[0].plot(t, A["fz"][k][:, LEG], color=color, label=words(name))
    axes[1].plot(t, 1000 * (z0 - A["z"][k][:, LEG]), color=color, label=words(name))
    lnd = A["phase"][k][:, LEG] == 0
    axes[2].plot(1000 * (z0 - A["z"][k][:, LEG]), A["fz"][k][:, LEG], ".", ms=2, color=color, alpha=0.3)
    axes[2].plot(1000 * (z0 - A["z"][k][lnd, LEG]), A["fz"][k][lnd, LEG], ".", ms=4, color=color,
                 label=f"{words(name)} (LND samples bold)")
    for ax in axes[:2]:
        for t0, t1, p in nb.phase_spans(t, A["phase"][k][:, LEG]):
            ax.axvline(t0, color=color, lw=0.6, ls=":")
axes[0].set_ylabel("normal GRF $F_z$ [N]")
axes[1].set_ylabel("sinkage below touch-down [mm]")
for ax in axes[:2]:
    ax.set_xlabel("time since touch-down [s] (dotted: phase changes)")
axes[2].set_xlabel("sinkage below touch-down [mm]")
axes[2].set_ylabel("normal GRF $F_z$ [N]")
for ax in axes:
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
fig.suptitle(f"One stance of leg {LEG} on each terrain (LND -> WAS -> TKO, thesis Fig 7)")
nb.show(fig, "02_stance_decomposition")

# %% [markdown]
# ## Conclusion

# %%
fl, fo = stats["flat_floor"], stats["foam"]
nb.markdown(f"""
Taken as a whole, the force profiles look alike on both terrains, as in the thesis' Figs 5 and 6:
the same weight is carried, and the peak GRF of a stance is {fl['peak_N']:.0f} N on the floor and
{fo['peak_N']:.0f} N on foam (medians over {fl['n']} and {fo['n']} stances). **Hypothesis 2 holds
only once the stance is taken apart.** On the floor the foot takes the load while barely moving:
it sinks {1000 * fl['sinkage_m']:.2f} mm below where it touched down. On foam it sinks
{1000 * fo['sinkage_m']:.1f} mm while the load builds up, and landing (LND) lasts
{fo['LND_s']:.2f} s against {fl['LND_s']:.2f} s on the floor. The force trace alone cannot show
this; force *against* displacement during the landing can (right-hand panel). That is the thesis'
argument for the LND / WAS / TKO decomposition and for regressing force on displacement during
landing, which notebook 03 does.

Two differences from the real robot. The simulated gait holds all six feet down in a weight shift
after every swing ({g.double_support} s), so landing lasts long enough for a clean regression; the
thesis' robot had little double support. The thesis' floor trace was erratic at touch-down
(the foot bounced); the simulated foot does not bounce.
""")

# %%
print(f"notebook run time: {nb.elapsed():.0f} s")
