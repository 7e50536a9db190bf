"""Stiffness extractor: one footfall sequence -> one foothold measurement (thesis 5.4, eqs. 8-9).

Stage: perception, after the EFSM. For each completed FootfallSequence:

1. displacement into the terrain relative to the latched footfall height, ``dz = R_z - z``
   (eq. 8; positive as the foot sinks);
2. pre-regression checks (5.4.2), in the thesis' order:

   * Check 1, ``incomplete``: no LND or no WAS samples (fewer than ``min_lnd_samples`` /
     ``min_was_samples``, 1 each as in the thesis): a missed transition. The EFSM's recovery
     edges emit such sequences (cut short in LND, or begun at an unseen touch-down, which
     records no LND samples). One LND sample is enough because a gait without double support
     leaves LND after a tick or two; ``min_fit_samples`` guards the regression itself;
   * Check 2, ``excessive_duration``: LND + WAS lasted longer than ``max_duration_factor`` x
     ``half_cycle``. LND + WAS spans about half a gait cycle (touch-down to the other tripod's
     touch-down). Both come from the gait actually run (:class:`GaitTiming`, derived, not
     configuration keys): ``half_cycle = period / 2 + double_support`` (1.5 s for the default
     gait, as the thesis' half cycle), plus ``wait_allowance``, the longest a weight shift may
     wait for a landing foot to reach the ground (``GaitConfig.probe_depth / probe_speed``, 1 s),
     because a stance that outlasted such a wait is still a clean measurement;
   * Check 3, rigid surface: the extension ``max(dz) - min(dz)`` over the sequence is below
     ``rigid_extension`` (4 mm: a foot sinks < 2 mm into floor or planks and centimetres into a
     mattress). Such footfalls are *accepted* as rigid with rho = 0 and no regression, provided
     the foot was pressed: a peak GRF below ``rigid_min_force`` (40 N, about 60 % of a tripod's
     share of Daisy's weight) is rejected as ``light_load`` instead. Measured: every rigid
     reading on planks and plates peaked at 85 N or more, while the soft footfalls read rigid
     inside the mattress were a foot re-touching its own pit at 24-30 N;
   * Check 4, ``discontinuity``: a time gap above ``max_time_gap`` or a sample-to-sample jump of
     the GRF above ``max_force_jump`` or of dz above ``max_displacement_jump``. A jump is kept
     (``fit = "kinked"``) when the ramp's fit is at least ``kink_ratio`` (2) times as stiff as
     the leg's reference: a foot that meets a buried object part-way through its stance steps
     in force, and rejecting it threw away the footfalls that found the object (issue 20);
     a jump on a ramp as soft as the terrain stays a rejection;
3. a least-squares line F = K dz + b over the window from touch-down (first LND sample) to the
   weight-acceptance peak of the GRF (5.4.3; see :func:`fit_window` for how the peak is read), rejected as ``short_fit_window`` or ``degenerate_fit``
   when it cannot be fitted, ``non_finite_stiffness`` / ``negative_stiffness`` (K <= 0), then
   by the quality gates ``rse`` (RSE = sqrt(SSR / (n - 2)) > 35) and ``mse`` (SSR / n > 85);
   before the fit, a ramp that sank at least ``buried_min_extension`` (6 mm) but whose loaded
   part (force above ``buried_fraction`` = 40% of its peak) extends less than
   ``buried_max_loaded`` (2 mm) is rigid too (``buried_check``): the foot sank into a soft layer
   and then stood on something hard under it (a buried plate). Measured with the handover gait
   on majority_mattress: on a plate 2 cm under the surface the foot sinks 6-8 mm at 10-25 N
   (up to ~25% of the peak), then 0-0.4 mm while the load climbs; on the mattress the part above
   40% of the peak still sinks > 10 mm, also when the ramp ends in a load step (the other tripod
   lifting) that a 65% fraction would take for a plate. One line fits such a kinked ramp badly, so
   without this check the quality gates would reject exactly the footfalls that found the object;
   likewise a fit that fails the gates but is at least ``stiff_ratio`` (2) times as stiff as the
   leg's reference is kept (``fit = "stiff"``): its rho is small whatever the fit's error;
4. the score rho = min(t_k[leg] / K, 1) (eq. 9), t_k the per-leg mattress stiffness of the
   stiffness scale: an installed scale (``tercap calibrate --install``), else the package's
   models/stiffness_scale.yaml (the simulated Daisy's own calibration on the mattress), else
   ``t_k`` (the thesis' Table 5 means by default; :func:`resolve_stiffness_scale`).

Beyond the thesis, for ground the robot was not calibrated on (``scale: online``, the
default; docs/unseen-terrain.md): the file's t_k is only the prior. The extractor keeps a
:class:`TerrainReference` of the last ``scale_window`` soft readings (accepted, linear fits) and
scores each footfall with t_k times their median K / t_k (:func:`online_t_k`), so the majority
ground reads rho ~1 whatever its stiffness (a 0.1 m mattress reads 1.35 x as stiff as the 0.2 m
one the scale was calibrated on) and a buried plate, several times stiffer, still reads low.
The same reference makes Check 3 and the buried check relative: their millimetre thresholds
shrink to ``rigid_relative`` / ``buried_relative`` of the terrain's median soft sinkage when that
is smaller, so a stiff soft layer is not called rigid. ``scale: calibrated`` is the thesis.

The stiffness scale file (``models/stiffness_scale.yaml``, written by the calibration command)::

    t_k: [2075.0, 2322.0, 2457.0, 2646.0, 2272.0, 2303.0]   # N/m, leg order
    source: "what produced it"
    per_leg: [{mean: ..., sd: ..., min: ..., max: ..., count: ...}, ...]   # optional, 6 entries
"""

