"""The backend contract: every hook the harness calls is declared on `Backend` below.
A backend registers under a name in the `dropbench.backends` entry-point group; its `role`
says whether it is a candidate (scored) or the reference (the ground truth scored against).
Settings are a typed, validated mapping declared with `Option`s; a class declares only its
own and `all_options()` merges them with its bases' and COMMON."""
from __future__ import annotations

import functools
import math
import platform
from dataclasses import dataclass, field
from importlib.metadata import entry_points

import numpy as np

from scenes import InputError, Scene


def cpu_model() -> str:
    """The CPU's name and generation: a CPU renderer's device (LLVM code and so its floats
    follow the CPU). A virtual machine may name it only "AMD EPYC" for Zen 1 and Zen 3 alike,
    so the family and model numbers go with it."""
    info = {}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                if not line.strip():
                    break                                   # the first processor's block
                info.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    name = info.get("model name") or platform.processor() or platform.machine()
    if "cpu family" in info and "model" in info:
        name += f" (family {info['cpu family']} model {info['model']})"
    return name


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
        if self.choices and v not in self.choices:
            raise InputError(name, f"must be one of {', '.join(map(str, self.choices))}; "
                             f"got {v!r}")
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
    role = "candidate"       # "reference": the ground truth every candidate is scored against
    options: dict = {}       # this class's own options (bases' and COMMON are merged in)

    @classmethod
    def all_options(cls) -> dict:
        out = dict(COMMON)
        for klass in reversed(cls.__mro__):
            out.update(vars(klass).get("options", {}))
        return out

    @classmethod
    def available(cls) -> tuple[bool, str]:
        """(ok, device string or why not). May load drivers that abort a process: the harness
        calls it only inside a probe subprocess (harness.doctor.probe_backends)."""
        return True, ""

    def settings(self, given: dict) -> dict:
        return parse_settings(self.all_options(), given)

    def cache_identity(self, settings: dict) -> dict | None:
        """What besides scene and settings fixes this backend's image (for the GT cache);
        None: never cached (speed measurements must be fresh)."""
        return None

    def prepare(self, scene: Scene, settings: dict) -> None:
        raise NotImplementedError

    def render(self) -> Frame:
        raise NotImplementedError

    def reseed(self, scene: Scene, settings: dict) -> None:
        """Render further frames of the prepared scene with other sampling settings (a GT
        shard's seed and spp). The default prepares again; a backend overrides it to keep
        what it compiled."""
        self.close()
        self.prepare(scene, settings)

    def focus_on(self, scene: Scene) -> None:
        """The scene whose droplets the scores will read, where the prepared one lacks them
        (the null image is the same scene without its droplets). Default: ignored."""

    def extra_coverage(self):
        """Droplet coverage (H, W) when frames carry none; rendered after the timed frames."""
        return None

    def close(self) -> None:
        pass


def registry() -> dict:
    """name -> backend class, from the entry points (third parties may add their own)."""
    return {ep.name: ep for ep in entry_points(group="dropbench.backends")}


def check_names(names) -> None:
    reg = registry()
    for n in names:
        if n not in reg:
            raise InputError("--backend", f"unknown backend {n!r}; installed: "
                             f"{', '.join(sorted(reg)) or 'none'}")


def load_backend(name: str):
    check_names([name])
    return registry()[name].load()


@functools.lru_cache(maxsize=None)
def reference_name() -> str:
    """The registered backend whose role is 'reference' (the ground truth)."""
    refs = [n for n, ep in sorted(registry().items()) if ep.load().role == "reference"]
    if len(refs) != 1:
        raise InputError("--backend", f"expected one installed reference backend, found "
                         f"{refs or 'none'}: reinstall dropbench")
    return refs[0]
