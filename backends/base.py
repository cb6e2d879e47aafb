"""The backend contract: a name plus available(), prepare(scene, settings), render() -> Frame,
close(). Settings are a typed, validated mapping declared per backend with `Option`s.
Backends register through the `dropbench.backends` entry-point group."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib.metadata import entry_points

import numpy as np

from scenes import InputError, Scene


@dataclass
class Frame:
    """One rendered frame: linear float32 RGB (H, W, 3), row 0 at the top."""
    image: np.ndarray
    timings_ms: dict            # per stage, GL/Dr.Jit work finished before each clock read
    counts: dict                # droplets submitted, primitives, layers used, kept/culled ...
    device: str                 # renderer/device string; figures from different devices never mix
    coverage: np.ndarray | None = None   # (H, W) fraction of each pixel droplets cover
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Option:
    default: object
    help: str
    kind: type = float                  # float, int or str
    choices: tuple = ()
    lo: float = -math.inf
    hi: float = math.inf

    def parse(self, name, value):
        if self.kind is str:
            v = str(value)
            if self.choices and v not in self.choices:
                raise InputError(name, f"must be one of {', '.join(self.choices)}; got {v!r}")
            return v
        try:
            v = float(value)
            if self.kind is int:
                if not math.isfinite(v) or v != int(v):
                    raise ValueError
                v = int(v)
        except (TypeError, ValueError, OverflowError):
            raise InputError(name, f"expected {'an integer' if self.kind is int else 'a number'}"
                             f", got {value!r}") from None
        if not (self.lo <= v <= self.hi) or (isinstance(v, float) and not math.isfinite(v)):
            raise InputError(name, f"must be in [{self.lo:g}, {self.hi:g}], got {v!r}")
        return v


# Options every backend understands (the harness's timing loop reads warmup/frames).
COMMON = {
    "warmup": Option(1, "untimed frames before timing", int, lo=0, hi=100),
    "frames": Option(5, "timed frames (median and IQR are reported)", int, lo=1, hi=1000),
    "supersample": Option(1, "render at k x k samples per pixel, box-filtered down", int,
                          lo=1, hi=8),
}


def parse_settings(options: dict, given: dict) -> dict:
    """Defaults overridden by `given`; unknown keys and bad values raise InputError."""
    out = {k: o.default for k, o in options.items()}
    for k, v in given.items():
        if k not in options:
            raise InputError(f"--set {k}", f"unknown setting; this backend takes: "
                             f"{', '.join(sorted(options))}")
        out[k] = options[k].parse(f"--set {k}", v)
    return out


class Backend:
    name = "?"
    options: dict = {}

    @classmethod
    def available(cls) -> tuple[bool, str]:
        return True, ""

    def settings(self, given: dict) -> dict:
        return parse_settings({**COMMON, **self.options}, given)

    def cache_identity(self, settings: dict) -> dict | None:
        """What besides scene and settings fixes this backend's image (for the GT cache);
        None: never cached (speed measurements must be fresh)."""
        return None

    def prepare(self, scene: Scene, settings: dict) -> None:
        raise NotImplementedError

    def render(self) -> Frame:
        raise NotImplementedError

    def extra_coverage(self):
        """Droplet coverage (H, W) when frames carry none; rendered after the timed frames."""
        return None

    def close(self) -> None:
        pass


def registry() -> dict:
    """name -> backend class, from the entry points (third parties may add their own)."""
    return {ep.name: ep for ep in entry_points(group="dropbench.backends")}


def load_backend(name: str):
    reg = registry()
    if name not in reg:
        raise InputError("--backend", f"unknown backend {name!r}; installed: "
                         f"{', '.join(sorted(reg)) or 'none'}")
    return reg[name].load()
