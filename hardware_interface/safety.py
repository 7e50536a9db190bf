"""Safety core of the HEBI hardware system: limits, command clamping, watchdog, start checks.

Stage: hardware interface (pure numpy; no Drake context, no hebi-py calls). The HEBI system
(``hardware_interface.hebi_system``) calls these functions; they are tested with plain arrays
and small fake objects. Limits come from ``tercap_drake.robot.daisy`` so the model, the controller
and the firmware agree on them.

What is checked, and where:

* at start (refuse to run): every expected module found (``missing_modules``), each module's
  reported actuator type matches ``daisy.ACTUATOR_TYPES`` (``actuator_type_mismatches``);
* every tick: commands are clamped to the model's position, velocity and effort limits
  (``clamp_command``); feedback is fresh (watchdog: ``watchdog_fault``) and finite;
* always: position and effort limits are written into every ``GroupCommand`` so the modules'
  firmware enforces them even if this process dies (``firmware_limits``).
"""

import dataclasses
import re

import numpy as np

from tercap_drake.robot import daisy

ON_FAULT_CHOICES = ("hold", "limp")
# Actuator type fields of hebi-py's GroupInfo, tried in order (first one that names a type).
ACTUATOR_TYPE_FIELDS = ("mechanical_type", "electrical_type", "firmware_type")
_TYPE_PATTERN = re.compile(r"([A-Z]{1,2})[ _]?(\d+)-(\d+)", re.IGNORECASE)


class HardwareStartupError(RuntimeError):
    """The hardware system refuses to start; the message says what is wrong and what was seen."""


@dataclasses.dataclass(frozen=True)
class FaultEvent:
    """A safety event: ``time`` [s] of the Drake context, ``kind`` (``loop_stall``,
    ``stale_feedback``, ``nan_feedback``, ``nonfinite_command``), ``detail`` a human-readable sentence and
    ``action`` what the system did (``hold`` or ``limp``)."""
    time: float
    kind: str
    detail: str
    action: str

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------- limits

def firmware_limits(position_margin: float = 0.0) -> dict[str, np.ndarray]:
    """The four ``GroupCommand`` limit fields (model joint order), from ``daisy``.

    Position limits are widened by ``position_margin`` [rad] so that a command clamped onto a
    model limit plus a little tracking overshoot does not run into the firmware's stop.
    """
    m = float(position_margin)
    return {
        "position_limit_min": daisy.POSITION_LIMITS_LOWER - m,
        "position_limit_max": daisy.POSITION_LIMITS_UPPER + m,
        "effort_limit_min": -daisy.EFFORT_LIMITS,
        "effort_limit_max": daisy.EFFORT_LIMITS.copy(),
    }


def clamp_command(q_d: np.ndarray, v_d: np.ndarray, tau_ff: np.ndarray):
    """Clamp desired positions, velocities and feed-forward efforts to the model's limits."""
    q = np.clip(q_d, daisy.POSITION_LIMITS_LOWER, daisy.POSITION_LIMITS_UPPER)
    v = np.clip(v_d, -daisy.VELOCITY_LIMITS, daisy.VELOCITY_LIMITS)
    tau = np.clip(tau_ff, -daisy.EFFORT_LIMITS, daisy.EFFORT_LIMITS)
    return q, v, tau


def fault_command(action: str, q_hold: np.ndarray):
    """(position, velocity, effort) commanded after a fault.

    ``hold``: the positions measured when the fault tripped (not clamped: holding must not
    move a joint; the firmware limits still apply), zero velocity, zero feed-forward effort
    (the modules' position loops hold the robot where it stood). ``limp``: NaN in every field,
    which HEBI modules read as "no set point" and stop driving the joint.
    """
    n = len(q_hold)
    if action == "hold":
        return np.array(q_hold, float), np.zeros(n), np.zeros(n)
    if action == "limp":
        nan = np.full(n, np.nan)
        return nan, nan.copy(), nan.copy()
    raise ValueError(f"on_fault: expected one of {ON_FAULT_CHOICES}, got {action!r}")


# --------------------------------------------------------------------------- the loop's clock

MIN_SPACING_FRACTION = 0.7   # ticks closer than this x the period (catching up) send nothing
BURST_WINDOW_S = 0.1


