"""What a sweep races: :class:`ScenarioSpec`, its stable key, and the checks that run
before any scenario does (:func:`check_all`).

A spec names a kind of scenario (:data:`KINDS`), a track, a seed and an index, and the
planner's settings that differ from the library's defaults. Its :meth:`ScenarioSpec.key`
is the hash of what decides the outcome, so that a results file can tell what it holds.

Example:
    >>> spec = ScenarioSpec(track="road", seed=2, index=5)
    >>> spec.key() == ScenarioSpec.from_dict(spec.to_dict()).key()
    True
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from racing_lib.errors import InputError

__all__ = ["KINDS", "PLANNERS", "PREDICTIONS", "SPEC_VERSION", "ScenarioSpec", "SweepError",
           "check_all", "scenarios"]

#: What a scenario races: ``passing``, one of chapter 6's seeded passing manoeuvres
#: (:func:`racing_lib.simulation.overtake_scenarios`); ``slipstream``, the same car ahead
#: at the raceline's full speed (:func:`~racing_lib.simulation.slipstream_scenario`);
#: ``race``, laps against seeded opponents (:func:`~racing_lib.simulation.seeded_opponents`);
#: ``racing``, the seed's opponent as fast as the ego car's ceiling that defends the inside
#: (:func:`~racing_lib.simulation.racing_scenario`).
KINDS = ("passing", "slipstream", "race", "racing")
PLANNERS = ("soft", "racecraft")
PREDICTIONS = ("line", "driver")
#: In every key: bump it when a spec's default changes what a scenario does.
SPEC_VERSION = 1

class SweepError(InputError):
    """A sweep cannot start: a bad spec or a scheduler that does not answer."""


def _fields(cls: type) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario of a sweep: what is raced and with which planner.

    Attributes:
        kind: one of :data:`KINDS` (default ``"passing"``).
        track: a built-in track's name or a CSV file's path (default ``"road"``).
        seed: the scenario batch's seed (default 0).
        index: the scenario's index in its seed's batch; 0 for ``racing`` and ``race``.
        method: the raceline's method, ``"mintime"`` or ``"mincurv"`` (default mintime).
        planner: ``"soft"`` (Algorithm 1 with the soft keep-out wall, the default) or
            ``"racecraft"`` (:mod:`racing_lib.racecraft`).
        prediction: the opponents' forecast, ``"line"`` (default) or ``"driver"``.
        safety: check every plan (:mod:`racing_lib.safety`; default False).
        delay: apply each control one step late (default False).
        max_time: simulated time of a passing or racing scenario [s] (default 20).
        laps: the ego car's laps in a ``race`` (default 5).
        opponents: seeded opponents in a ``race``, 1 to 5 (default 3).
        slide_weight: the raceline's ``RacelineOptions.slide_weight`` (default None:
            the library's default).
        drafting: every car feels the tow of the car ahead (default True; False:
            alpha_cd = 1 for all).
        drafting_cost: the NMPC's drafting term C_dt (default True; False: k_dt = 0).
        nmpc, overtaking, racecraft: fields of :class:`~racing_lib.nmpc.NMPCOptions`,
            :class:`~racing_lib.overtaking.OvertakingOptions` and
            :class:`~racing_lib.sides.RacecraftOptions` that differ from their defaults
            (passing and racing scenarios hold one opponent: ``max_opponents`` 1).
    """

    kind: str = "passing"
    track: str = "road"
    seed: int = 0
    index: int = 0
    method: str = "mintime"
    planner: str = "soft"
    prediction: str = "line"
    safety: bool = False
    delay: bool = False
    max_time: float = 20.0
    laps: int = 5
    opponents: int = 3
    slide_weight: float | None = None
    drafting: bool = True
    drafting_cost: bool = True
    nmpc: dict[str, Any] = field(default_factory=dict)
    overtaking: dict[str, Any] = field(default_factory=dict)
    racecraft: dict[str, Any] = field(default_factory=dict)

    def check(self) -> None:
        """Raise :class:`SweepError` (one line) for a spec that cannot run."""
        from racing_lib.nmpc import NMPCOptions
        from racing_lib.overtaking import OvertakingOptions
        from racing_lib.sides import RacecraftOptions

        choices = (("kind", KINDS), ("planner", PLANNERS), ("prediction", PREDICTIONS),
                   ("method", ("mintime", "mincurv")))
        for name, allowed in choices:
            if getattr(self, name) not in allowed:
                raise SweepError(f"scenario {name} must be one of {', '.join(allowed)}, "
                                 f"got {getattr(self, name)!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise SweepError(f"scenario seed must be a whole number >= 0, got {self.seed!r}")
        if not (isinstance(self.index, int) and self.index >= 0):
            raise SweepError(f"scenario index must be a whole number >= 0, got {self.index!r}")
        if self.kind != "passing" and self.index != 0:
            raise SweepError(f"a {self.kind} scenario has one per seed: index 0, "
                             f"got {self.index}")
        if not 0 < self.max_time <= 3600:
            raise SweepError(f"max_time must be in (0, 3600] s, got {self.max_time}")
        if self.kind == "race" and not (1 <= self.laps <= 100 and 1 <= self.opponents <= 5):
            raise SweepError(f"a race needs 1 to 100 laps and 1 to 5 opponents, got "
                             f"{self.laps} laps and {self.opponents} opponents")
        for name, cls in (("nmpc", NMPCOptions), ("overtaking", OvertakingOptions),
                          ("racecraft", RacecraftOptions)):
            unknown = sorted(set(getattr(self, name)) - _fields(cls))
            if unknown:
                raise SweepError(f"scenario {name} settings: {', '.join(unknown)} not a "
                                 f"field of {cls.__name__}")
        _track_identity(self.track)

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain JSON values."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ScenarioSpec:
        """The spec of :meth:`to_dict`'s values."""
        return cls(**{k: v for k, v in values.items() if k in _fields(cls)})

    def key_payload(self) -> dict[str, Any]:
        """What the key hashes, but the library versions: the fields that differ from
        their defaults (numbers written alike: 30 and 30.0 are one value; a CSV track by
        its content) and :data:`SPEC_VERSION`."""
        defaults = ScenarioSpec()
        values = {f.name: _canonical(getattr(self, f.name)) for f in dataclasses.fields(self)
                  if _canonical(getattr(self, f.name)) != _canonical(getattr(defaults, f.name))}
        values["track"] = _track_identity(self.track)
        return {"spec": values, "format": SPEC_VERSION}

    def key(self) -> str:
        """A stable hash of what decides the scenario's outcome: :meth:`key_payload` and
        the versions of racing_lib, CasADi, NumPy and SciPy. A field added later with a
        default that keeps the old behaviour leaves the stored keys as they were; a
        changed default needs :data:`SPEC_VERSION` bumped."""
        from racing_lib.cache import versions

        text = json.dumps(self.key_payload() | {"versions": versions()}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def settings_key(self) -> str:
        """The hash of what a worker builds for this spec (track, raceline, planner)."""
        values = {k: getattr(self, k) for k in ("method", "planner", "slide_weight", "nmpc",
                                                 "overtaking", "racecraft", "drafting_cost")}
        values["track"] = _track_identity(self.track)
        values["one_opponent"] = self.kind != "race"
        return hashlib.sha256(json.dumps(values, sort_keys=True).encode()).hexdigest()


def _canonical(value: Any) -> Any:
    """``value`` with whole floats as integers, in dicts and lists too (for the key)."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, dict):
        return {k: _canonical(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    return value


def planner_options(spec: ScenarioSpec) -> tuple[Any, Any, Any]:
    """The spec's :class:`~racing_lib.nmpc.NMPCOptions`, :class:`OvertakingOptions` and
    :class:`RacecraftOptions` (None for the soft planner); a passing, slipstream or racing
    scenario's NMPC holds one opponent."""
    from racing_lib.nmpc import NMPCOptions
    from racing_lib.overtaking import OvertakingOptions
    from racing_lib.sides import RacecraftOptions

    nmpc = ({"max_opponents": 1} if spec.kind != "race" else {}) | spec.nmpc
    if not spec.drafting_cost:
        nmpc["weights"] = replace(NMPCOptions(**nmpc).weights, k_dt=0.0)
    racecraft = RacecraftOptions(**spec.racecraft) if spec.planner == "racecraft" else None
    return NMPCOptions(**nmpc), OvertakingOptions(**spec.overtaking), racecraft


def check_all(specs: Iterable[ScenarioSpec]) -> None:
    """Every check that can fail before a scenario runs: each spec's fields, each track
    loaded once, each set of planner settings built once, and a race's grid.

    Raises:
        SweepError: one line naming the spec's field, the track or the setting.
    """
    from racing_lib.params import av21
    from racing_lib.simulation import check_grid, seeded_opponents
    from racing_lib.track import load

    tracks: dict[str, Any] = {}
    settings: set[str] = set()
    for spec in specs:
        spec.check()
        try:
            track = tracks.get(spec.track) or tracks.setdefault(spec.track, load(spec.track))
            if spec.settings_key() not in settings:
                planner_options(spec)
                settings.add(spec.settings_key())
            if spec.kind == "race":
                check_grid(seeded_opponents(spec.opponents, spec.seed), track.length, av21())
        except (ValueError, TypeError) as exc:
            raise SweepError(f"scenario {spec.kind} on {spec.track}, seed {spec.seed}: "
                             f"{' '.join(str(exc).split())}") from exc


def _track_identity(track: str) -> str:
    """A built-in track by its name, a CSV file by the SHA-256 of its bytes."""
    from racing_lib.track import builtin_tracks

    if track.strip().lower() in builtin_tracks():
        return track.strip().lower()
    path = Path(track)
    if not path.is_file():
        raise SweepError(f"no built-in track or file named {track!r}; built-in tracks: "
                         f"{', '.join(builtin_tracks())}")
    return "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()


def scenarios(kind: str = "passing", tracks: Iterable[str] = ("road",),
              seeds: Iterable[int] = (0,), count: int = 20, **settings: Any
              ) -> list[ScenarioSpec]:
    """The specs of a sweep: ``count`` scenarios (indices 0 to count - 1; one for the
    ``racing`` and ``race`` kinds) of each seed on each track, with ``settings`` (the
    other fields of :class:`ScenarioSpec`) for all of them; each spec is checked."""
    if count < 1:
        raise SweepError(f"count must be >= 1, got {count}")
    per_seed = range(count) if kind == "passing" else range(1)
    specs = [ScenarioSpec(kind=kind, track=track, seed=seed, index=i, **settings)
             for track in tracks for seed in seeds for i in per_seed]
    for spec in specs:
        spec.check()
    return specs