import dataclasses
import math
import pathlib

import numpy as np
import yaml
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from tercap_drake.config import ConfigError, MAX_RATE_HZ, field, load_typed
from tercap_drake.messages import (
    OUTBOX_LENGTH,
    FootfallSequence,
    FootholdMeasurement,
    Message,
    Phase,
    newer_than,
    push_outbox,
)
from tercap_drake.robot.daisy import NUM_LEGS
from tercap_drake.robot.scenario import MODELS_DIR

THESIS_T_K = [2075.0, 2322.0, 2457.0, 2646.0, 2272.0, 2303.0]  # Table 5 means, N/m
DEFAULT_SCALE_FILE = MODELS_DIR / "stiffness_scale.yaml"   # the package's (calibrated on the reference mattress)


def installed_scale_file() -> pathlib.Path:
    """Where ``tercap calibrate --install`` puts a scale that replaces the package's for this
    user: ``$TERCAP_DATA_DIR/stiffness_scale.yaml`` (default ``$XDG_DATA_HOME/tercap``, i.e.
    ``~/.local/share/tercap``)."""
    import os
    base = os.environ.get("TERCAP_DATA_DIR") or pathlib.Path(
        os.environ.get("XDG_DATA_HOME") or pathlib.Path.home() / ".local" / "share") / "tercap"
    return pathlib.Path(base) / "stiffness_scale.yaml"

SCALES = ("online", "calibrated")

REJECT_REASONS = {
    "incomplete": "Check 1: no (or too few) LND or WAS samples (a missed EFSM transition)",
    "excessive_duration": "Check 2: the sequence lasted longer than max_duration_factor x the gait's half cycle + its longest wait",
    "non_finite_samples": "the sequence holds NaN or infinite heights or forces",
    "light_load": "Check 3: barely sank, but the GRF peaked below rigid_min_force, too light to call it rigid",
    "discontinuity": "Check 4: a time gap or a jump in GRF or displacement",
    "short_fit_window": "fewer than min_fit_samples from touch-down to the WAS peak GRF",
    "degenerate_fit": "no displacement variation in the fit window",
    "non_finite_stiffness": "the regression gave a NaN or infinite stiffness",
    "negative_stiffness": "the regressed stiffness K is zero or negative",
    "rse": "residual standard error above max_rse",
    "mse": "mean squared error above max_mse",
}


