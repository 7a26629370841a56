"""A dependency-free oscilloscope image of the last few hundred servo samples."""

from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["ScopeRenderer"]

# (info key, colour) per panel; the energy panel overlays the model reference in grey.
_PANELS = (
    (("position", (40, 110, 220)),),
    (("applied_force", (220, 60, 40)), ("pc_force", (240, 170, 0))),
    (("model_reference", (150, 150, 150)), ("observed_energy", (30, 160, 70))),
)


class ScopeRenderer:
    """Three stacked traces (position; applied and PC force; energy against reference)."""

    def __init__(self, width: int = 320, panel_height: int = 80, samples: int = 400) -> None:
        self.width, self.panel_height = width, panel_height
        self.buffer: deque[dict[str, float]] = deque(maxlen=samples)

    def clear(self) -> None:
        """Forget the traces (new episode)."""
        self.buffer.clear()

    def push(self, info: dict[str, float]) -> None:
        """Record one step's info."""
        self.buffer.append({k: info[k] for panel in _PANELS for k, _ in panel})

    def image(self) -> np.ndarray:
        """The scope as a ``(3 * panel_height, width, 3)`` uint8 image."""
        h, w = self.panel_height, self.width
        img = np.full((3 * h, w, 3), 255, dtype=np.uint8)
        img[h - 1 :: h, :, :] = 200  # panel separators
        n = len(self.buffer)
        if n < 2:
            return img
        cols = np.linspace(0, w - 1, n).astype(int)
        for p, panel in enumerate(_PANELS):
            series = [np.array([s[k] for s in self.buffer]) for k, _ in panel]
            stacked = np.concatenate(series)
            stacked = stacked[np.isfinite(stacked)]
            lo, hi = (stacked.min(), stacked.max()) if stacked.size else (-1.0, 1.0)
            if hi - lo < 1e-12:
                lo, hi = lo - 1.0, hi + 1.0
            for values, (_, colour) in zip(series, panel, strict=True):
                v = np.nan_to_num(values, nan=lo)
                rows = p * h + (h - 2) - ((v - lo) / (hi - lo) * (h - 3)).astype(int)
                img[np.clip(rows, p * h, p * h + h - 2), cols] = colour
        return img
