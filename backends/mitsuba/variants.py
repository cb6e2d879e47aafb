"""Which Mitsuba variant renders here: cuda_ad_rgb on a GPU, else llvm_ad_rgb (with a libLLVM
Dr.Jit accepts), else scalar_rgb."""
from __future__ import annotations

from .llvm import ensure_drjit_llvm

VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")


def load():
    """The mitsuba module, with Dr.Jit pointed at a libLLVM it accepts first."""
    ensure_drjit_llvm()
    import mitsuba as mi
    return mi


def select_variant(pref: str = "auto") -> str:
    """cuda_ad_rgb on a GPU, else llvm_ad_rgb, else scalar_rgb (the first that renders)."""
    mi = load()
    order = VARIANTS if pref == "auto" else (pref,)
    errors = []
    for v in order:
        if v not in mi.variants():
            errors.append(f"{v}: not built")
            continue
        try:
            mi.set_variant(v)
            import drjit as dr
            x = dr.sum(mi.Float([1.0, 2.0]))          # forces the JIT backend to start
            dr.eval(x)
            return v
        except Exception as e:  # noqa: BLE001 - a missing driver is reported, not raised
            errors.append(f"{v}: {str(e).splitlines()[0][:100]}")
    raise RuntimeError("no Mitsuba variant works: " + "; ".join(errors))