@dataclasses.dataclass
class StiffnessExtractorConfig:
    """Checks, gates and scale of the stiffness extractor (SI: m, s, N, N/m).

    ``scale_file``: ``"auto"`` loads an installed scale (``tercap calibrate --install``), else
    the package's models/stiffness_scale.yaml, else uses ``t_k``; ``""`` always uses ``t_k``;
    anything else is a path that must exist."""
    t_k: list[float] = field(factory=lambda: list(THESIS_T_K), rule="positive")
    scale_file: str = "auto"
    # "online": t_k follows the soft ground walked on, the scale file (or t_k) as its prior
    # (TerrainReference); "calibrated": the file's t_k throughout (the thesis).
    scale: str = "online"
    scale_window: int = field(60, rule="at least 1", max=100_000)   # soft readings the online scale looks back on
    scale_prior_weight: int = field(1, rule="non-negative", max=100_000)  # the prior counts as this many readings
    # Rigid and buried checks relative to this terrain's soft readings (TerrainReference): the
    # millimetre thresholds below shrink to these fractions of the median soft ramp's when that
    # is smaller (a stiffer soft layer sinks less), and never grow.
    rigid_relative: float = field(0.3, rule="non-negative", unlimited=True)
    buried_relative: float = field(0.25, rule="non-negative", unlimited=True)
    rate_hz: float = field(50.0, rule="positive", max=MAX_RATE_HZ)
    min_lnd_samples: int = field(1, rule="at least 1")
    min_was_samples: int = field(1, rule="at least 1")
    min_fit_samples: int = field(8, rule="at least 1")
    max_duration_factor: float = field(1.5, rule="positive", unlimited=True)
    rigid_extension: float = field(0.004, rule="positive")
    rigid_min_force: float = field(40.0, rule="non-negative")   # [N] a rigid reading needs a peak GRF at least this high
    max_time_gap: float = field(0.02, rule="positive", unlimited=True)
    max_force_jump: float = field(40.0, rule="positive", unlimited=True)
    max_displacement_jump: float = field(0.01, rule="positive", unlimited=True)
    peak_drop: float = field(0.1, rule="in (0, 1)")      # the loading ramp ends when the GRF falls 10% below its peak
    buried_check: bool = True   # rigid once loaded, under a soft layer (see extract): rho = 0
    buried_fraction: float = field(0.4, rule="in (0, 1)")   # "loaded": force above this fraction of the ramp's peak
    buried_min_extension: float = field(0.006, rule="non-negative")  # the buried check needs a ramp that sank this far [m]
    buried_max_loaded: float = field(0.002, rule="non-negative")     # ... and whose loaded part sank less than this [m]
    # A fit failing the gates is kept if K >= this x t_k (0: never). 2 (was 3): rho <= 0.5 is a
    # stiff call either way, and a plate under a soft layer reads 2-3 x (docs/terrain-physics.md).
    stiff_ratio: float = field(2.0, rule="non-negative", unlimited=True)
    kink_ratio: float = field(2.0, rule="non-negative", unlimited=True)     # a Check 4 jump is kept if K >= this x t_k (0: never)
    max_rse: float = field(35.0, rule="positive", unlimited=True)
    max_mse: float = field(85.0, rule="positive", unlimited=True)
    outbox_length: int = field(OUTBOX_LENGTH, rule="at least 1", max=100_000)


@dataclasses.dataclass
class LegScaleStats:
    """Table 5 statistics of one leg's accepted mattress stiffnesses [N/m]."""
    mean: float = math.nan
    sd: float = math.nan
    min: float = math.nan
    max: float = math.nan
    count: int = 0


@dataclasses.dataclass
class StiffnessScaleFile:
    t_k: list[float] = dataclasses.field(default_factory=list)
    source: str = ""
    per_leg: list[LegScaleStats] = dataclasses.field(default_factory=list)


# --------------------------------------------------------------------------- scale file

def load_stiffness_scale(path) -> StiffnessScaleFile:
    """Read a stiffness scale file; errors name the file and the key."""
    scale = load_typed(StiffnessScaleFile, path=path)
    if len(scale.t_k) != NUM_LEGS or not all(math.isfinite(v) and v > 0 for v in scale.t_k):
        raise ConfigError(f"{path}: t_k: expected {NUM_LEGS} positive stiffnesses, got {scale.t_k}")
    if scale.per_leg and len(scale.per_leg) != NUM_LEGS:
        raise ConfigError(f"{path}: per_leg: expected {NUM_LEGS} entries, got {len(scale.per_leg)}")
    return scale


