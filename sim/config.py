"""Rollout configuration: a dataclass with the paper's defaults, validated at the boundary."""

from __future__ import annotations

import dataclasses
from typing import Any

from .controller import ControllerParams
from rcnav.errors import RcnavError
from rcnav.kinds import Start, one_of, values


class ConfigError(RcnavError, ValueError):
    """A configuration value out of range; the message names the field and the value."""


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
    world: str = "maze64"            # a shipped world name or a path to a world TOML file
    steps: int = 180_000             # control steps at full rate (exp. 3 of the paper)
    seed: int = 0
    resample_factor: int = 100       # paper sec. 4
    chunk_steps: int = 10_000        # steps per written chunk (a multiple of resample_factor)
    full_rate: bool = True           # also store the full-rate readings
    noise: bool = True               # Gaussian noise on distances (off: sigma = 0)
    kidnap: tuple[tuple[int, int], ...] = ()   # (step, location id): move the robot there
    start: Start = "paper"           # paper: the world's start pose; random: per seed (sim.start)
    controller: ControllerParams = ControllerParams()

    def validate(self, n_locations: int | None = None) -> "RolloutConfig":
        def bad(field: str, value: Any, why: str) -> ConfigError:
            return ConfigError(f"config field {field!r} = {value!r}: {why}")

        for name in ("steps", "seed", "resample_factor", "chunk_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad(name, value, "must be an integer")
        if self.steps <= 0:
            raise bad("steps", self.steps, "must be > 0")
        if self.steps > 10**10:
            raise bad("steps", self.steps, "must be <= 1e10")
        if not 0 <= self.seed < 2**32:
            raise bad("seed", self.seed, "must be in [0, 2**32)")
        if not 1 <= self.resample_factor <= 100_000:
            raise bad("resample_factor", self.resample_factor, "must be in [1, 100000]")
        if self.steps % self.resample_factor:
            raise bad("steps", self.steps, f"must be a multiple of resample_factor = {self.resample_factor}")
        if self.chunk_steps <= 0 or self.chunk_steps % self.resample_factor:
            raise bad("chunk_steps", self.chunk_steps,
                      f"must be a positive multiple of resample_factor = {self.resample_factor}")
        for name in ("full_rate", "noise"):
            if not isinstance(getattr(self, name), bool):
                raise bad(name, getattr(self, name), "must be true or false")
        if self.start not in values(Start):
            raise bad("start", self.start, f"must be {one_of(Start)}")
        if not isinstance(self.kidnap, (tuple, list)):
            raise bad("kidnap", self.kidnap, "must be a list of (step, location id) pairs")
        previous = -1
        for i, item in enumerate(self.kidnap):
            if (not isinstance(item, (tuple, list)) or len(item) != 2
                    or not all(isinstance(v, int) and not isinstance(v, bool) for v in item)):
                raise bad(f"kidnap[{i}]", item, "must be a pair (step, location id) of integers")
            step, location = item
            if not 0 < step < self.steps or step % self.resample_factor:
                raise bad(f"kidnap[{i}].step", step,
                          f"must be a multiple of resample_factor inside (0, {self.steps})")
            if step <= previous:
                raise bad(f"kidnap[{i}].step", step, "kidnap steps must increase")
            previous = step
            if n_locations is not None and not 0 <= location < n_locations:
                raise bad(f"kidnap[{i}].location", location, f"the world has {n_locations} location points")
        for name, value in self.controller._asdict().items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise bad(f"controller.{name}", value, "must be a number >= 0")
        if self.controller.circling_steps < 1:
            raise bad("controller.circling_steps", self.controller.circling_steps, "must be >= 1 (steps)")
        if 0 < self.controller.switch_steps < 1:
            raise bad("controller.switch_steps", self.controller.switch_steps, "must be 0 (off) or >= 1 (steps)")
        return self

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["controller"] = self.controller._asdict()
        out["kidnap"] = [list(k) for k in self.kidnap]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "RolloutConfig":
        if not isinstance(data, dict):
            raise ConfigError(f"config = {data!r}: must be a table")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"config field {unknown[0]!r}: unknown (known: {', '.join(sorted(known))})")
        data = dict(data)
        if "controller" in data:
            ctrl = data["controller"]
            if not isinstance(ctrl, dict):
                raise ConfigError(f"config field 'controller' = {ctrl!r}: must be a table")
            unknown = sorted(set(ctrl) - set(ControllerParams._fields))
            if unknown:
                raise ConfigError(f"config field {'controller.' + unknown[0]!r}: unknown "
                                  f"(known: {', '.join(ControllerParams._fields)})")
            data["controller"] = ControllerParams(**ctrl)
        if isinstance(data.get("kidnap"), list):
            data["kidnap"] = tuple(tuple(k) if isinstance(k, list) else k for k in data["kidnap"])
        return cls(**data)
