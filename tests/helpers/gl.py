"""Whether drawing can run here: None, or the one line naming what is missing and the
package that brings it (the line the drawing tests skip with, as the commands say it)."""
from __future__ import annotations


def offscreen_missing(platform: str | None = None) -> str | None:
    from particles.deps import MissingDependency, require_modules
    from particles.render.context import choose_offscreen_platform, require_offscreen
    try:
        require_offscreen(choose_offscreen_platform(platform))
        require_modules("PIL")
    except MissingDependency as exc:
        return str(exc)
    return None


def window_missing() -> str | None:
    from particles.deps import MissingDependency
    from particles.render.context import require_window
    try:
        require_window()
    except MissingDependency as exc:
        return str(exc)
    return None