def save_stiffness_scale(path, t_k, stats=(), source: str = "") -> pathlib.Path:
    """Write a stiffness scale file (``stats``: LegScaleStats per leg, or empty)."""
    t_k = [float(v) for v in t_k]
    if len(t_k) != NUM_LEGS or not all(math.isfinite(v) and v > 0 for v in t_k):
        raise ValueError(f"save_stiffness_scale: t_k must be {NUM_LEGS} positive stiffnesses, got {t_k}")
    data = {"t_k": t_k, "source": str(source),
            "per_leg": [{k: (int(v) if k == "count" else float(v)) for k, v in dataclasses.asdict(s).items()}
                        for s in stats]}
    from tercap_drake.runs.records import write_text  # whole or not at all: runs read it at start
    return write_text(path, "# TerCAP stiffness scale: per-leg mattress stiffness t_k [N/m] (thesis eq. 9, Table 5)\n"
                      + yaml.safe_dump(data, sort_keys=False))


def scale_from_measurements(measurements, source: str = ""):
    """Table 5 from accepted deformable measurements: returns (t_k = per-leg means, stats)."""
    stats, missing = [], []
    for leg in range(NUM_LEGS):
        K = np.array([m.K for m in measurements
                      if m.leg == leg and m.accepted and not m.rigid and math.isfinite(m.K)])
        if len(K) == 0:
            missing.append(leg)
            stats.append(LegScaleStats())
            continue
        stats.append(LegScaleStats(float(K.mean()), float(K.std(ddof=1)) if len(K) > 1 else 0.0,
                                   float(K.min()), float(K.max()), int(len(K))))
    if missing:
        raise ValueError(f"scale_from_measurements: no accepted deformable footfall for legs {missing}")
    return [s.mean for s in stats], stats


def resolve_stiffness_scale(config: StiffnessExtractorConfig):
    """The t_k the pipeline uses and where it came from: (t_k, source). ``scale_file: auto``
    takes an installed scale (``tercap calibrate --install``), else the package's, else ``t_k``."""
    if config.scale_file == "":
        return [float(v) for v in config.t_k], "config"
    if config.scale_file == "auto":
        path = next((p for p in (installed_scale_file(), DEFAULT_SCALE_FILE) if p.is_file()), None)
        if path is None:
            return [float(v) for v in config.t_k], "config"
    else:
        path = pathlib.Path(config.scale_file)
    return [float(v) for v in load_stiffness_scale(path).t_k], str(path)


# --------------------------------------------------------------------------- pure core

def displacement(sequence: FootfallSequence) -> np.ndarray:
    """Eq. 8: dz = R_z - z (positive into the terrain)."""
    return sequence.R[2] - np.asarray(sequence.z, float)


def fit_window(sequence: FootfallSequence, peak_drop: float = 0.1) -> slice:
    """Touch-down (first sample) to the weight-acceptance peak of the GRF, inclusive.

    The thesis fits up to "the maximum GRF in WAS" (5.4.3). On a walking robot the force can
    rise again late in WAS when the other tripod lands or the body lurches, which has nothing
    to do with this foot's loading; so the window ends at the first peak of the loading ramp:
    the running maximum of the GRF once the force has fallen ``peak_drop`` (a fraction) below
    it (peaks below 60% of the largest force of the sequence's first 80 % do not count; the last
    fifth is left out of that maximum because the other tripod's landing can push this foot
    hard just before TKO, which hid the acceptance peak of 4 of 225 calibration footfalls: the
    fit then took the whole stance, K ~1900 N/m instead of ~3100). When it never falls that
    far, this is the thesis' plain maximum (over LND and WAS)."""
    phase = np.asarray(sequence.phase)
    if not np.any(phase == Phase.WAS):
        return slice(0, 0)
    fz = np.asarray(sequence.fz, float)
    floor = 0.6 * float(np.max(fz[:max(1, int(0.8 * len(fz)))]))  # a wobble early in the ramp is not the peak
    best = 0
    for k in range(1, len(fz)):
        if fz[k] > fz[best]:
            best = k
        elif fz[k] < (1.0 - peak_drop) * fz[best] and fz[best] >= floor:
            break
    return slice(0, best + 1)