class LoopStats:
    """The control loop on the wall clock: when commands went out, gaps between them, bursts.

    ``stall(now)`` names a stall (more than one command lifetime since the last command: the
    modules dropped their set points); ``too_soon(now, spacing)`` says a tick comes faster than
    the rate (the simulator catching up after a stall) and should send nothing."""

    def __init__(self, lifetime_s: float):
        self.lifetime_s = lifetime_s
        self.last = None
        self.first = None
        self.gaps: list[float] = []
        self.gap_at: list[float] = []  # wall seconds since the first command, at each gap's end
        self.window: list[float] = []
        self.burst_max = 0
        self.skipped = 0
        self.fault_sent = False

    def stall(self, now: float) -> str | None:
        if self.last is None:
            return None
        gap = now - self.last
        if gap > self.lifetime_s:
            return (f"the control loop stalled: {gap * 1e3:.0f} ms without a command "
                    f"(command lifetime {self.lifetime_s * 1e3:.0f} ms)")
        return None

    def too_soon(self, now: float, spacing: float) -> bool:
        return self.last is not None and now - self.last < spacing

    def sent(self, now: float) -> None:
        if self.last is not None:
            self.gaps.append(now - self.last)
            self.gap_at.append(now - self.first)
        else:
            self.first = now
        self.last = now
        self.window = [t for t in self.window if t > now - BURST_WINDOW_S] + [now]
        self.burst_max = max(self.burst_max, len(self.window))

    def summary(self) -> dict:
        g = np.asarray(self.gaps, float)
        return {"command_gap_max_ms": float(g.max() * 1e3) if g.size else 0.0,
                "command_gap_p99_ms": float(np.percentile(g, 99) * 1e3) if g.size else 0.0,
                "command_gaps_over_lifetime": int(np.sum(g > self.lifetime_s)),
                "burst_max_commands_per_100ms": int(self.burst_max),
                "catch_up_ticks_skipped": int(self.skipped),
                "command_gaps_over_20ms": int(np.sum(g > 0.020)),
                # the five longest, as [seconds since the first command, gap in ms]: to line
                # them up with the run log's events (a replan, a map update)
                "command_gaps_longest": [[round(self.gap_at[i], 3), round(float(g[i]) * 1e3, 1)]
                                         for i in np.argsort(g)[::-1][:5]] if g.size else []}


# --------------------------------------------------------------------------- watchdog

def feedback_problem(q, v, tau) -> str | None:
    """None if q, v, tau are all finite, else a sentence naming the bad fields and joints."""
    bad = []
    for name, x in (("q", q), ("v", v), ("tau", tau)):
        idx = np.flatnonzero(~np.isfinite(np.asarray(x, float)))
        if idx.size:
            bad.append(f"{name} at joints {idx.tolist()}")
    return ("non-finite feedback: " + "; ".join(bad)) if bad else None


def watchdog_fault(now: float, t_last_good: float, lifetime_s: float) -> str | None:
    """A sentence if no good feedback arrived for one command lifetime, else None."""
    age = now - t_last_good
    if age >= lifetime_s - 1e-9:
        return (f"no fresh feedback for {age * 1e3:.1f} ms "
                f"(command lifetime {lifetime_s * 1e3:.0f} ms)")
    return None


# --------------------------------------------------------------------------- start checks

def missing_modules(family: str, names: list[str], seen: list[tuple[str, str]]) -> list[str]:
    """Expected names not among the (family, name) pairs the lookup saw."""
    have = {(f, n) for f, n in seen}
    return [n for n in names if (family, n) not in have]


def describe_lookup_failure(family: str, names: list[str], seen: list[tuple[str, str]]) -> str:
    """The error text when ``get_group_from_names`` found no group."""
    missing = missing_modules(family, names, seen)
    seen_txt = ", ".join(f"{f}/{n}" for f, n in sorted(seen)) or "nothing"
    if missing:
        head = (f"{len(missing)} of {len(names)} modules of family {family!r} not found: "
                + ", ".join(missing))
    else:
        head = (f"all {len(names)} modules of family {family!r} are listed by the lookup, "
                "but no group could be formed (stale entries? try again, or reset the lookup)")
    return f"{head}; the lookup saw {len(seen)} module(s): {seen_txt}"


def parse_actuator_type(text) -> str | None:
    """Canonical actuator type ('X8-9', 'X8-16') found in a module's info string, or None."""
    if not text:
        return None
    m = _TYPE_PATTERN.search(str(text))
    return f"{m.group(1).upper()}{m.group(2)}-{m.group(3)}" if m else None


def reported_actuator_types(info, fields=ACTUATOR_TYPE_FIELDS) -> list[str | None] | None:
    """Per-module actuator types from a hebi-py ``GroupInfo`` (or any object with the same
    list-valued attributes). For each module the first of ``fields`` that names a type wins.
    None when ``info`` is None (the imitation group answers no info request)."""
    if info is None:
        return None
    columns = []
    for f in fields:
        try:
            col = getattr(info, f)
        except Exception:  # a field hebi-py or the firmware does not provide
            col = None
        if col is not None:
            columns.append(list(col))
    if not columns:
        return None
    n = max(len(c) for c in columns)
    out: list[str | None] = []
    for i in range(n):
        parsed = [parse_actuator_type(c[i]) for c in columns if i < len(c)]
        out.append(next((p for p in parsed if p), None))
    return out


def actuator_type_mismatches(reported: list[str | None], names: list[str],
                             expected=None) -> list[str]:
    """One sentence per module whose reported type differs from ``daisy.ACTUATOR_TYPES``
    (``expected``: per-module types, default the Daisy pattern repeated for each leg).
    A module reporting no type counts as a mismatch: the check cannot be passed by silence."""
    if expected is None:
        expected = [daisy.ACTUATOR_TYPES[i % daisy.JOINTS_PER_LEG] for i in range(len(names))]
    problems = []
    if len(reported) != len(names):
        problems.append(f"module info lists {len(reported)} modules, expected {len(names)}")
    for name, want, got in zip(names, expected, reported):
        if got != want:
            problems.append(f"{name}: expected {want}, module reports {got or 'no type'}")
    return problems
