"""How a refused configuration is reported: every broken rule by name, with its values.

``Violation`` is one broken rule (refuse or warn); ``ConfigError`` carries all of a source's
refusals at once; ``settings_from_dict`` builds a frozen settings dataclass from a TOML table,
refusing unknown keys (and the keys a class lists in ``RETIRED``, with why) together with what
the class's own ``check(where)`` finds.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Mapping, Sequence


@dataclass(frozen=True)
class Violation:
    """One broken rule: its name, what it says, the values, and refuse or warn."""

    rule: str
    message: str
    severity: str = "refuse"  # or "warn"

    def __str__(self) -> str:
        return f"[{self.rule}] {self.message}"


class ConfigError(ValueError):
    """A configuration was refused; ``violations`` lists every reason."""

    def __init__(self, violations: Sequence[Violation | str], source: str = "configuration"):
        self.violations = [
            v if isinstance(v, Violation) else Violation("config", v) for v in violations
        ]
        self.source = source
        lines = "\n".join(f"  - {v}" for v in self.violations)
        super().__init__(f"{source} refused ({len(self.violations)} problem(s)):\n{lines}")

    def __reduce__(self):  # rebuilt whole in another process (a campaign's workers)
        return type(self), (self.violations, self.source)


MAX_MAGNITUDE = 1e12  # no setting comes near (UTC seconds are 2e9); far beyond, squares and cubes overflow


def settings_from_dict(cls, raw: Mapping[str, Any], where: str):
    """A settings dataclass from a config table: unknown keys, numbers beyond ``MAX_MAGNITUDE``
    and the class's own ``check(where)`` violations are refused together, each naming its field."""
    allowed = {f.name for f in fields(cls)}
    retired: Mapping[str, str] = getattr(cls, "RETIRED", {})
    problems = [
        Violation("retired", f"{where}.{k}: retired: {retired[k]}") if k in retired else
        Violation("unknown_key", f"{where}.{k}: unknown key (allowed: {', '.join(sorted(allowed))})")
        for k in sorted(set(raw) - allowed)
    ]
    problems += [Violation("magnitude", f"{where}.{k}: must be at most {MAX_MAGNITUDE:g} in magnitude, got {v!r}")
                 for k, v in sorted(raw.items()) if k in allowed and isinstance(v, float) and abs(v) > MAX_MAGNITUDE]
    settings = cls(**{k: v for k, v in raw.items() if k in allowed})
    problems += settings.check(where)
    if problems:
        raise ConfigError(problems, f"[{where}]")
    return settings


def split(violations: Sequence[Violation]) -> tuple[list[Violation], list[Violation]]:
    """(refusals, warnings)."""
    return [v for v in violations if v.severity != "warn"], [v for v in violations if v.severity == "warn"]
