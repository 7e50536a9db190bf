"""Contact state estimation: the contact array B = [C_0 .. C_5] (thesis 5.3.7-5.3.10, eqs. 3-7).

Stage: perception, between the end-effector observer and the EFSM. Two of the thesis' three
estimators are implemented (the 3D-vision one, eq. 5, needs an elevation map we do not have):

* ``"grf"`` (eq. 6): a foot is in contact when the normal force of the ground on it in B,
  ``F_B[z]``, exceeds ``f_c`` (0 N in the thesis). Optionally with hysteresis: contact turns on
  above ``f_on`` and off below ``f_off`` (``f_off <= f_on``), which keeps noise around a single
  threshold from toggling B while a foot is loaded lightly;
* ``"sensor"`` (eq. 7): a foot-mounted contact sensor's analog reading ``R_i`` above its own
  threshold ``r_c[i]``.

:class:`ContactEstimator` holds B in discrete state, updated at ``rate_hz`` (250 Hz, the EFSM's
rate); its ``contact`` output is that state (6 values 0.0/1.0), so it adds no direct feedthrough.

:class:`ContactSensorSim` (simulation only) stands in for the foot sensors: it reads the plant's
``ContactResults``, sums the force of everything else on each foot (hydroelastic forces are
reported on the body of geometry M, point-pair forces on body B: the sign is flipped when the
foot is the other side), and maps the force magnitude through a saturating curve
``full_scale * (1 - exp(-|f| / saturation_force))`` plus seeded Gaussian noise. Noise for
sample k = floor(t * rate_hz) comes from ``default_rng([seed, tag, k])``: the output is a pure
function of the context, reproducible bit for bit.
"""

import dataclasses
import math

import numba
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import LeafSystem

from tercap_drake.config import MAX_RATE_HZ, MAX_SEED, field
from tercap_drake.robot.daisy import NUM_LEGS

_SENSOR_STREAM = 0xC0CA  # separates the sensor's random stream from other seeded sims
MODES = ("grf", "sensor")


@dataclasses.dataclass
class ContactConfig:
    """Contact estimator (eqs. 6, 7). Forces in N; sensor thresholds in reading units."""
    mode: str = "grf"
    rate_hz: float = field(250.0, rule="positive", max=MAX_RATE_HZ)
    f_c: float = field(0.0, rule="non-negative")
    hysteresis: bool = False
    f_on: float = field(5.0, rule="non-negative")
    f_off: float = field(1.0, rule="non-negative")
    # Contact ends only after this many consecutive samples without it (1: at once). A landing
    # foot's estimate can dip for a tick as the leg decelerates on a light first contact; one
    # such dip must not end the footfall (it would start a new sequence at the next tick).
    release_samples: int = field(1, max=10_000)
    r_c: list[float] = field(factory=lambda: [0.1] * NUM_LEGS, rule="non-negative")

    def validate(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"ContactConfig.mode '{self.mode}' is unknown (use {' or '.join(MODES)})")
        if self.rate_hz <= 0:
            raise ValueError(f"ContactConfig.rate_hz must be positive, got {self.rate_hz}")
        if self.hysteresis and self.f_off > self.f_on:
            raise ValueError(f"ContactConfig: f_off ({self.f_off}) must not exceed f_on ({self.f_on})")
        if int(self.release_samples) < 1:
            raise ValueError(f"ContactConfig.release_samples must be >= 1, got {self.release_samples}")
        if len(self.r_c) != NUM_LEGS:
            raise ValueError(f"ContactConfig.r_c needs {NUM_LEGS} thresholds, got {len(self.r_c)}")