def fit_stiffness(dz, fz):
    """Least-squares F = K dz + b: returns (K, b, rse, mse)."""
    dz, fz = np.asarray(dz, float), np.asarray(fz, float)
    n = len(dz)
    A = np.vstack([dz, np.ones(n)]).T
    (K, b), *_ = np.linalg.lstsq(A, fz, rcond=None)
    ssr = float(np.sum((fz - (K * dz + b)) ** 2))
    return float(K), float(b), math.sqrt(ssr / (n - 2)) if n > 2 else math.nan, ssr / n


def _measurement(seq, id, *, K=math.nan, rse=math.nan, mse=math.nan, rho=math.nan, rigid=False,
                 reason="", fit=None, **read):
    t0 = float(seq.t[0]) if len(seq.t) else math.nan
    return FootholdMeasurement(id=int(id), time=t0, leg=int(seq.leg), sequence=int(seq.sequence),
                               x=float(seq.R[0]), y=float(seq.R[1]), K=float(K), rse=float(rse),
                               mse=float(mse), rho=float(rho), rigid=bool(rigid),
                               accepted=reason == "", reject_reason=reason,
                               fit=fit if fit is not None else ("linear" if reason == "" else ""),
                               **{k: float(v) for k, v in read.items()})


@dataclasses.dataclass(frozen=True)
class TerrainReference(Message):
    """What this terrain's soft footfalls have looked like so far: the online stiffness scale
    and the relative rigid checks read it (beyond the thesis, which calibrates once on a
    reference mattress, 5.4.4; a robot in the field walks on ground it was not calibrated on).

    Per soft reading (accepted, fitted linearly: not rigid, not a stiff fit), the ratio of its K
    to the leg's prior t_k, the ramp's sinkage and its loaded part's; the last ``window`` of each.
    One terrain factor for all legs (the median ratio) keeps the legs' calibrated differences
    (their kinematics) and adapts six times faster than six per-leg estimates would."""
    ratios: tuple = ()
    extensions: tuple = ()
    loaded: tuple = ()

    def add(self, m: FootholdMeasurement, prior_t_k: float, window: int) -> "TerrainReference":
        if not (m.accepted and m.fit == "linear" and math.isfinite(m.K) and m.K > 0):
            return self
        return TerrainReference((self.ratios + (m.K / prior_t_k,))[-window:],
                                (self.extensions + (m.extension,))[-window:],
                                (self.loaded + (m.loaded_extension,))[-window:])

    def factor(self, prior_weight: int = 1) -> float:
        """The terrain's stiffness relative to the prior scale: the median ratio, the prior
        counting as ``prior_weight`` readings of 1 (1.0 before any reading)."""
        values = (1.0,) * int(prior_weight) + self.ratios
        return float(np.median(values)) if values else 1.0

    def soft_extension(self) -> float:
        return float(np.nanmedian(self.extensions)) if self.extensions else math.nan

    def soft_loaded(self) -> float:
        return float(np.nanmedian(self.loaded)) if self.loaded else math.nan


def _shrunk(threshold: float, fraction: float, typical: float) -> float:
    """A millimetre threshold, made relative: no larger than ``fraction`` of what this terrain's
    soft footfalls typically read (``typical``, nan before any)."""
    return min(threshold, fraction * typical) if math.isfinite(typical) and fraction > 0 else threshold


@dataclasses.dataclass(frozen=True)
class GaitTiming:
    """What Check 2 needs of the gait: derived from the gait run (:meth:`of`), not set."""
    half_cycle: float = 0.75        # LND + WAS of a half cycle [s]
    wait_allowance: float = 0.0     # longest a weight shift may wait for a landing foot [s]

    @classmethod
    def of(cls, gait) -> "GaitTiming":
        """From a GaitConfig: swing + weight shift, and the probe's longest reach."""
        return cls(gait.period / 2 + gait.double_support,
                   gait.probe_depth / gait.probe_speed if gait.probe_speed > 0 else 0.0)


def _rejection_before_fit(seq, dz, c: StiffnessExtractorConfig, timing: GaitTiming):
    """Checks 1, 2 and 4 (Check 3, rigid, is decided by the caller between 2 and 4)."""
    phase = np.asarray(seq.phase)
    if (int(np.sum(phase == Phase.LND)) < max(c.min_lnd_samples, 1)
            or int(np.sum(phase == Phase.WAS)) < max(c.min_was_samples, 1)
            or not len(seq.t) == len(seq.z) == len(seq.fz) == len(phase)):
        return "incomplete"
    if float(seq.t[-1] - seq.t[0]) > c.max_duration_factor * timing.half_cycle + timing.wait_allowance:
        return "excessive_duration"
    if not (np.all(np.isfinite(dz)) and np.all(np.isfinite(seq.fz)) and np.all(np.isfinite(seq.t))):
        return "non_finite_samples"
    return None


