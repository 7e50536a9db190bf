"""``tercap hardware --dry-run`` and ``--imitation``: look before driving.

Stage: hardware interface (lookup and module info only; sends no command). ``dry_run`` lists
what a ``hebi.Lookup`` sees, which of the expected Daisy modules are missing, and, when a
group can be formed, each module's actuator type, firmware and serial as the modules report
them, with the same actuator type check the hardware system makes before it starts.
``make_imitation_group`` is hebi-py's stand-in for the robot (feedback echoes the last
command; no module info, so run the system with ``require_module_info: false``).
"""

import dataclasses
import time

from tercap_drake.hardware_interface import safety
from tercap_drake.hardware_interface.hebi_system import HebiConfig, import_hebi, lookup_entries
from tercap_drake.robot import daisy

INFO_FIELDS = ("mechanical_type", "electrical_type", "firmware_type", "firmware_revision",
               "serial")


@dataclasses.dataclass
class DryRunReport:
    """What the dry run found. ``modules``: per expected name, the info fields read (empty when
    no group could be formed); ``type_problems``: actuator type mismatches."""
    family: str
    seen: list[tuple[str, str]]
    missing: list[str]
    group_formed: bool
    modules: dict[str, dict[str, str | None]]
    type_problems: list[str]

    @property
    def ok(self) -> bool:
        return self.group_formed and not self.missing and not self.type_problems


def make_imitation_group():
    """hebi-py's imitation group with one module per Daisy joint (for ``--imitation`` runs)."""
    return import_hebi().util.create_imitation_group(daisy.NUM_JOINTS)


def _column(info, field: str, n: int) -> list:
    try:
        col = getattr(info, field)
    except Exception:  # a field this firmware or hebi-py version does not report
        col = None
    return [None] * n if col is None else list(col)


def dry_run(config: HebiConfig | None = None, *, lookup=None, out=print) -> DryRunReport:
    """Look the robot up, print what was found and what is missing; never commands it."""
    cfg = config or HebiConfig()
    names = list(cfg.names)
    if lookup is None:
        lookup = import_hebi().Lookup()
        time.sleep(cfg.lookup_wait_s)
    seen = lookup_entries(lookup)
    missing = safety.missing_modules(cfg.family, names, seen)
    out(f"lookup sees {len(seen)} module(s):")
    for family, name in sorted(seen):
        mark = "expected" if family == cfg.family and name in names else "not part of the Daisy"
        out(f"  {family}/{name}  ({mark})")
    if missing:
        out(f"missing {len(missing)} of {len(names)} expected module(s) of family "
            f"{cfg.family!r}: {', '.join(missing)}")
    else:
        out(f"all {len(names)} expected modules of family {cfg.family!r} are present")

    group = lookup.get_group_from_names([cfg.family], names, timeout_ms=cfg.lookup_timeout_ms)
    modules: dict[str, dict[str, str | None]] = {}
    problems: list[str] = []
    if group is None:
        out("no group formed: " + safety.describe_lookup_failure(cfg.family, names, seen))
    else:
        info = group.request_info()
        if info is None:
            out("group formed, but it answered no info request: actuator types unknown")
            problems = ["no module info"]
        else:
            columns = {f: _column(info, f, len(names)) for f in INFO_FIELDS}
            reported = safety.reported_actuator_types(info) or [None] * len(names)
            for i, name in enumerate(names):
                modules[name] = {f: columns[f][i] for f in INFO_FIELDS}
                modules[name]["actuator_type"] = reported[i]
                expected = daisy.ACTUATOR_TYPES[i % daisy.JOINTS_PER_LEG]
                out(f"  {name:16s} type {reported[i] or '?':6s} (expected {expected})  "
                    f"mechanical {columns['mechanical_type'][i]}  "
                    f"electrical {columns['electrical_type'][i]}  "
                    f"firmware {columns['firmware_type'][i]} {columns['firmware_revision'][i]}  "
                    f"serial {columns['serial'][i]}")
            problems = safety.actuator_type_mismatches(reported, names)
        for p in problems:
            out(f"problem: {p}")
    report = DryRunReport(cfg.family, seen, missing, group is not None, modules, problems)
    out("dry run: ready to drive" if report.ok else "dry run: NOT ready to drive")
    return report