@dataclasses.dataclass
class ContactSensorConfig:
    """Simulated foot contact sensor: reading = full_scale (1 - exp(-|f| / saturation_force))
    + N(0, noise_std), clipped to [0, full_scale]. With the defaults the estimator's r_c = 0.1
    corresponds to about 2.1 N."""
    full_scale: float = field(1.0, rule="positive")
    saturation_force: float = field(20.0, rule="positive")
    noise_std: float = field(0.01, rule="non-negative")
    rate_hz: float = field(250.0, rule="positive", max=MAX_RATE_HZ)
    seed: int = field(0, max=MAX_SEED)


# --------------------------------------------------------------------------- pure core

def contact_from_grf(fz, previous=None, *, f_c: float = 0.0, hysteresis: bool = False,
                     f_on: float = 5.0, f_off: float = 1.0) -> np.ndarray:
    """Eq. 6: booleans C_i from normal forces ``fz`` (6). With ``hysteresis`` a foot that was
    in contact (``previous``) stays so until ``fz < f_off``; one that was not needs ``fz > f_on``."""
    fz = np.asarray(fz, float)
    if not hysteresis:
        return fz > f_c
    prev = np.zeros(fz.shape, bool) if previous is None else np.asarray(previous, bool)
    return np.where(prev, fz >= f_off, fz > f_on)


def contact_from_sensor(readings, r_c) -> np.ndarray:
    """Eq. 7: booleans C_i = R_i > r_c[i]."""
    return np.asarray(readings, float) > np.asarray(r_c, float)


def estimate_contact(config: ContactConfig, signal, previous=None) -> np.ndarray:
    """One estimator update: ``signal`` is F_B (18, mode grf) or the sensor readings (6)."""
    if config.mode == "grf":
        fz = np.asarray(signal, float).reshape(NUM_LEGS, 3)[:, 2]
        return contact_from_grf(fz, previous, f_c=config.f_c, hysteresis=config.hysteresis,
                                f_on=config.f_on, f_off=config.f_off)
    return contact_from_sensor(signal, config.r_c)


def unknown_legs(config: ContactConfig, signal) -> np.ndarray:
    """Legs whose signal (F_B's normal force, or the sensor reading) is NaN or infinite: their
    contact is unknown, not 0 (the estimator outputs NaN for them)."""
    if config.mode == "grf":
        return ~np.isfinite(np.asarray(signal, float).reshape(NUM_LEGS, 3)[:, 2])
    return ~np.isfinite(np.asarray(signal, float))