def _discontinuous(seq, dz, c: StiffnessExtractorConfig) -> str:
    """Check 4: "gap" (samples missing: nothing to read), "jump" (a step in GRF or dz), or ""."""
    if np.max(np.diff(seq.t)) > c.max_time_gap:
        return "gap"
    if np.max(np.abs(np.diff(seq.fz))) > c.max_force_jump or np.max(np.abs(np.diff(dz))) > c.max_displacement_jump:
        return "jump"
    return ""


def extract(sequence: FootfallSequence, config: StiffnessExtractorConfig = StiffnessExtractorConfig(),
            *, timing: GaitTiming = GaitTiming(), t_k=None, id: int | None = None,
            reference: TerrainReference | None = None) -> FootholdMeasurement:
    """One footfall's measurement (module docstring). ``timing``: the gait's (Check 2); ``t_k``
    defaults to ``config.t_k`` (the core reads no file; see :func:`resolve_stiffness_scale`);
    ``id`` to the sequence's id; ``reference``: this terrain's soft readings so far, which make
    the rigid and buried checks relative (``rigid_relative``, ``buried_relative``; None: the
    millimetre thresholds as they are)."""
    c = config
    t_k = c.t_k if t_k is None else t_k
    id = sequence.id if id is None else id
    ref = reference if reference is not None else TerrainReference()
    dz = displacement(sequence)
    reason = _rejection_before_fit(sequence, dz, c, timing)
    if reason:
        return _measurement(sequence, id, reason=reason)
    peak = float(np.max(sequence.fz))
    pressed = peak >= c.rigid_min_force
    t_leg = float(t_k[sequence.leg])   # this leg's reference stiffness
    read = dict(extension=float(np.max(dz) - np.min(dz)), peak_force=peak, t_k=t_leg)
    if read["extension"] < _shrunk(c.rigid_extension, c.rigid_relative, ref.soft_extension()):  # Check 3: rigid
        if not pressed:
            return _measurement(sequence, id, reason="light_load", **read)
        return _measurement(sequence, id, rho=0.0, rigid=True, fit="rigid", **read)
    jump = _discontinuous(sequence, dz, c)
    if jump == "gap" or (jump and not c.kink_ratio > 0):
        return _measurement(sequence, id, reason="discontinuity", **read)
    w = fit_window(sequence, c.peak_drop)
    dzw, fzw = dz[w], np.asarray(sequence.fz, float)[w]
    if len(dzw) < max(c.min_fit_samples, 3):
        return _measurement(sequence, id, reason="short_fit_window", **read)
    ext, loaded = float(np.ptp(dzw)), loaded_extension(dzw, fzw, c.buried_fraction)
    read.update(extension=ext, loaded_extension=loaded)
    # A linear spring spends (1 - buried_fraction) of its displacement on the loaded part; a foot
    # standing on a plate under a soft layer spends almost none.
    if (c.buried_check and not jump and pressed and ext >= c.buried_min_extension
            and loaded < _shrunk(c.buried_max_loaded, c.buried_relative, ref.soft_loaded())
            and loaded < 0.15 * ext):
        # Check 3 extended: the foot sank into a soft layer, then stood on something rigid.
        return _measurement(sequence, id, rho=0.0, rigid=True, fit="buried_rigid", **read)
    if ext <= 0.0:
        return _measurement(sequence, id, reason="degenerate_fit", **read)
    K, _, rse, mse = fit_stiffness(dzw, fzw)
    stats = dict(K=K, rse=rse, mse=mse, **read)
    if not math.isfinite(K):
        return _measurement(sequence, id, reason="non_finite_stiffness", **stats)
    if K <= 0.0:
        return _measurement(sequence, id, reason="negative_stiffness", **stats)
    rho = min(t_leg / K, 1.0)
    if jump:
        # A step in the ramp is a glitch on soft ground, but on a foot that meets something hard
        # part-way (soft layer, then a buried plate) it is the object itself: kept when the ramp
        # is at least kink_ratio x as stiff as the leg's reference (rho <= 1 / kink_ratio).
        if K >= c.kink_ratio * t_leg:
            return _measurement(sequence, id, rho=rho, fit="kinked", **stats)
        return _measurement(sequence, id, reason="discontinuity", **stats)
    gate = "rse" if rse > c.max_rse else "mse" if mse > c.max_mse else ""
    if gate and c.stiff_ratio > 0 and K >= c.stiff_ratio * t_leg:
        # Far stiffer than the reference: the fit is poor (a kinked ramp: soft layer, then
        # something hard), but no fit error turns K >= 2 t_k into "as soft as the mattress".
        return _measurement(sequence, id, rho=rho, fit="stiff", **stats)
    if gate:
        return _measurement(sequence, id, reason=gate, **stats)
    return _measurement(sequence, id, rho=rho, **stats)


