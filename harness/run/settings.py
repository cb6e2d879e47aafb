"""Which backends a run scores and the settings each gets: --backend names, --set pairs
in; backend -> validated settings out (a typo fails before any render)."""
from __future__ import annotations

from backends.base import check_names, reference_name, registry
from scenes import InputError


def backend_classes(names=None) -> dict:
    """The candidate backends named (default: every installed one), name -> class."""
    check_names(names or [])
    ref = reference_name()
    if ref in (names or []):
        raise InputError("--backend", f"{ref} is the reference: every run renders it unless "
                         "--no-gt; name only the backends to score")
    reg = registry()
    return {n: reg[n].load() for n in (names or sorted(reg)) if n != ref}


def split_settings(pairs: dict, classes: dict) -> dict:
    """'key=v' goes to every backend with that option; 'backend.key=v' to that backend."""
    out = {n: {} for n in classes}
    for k, v in pairs.items():
        target, _, key = k.rpartition(".")
        names = [target] if target else [n for n, c in classes.items()
                                         if key in c.all_options()]
        if target and target not in classes:
            raise InputError(f"--set {k}", f"backend {target!r} is not in this run "
                             f"({', '.join(classes)})")
        if not names:
            raise InputError(f"--set {k}", f"no backend in this run has a setting {key!r}")
        for n in names:
            out[n][key] = v
    for n, c in classes.items():          # validate now: a typo fails before any render
        c().settings(out[n])
    return out


def effective_settings(settings: dict, classes: dict) -> dict:
    """backend -> every setting as that backend will use it (defaults filled, values parsed)."""
    return {n: classes[n]().settings(st) for n, st in settings.items() if n in classes}