def release_after(c_raw, previous, misses, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Debounce the end of contact: a foot that was in contact (``previous``) stays so until
    ``n`` consecutive raw samples say otherwise. ``misses`` counts them per leg; returns
    (C, misses)."""
    c_raw, prev = np.asarray(c_raw, bool), np.asarray(previous, bool)
    misses = np.where(prev & ~c_raw, np.asarray(misses, int) + 1, 0)
    c = c_raw | (prev & (misses < n))
    return c, np.where(c & ~c_raw, misses, 0)


def estimator_update(config: ContactConfig, signal, previous, misses) -> tuple[np.ndarray, np.ndarray]:
    """One tick of the estimator as the system runs it: (B, misses) from the signal (F_B or the
    sensor readings), the previous B (NaN: unknown, read as no contact) and the miss counts.
    ``estimate_contact``, ``release_after`` and ``unknown_legs`` in one compiled pass (B is NaN
    where the signal is not finite); the three numpy steps cost ~0.06 ms a tick in the loop."""
    # (writable copies: a read-only array would make numba compile the kernel again, in the loop)
    signal, previous, misses = np.array(signal, float), np.array(previous, float), np.array(misses, float)
    n = 3 * NUM_LEGS if config.mode == "grf" else NUM_LEGS
    if signal.shape != (n,) or previous.shape != (NUM_LEGS,) or misses.shape != (NUM_LEGS,):
        raise ValueError(f"estimator_update: signal must hold {n} values ({config.mode}), previous and misses "
                         f"{NUM_LEGS}; got {signal.shape}, {previous.shape}, {misses.shape}")
    return _estimator_update(signal, config.mode == "grf", previous, misses,
                             float(config.f_c), bool(config.hysteresis), float(config.f_on), float(config.f_off),
                             np.asarray(config.r_c, float), int(config.release_samples))


@numba.njit(cache=True, nogil=True)
def _estimator_update(signal, grf, previous, misses, f_c, hysteresis, f_on, f_off, r_c, n):
    out = np.empty(NUM_LEGS)
    missed = np.empty(NUM_LEGS)
    for i in range(NUM_LEGS):
        x = signal[3 * i + 2] if grf else signal[i]
        prev = previous[i] > 0.5
        if not grf:
            raw = x > r_c[i]
        elif hysteresis:
            raw = x >= f_off if prev else x > f_on
        else:
            raw = x > f_c
        m = misses[i] + 1.0 if (prev and not raw) else 0.0
        c = raw or (prev and m < n)
        missed[i] = m if (c and not raw) else 0.0
        out[i] = (1.0 if c else 0.0) if math.isfinite(x) else math.nan
    return out, missed


def warm_up_kernels() -> float:
    """Load the estimator's compiled tick before a real-time clock starts (seconds taken)."""
    import time
    t0 = time.perf_counter()
    # (one call: both modes compile to the same signature)
    estimator_update(ContactConfig(), np.zeros(3 * NUM_LEGS), np.zeros(NUM_LEGS), np.zeros(NUM_LEGS))
    return time.perf_counter() - t0


def contact_forces(contact_results: ContactResults, points: bool = False):
    """Every force in ``contact_results`` on both geometries of its pair: (ids_on, ids_other,
    f (n, 3) on ``ids_on``'s body in W, and with ``points`` where it acts (n, 3), else None).
    Hydroelastic forces act on the body of ``id_M`` (at the surface's centroid), point-pair forces
    on body B. One pass over Drake's accessors (each a ~1 us pybind call) and arrays afterwards:
    the replay's force arrows and the run's ground truth read it 32 and 250 times a second."""
    on, other, f, p = [], [], [], []
    for i in range(contact_results.num_hydroelastic_contacts()):
        info = contact_results.hydroelastic_contact_info(i)
        s = info.contact_surface()
        m, n = s.id_M(), s.id_N()
        on += (m, n)
        other += (n, m)
        f.append(info.F_Ac_W().translational())
        if points:
            p.append(s.centroid())
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        pair = info.point_pair()
        on += (pair.id_B, pair.id_A)
        other += (pair.id_A, pair.id_B)
        f.append(info.contact_force())
        if points:
            p.append(info.contact_point())
    F = np.repeat(np.asarray(f, float).reshape(-1, 3), 2, axis=0)
    F[1::2] *= -1.0  # the other geometry of each pair feels the opposite force
    P = np.repeat(np.asarray(p, float).reshape(-1, 3), 2, axis=0) if points else None
    return on, other, F, P


def foot_forces_W(contact_results: ContactResults, foot_of_geometry: dict) -> np.ndarray:
    """Net force of the surroundings on each foot in W (6x3), from Drake ContactResults.

    ``foot_of_geometry`` maps each foot's collision GeometryId to its leg (see
    :func:`contact_forces` for the sign conventions)."""
    on, _, f, _ = contact_forces(contact_results)
    leg = np.fromiter((foot_of_geometry.get(g, -1) for g in on), int, len(on))
    return sum_by_leg(leg, f, NUM_LEGS)


def sum_by_leg(leg: np.ndarray, values: np.ndarray, num_legs: int) -> np.ndarray:
    """Rows of ``values`` (n, k) summed per ``leg`` (n ints; negative: dropped): (num_legs, k)."""
    keep = leg >= 0
    values = np.asarray(values, float)[keep]  # (n, k)
    out = np.zeros((num_legs, values.shape[1]))
    for j in range(values.shape[1]):
        out[:, j] = np.bincount(leg[keep], weights=values[:, j], minlength=num_legs)[:num_legs]
    return out


def sensor_readings(force_magnitude, config: ContactSensorConfig, k: int) -> np.ndarray:
    """Analog readings of sample ``k`` for force magnitudes [N] (6)."""
    f = np.asarray(force_magnitude, float)
    clean = config.full_scale * (1.0 - np.exp(-f / config.saturation_force))
    if config.noise_std > 0:
        rng = np.random.default_rng([int(config.seed), _SENSOR_STREAM, int(k)])
        clean = clean + config.noise_std * rng.standard_normal(f.shape)
    return np.clip(clean, 0.0, config.full_scale)


# --------------------------------------------------------------------------- systems

class ContactEstimator(LeafSystem):
    """B from GRFs or contact sensors. Input ``F_B`` (18, mode ``grf``) or ``contact_sensor``
    (6, mode ``sensor``): only the selected mode's port is declared. Output ``contact`` (6)."""

    def __init__(self, config: ContactConfig = ContactConfig()):
        super().__init__()
        config.validate()
        self.config = config
        if config.mode == "grf":
            self._u = self.DeclareVectorInputPort("F_B", 3 * NUM_LEGS)
        else:
            self._u = self.DeclareVectorInputPort("contact_sensor", NUM_LEGS)
        self._xd = self.DeclareDiscreteState(NUM_LEGS)
        self._misses = self.DeclareDiscreteState(NUM_LEGS)  # samples without contact, per leg
        # An unrestricted update (not a discrete one) so the estimator reads its input before
        # the other stages' updates at the same tick, as the EFSM and the run logger do: a
        # discrete update would see joint torques already moved by the gait controller's new
        # set point, and a replayed log could not reproduce it.
        self.DeclareInitializationUnrestrictedUpdateEvent(self._update)
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / config.rate_hz, 0.0, self._update)
        self.DeclareStateOutputPort("contact", self._xd)

    def _update(self, context, state):
        # Non-finite feedback: contact unknown (NaN). The EFSM reads it as no contact, but not as
        # the foot seen in the air, so a stance resumed after the burst is no landing.
        c, misses = estimator_update(self.config, self._u.Eval(context), context.get_discrete_state(self._xd).value(),
                                     context.get_discrete_state(self._misses).value())
        state.get_mutable_discrete_state(self._xd).SetFromVector(c)
        state.get_mutable_discrete_state(self._misses).SetFromVector(misses)