def loaded_extension(dz, fz, fraction: float = 0.5) -> float:
    """How far the foot still sinks while the force climbs from ``fraction`` of its peak to the
    peak [m]: a few millimetres when something hard lies under a soft layer."""
    loaded = fz >= fraction * float(np.max(fz))
    return float(np.ptp(dz[loaded])) if loaded.any() else math.nan


# --------------------------------------------------------------------------- system

@dataclasses.dataclass(frozen=True)
class _ExtractorMemory(Message):
    last_sequence_id: int = 0
    next_id: int = 1
    outbox: tuple = ()
    reference: TerrainReference = TerrainReference()


def online_t_k(prior_t_k, reference: TerrainReference, config: StiffnessExtractorConfig) -> list[float]:
    """The scale the next footfall is scored with: the prior's per-leg t_k times the terrain
    factor (``scale: online``), or the prior itself (``scale: calibrated``)."""
    if config.scale != "online":
        return list(prior_t_k)
    f = reference.factor(config.scale_prior_weight)
    return [f * float(v) for v in prior_t_k]


class StiffnessExtractor(LeafSystem):
    """Input ``footfall_sequences`` (outbox of FootfallSequence), output
    ``foothold_measurements`` (outbox of FootholdMeasurement, ids 1, 2, ...). Polls its input at
    ``rate_hz`` and handles every sequence newer than the last one it saw. The stiffness scale
    file is resolved once, at construction (``t_k``, ``scale_source``); with ``scale: online``
    it is the prior of the scale each footfall is scored with (:func:`online_t_k`; the
    TerrainReference is discrete state, so a fresh context starts from the prior)."""

    def __init__(self, config: StiffnessExtractorConfig = StiffnessExtractorConfig(),
                 timing: GaitTiming = GaitTiming()):
        super().__init__()
        self.config, self.timing = config, timing
        self.t_k, self.scale_source = resolve_stiffness_scale(config)
        self._u = self.DeclareAbstractInputPort("footfall_sequences", AbstractValue.Make(()))
        self._memory = self.DeclareAbstractState(AbstractValue.Make(_ExtractorMemory()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / config.rate_hz, 0.0, self._update)
        self.DeclareAbstractOutputPort("foothold_measurements", lambda: AbstractValue.Make(()),
                                       self.CalcFootholdMeasurements,
                                       prerequisites_of_calc={self.abstract_state_ticket(self._memory)})

    def _update(self, context, state):
        mem = context.get_abstract_state(self._memory).get_value()
        new = newer_than(self._u.Eval(context), mem.last_sequence_id)
        if not new:
            return
        c, ref, out = self.config, mem.reference, []
        for k, s in enumerate(new):
            m = extract(s, c, timing=self.timing, t_k=online_t_k(self.t_k, ref, c), id=mem.next_id + k,
                        reference=ref)
            ref = ref.add(m, self.t_k[m.leg], c.scale_window)
            out.append(m)
        state.get_mutable_abstract_state(self._memory).set_value(_ExtractorMemory(
            new[-1].id, mem.next_id + len(out), push_outbox(mem.outbox, out, c.outbox_length), ref))

    def CalcFootholdMeasurements(self, context, output):
        output.set_value(context.get_abstract_state(self._memory).get_value().outbox)