class ContactSensorSim(LeafSystem):
    """Simulated foot contact sensors. Constructed with the plant and the BodyIndex of the body
    carrying each foot (leg order); every collision geometry of those bodies is that leg's foot.
    Input ``contact_results`` (ContactResults), output ``contact_sensor`` (6 readings)."""

    def __init__(self, plant, foot_bodies, config: ContactSensorConfig = ContactSensorConfig()):
        super().__init__()
        if len(foot_bodies) != NUM_LEGS:
            raise ValueError(f"ContactSensorSim needs {NUM_LEGS} foot bodies, got {len(foot_bodies)}")
        self.config = config
        self.foot_of_geometry = {}
        for leg, b in enumerate(foot_bodies):
            gids = plant.GetCollisionGeometriesForBody(plant.get_body(b))
            if not gids:
                raise ValueError(f"ContactSensorSim: body {plant.get_body(b).name()} of leg {leg} "
                                 "has no collision geometry")
            self.foot_of_geometry.update({g: leg for g in gids})
        u = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareVectorOutputPort("contact_sensor", NUM_LEGS, self.CalcContactSensor,
                                     prerequisites_of_calc={u.ticket(), self.time_ticket()})

    def CalcContactSensor(self, context, output):
        F = foot_forces_W(self.get_input_port(0).Eval(context), self.foot_of_geometry)
        k = int(np.floor(context.get_time() * self.config.rate_hz + 1e-9))
        output.SetFromVector(sensor_readings(np.linalg.norm(F, axis=1), self.config, k))
