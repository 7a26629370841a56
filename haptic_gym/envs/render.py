"""A labelled oscilloscope of the servo loop, the ``rgb_array`` frame of the single env.

Three panels share a scrolling time axis (the last ``window`` seconds, the right edge being
now): the device position against the wall surface (or against where it started, for a VE
without a wall) [mm]; the force the actuator delivers and the PC's share of it [N]; the
energy the PO observes against the model reference [mJ]. The title names the scenario and the
controller and gives the time. Drawn with matplotlib's Agg canvas (the ``plot`` extra); the
axes are drawn once and only the traces each frame (blitting), so a frame costs a few
milliseconds and Gymnasium's ``RecordVideo`` can write one per servo tick.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

__all__ = ["ScopeRenderer"]

#: (info key, legend label, colour, scale to the panel's unit) per panel.
_PANELS = (
    (("position", "device", "tab:blue", 1e3),),
    (("applied_force", "delivered force f", "tab:red", 1.0),
     ("pc_force", "PC force f_PC", "tab:orange", 1.0)),
    (("model_reference", "model reference E_ref", "tab:gray", 1e3),
     ("observed_energy", "observed E_obsv", "tab:green", 1e3)),
)
_YLABELS = ("position [mm]", "force [N]", "energy [mJ]")


class ScopeRenderer:
    """The scope of one env's last ``window`` seconds, as an RGB image.

    Args:
        servo_dt: the servo period T [s] (one pushed sample per tick).
        title: what the scope shows (scenario and controller).
        wall_position: the wall surface x_w [m]; ``None`` for a VE without a wall.
        window: the time span shown [s].
        size: ``(width, height)`` of the image [px].

    Raises:
        ModuleNotFoundError: when matplotlib is missing, naming the extra to install.
        ValueError: on a non-positive period, window or size.
    """

    def __init__(self, servo_dt: float, title: str = "", wall_position: float | None = None,
                 window: float = 0.25, size: tuple[int, int] = (640, 480)) -> None:
        if not (servo_dt > 0 and window > 0 and min(size) > 0):
            raise ValueError(f"servo_dt, window and size must be positive, got {servo_dt}, "
                             f"{window}, {size}")
        try:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(
                "render_mode='rgb_array' draws with matplotlib: pip install "
                "'haptic-gym[plot]'") from exc
        self.servo_dt, self.window, self.wall_position = servo_dt, window, wall_position
        self.samples = max(2, round(window / servo_dt))
        self.buffer: deque[tuple[float, ...]] = deque(maxlen=self.samples)
        self.time = 0.0
        dpi = 100
        self.figure = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        self.axes = self.figure.subplots(3, 1, sharex=True)
        self.lines: list[list[Any]] = []
        for ax, panel, ylabel in zip(self.axes, _PANELS, _YLABELS, strict=True):
            lines = [ax.plot([], [], color=colour, lw=1.2, label=label, animated=True)[0]
                     for _, label, colour, _ in panel]
            self.lines.append(lines)
            ax.set_ylabel(ylabel, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            ax.set_xlim(-window, 0.0)
        top = self.axes[0]
        if wall_position is not None:
            top.axhline(0.0, color="k", lw=1.0, ls="--", label="wall surface x_w")
            top.set_ylabel("x - x_w [mm]", fontsize=8)
        for ax in self.axes:
            ax.legend(fontsize=6, loc="upper left", ncol=2)
        self.axes[-1].set_xlabel("time relative to now [s]", fontsize=8)
        self.title = title
        self.clock = top.set_title("", fontsize=9, animated=True)
        self.figure.tight_layout()
        self.figure.subplots_adjust(top=0.93)  # room for the title, drawn each frame
        self.limits = [[-1.0, 1.0] for _ in _PANELS]
        self._background = None

    def clear(self) -> None:
        """Forget the traces (new episode)."""
        self.buffer.clear()
        self.time = 0.0
        self.limits = [[-1.0, 1.0] for _ in _PANELS]
        self._background = None

    def push(self, info: dict[str, float]) -> None:
        """Record one servo tick's ``info`` (positions relative to the wall surface)."""
        offset = 0.0 if self.wall_position is None else self.wall_position
        values = [info[key] - (offset if key == "position" else 0.0)
                  for panel in _PANELS for key, *_ in panel]
        self.buffer.append(tuple(values))
        self.time += self.servo_dt

    def _fit_limits(self, data: np.ndarray) -> bool:
        """Widen a panel's y range (by half again) when a trace leaves it; True if any did."""
        changed, column = False, 0
        for p, panel in enumerate(_PANELS):
            scales = np.array([scale for *_, scale in panel])
            block = data[:, column:column + len(panel)] * scales
            column += len(panel)
            finite = block[np.isfinite(block)]
            if finite.size == 0:
                continue
            lo, hi = float(finite.min()), float(finite.max())
            if self.wall_position is not None and p == 0:
                lo, hi = min(lo, 0.0), max(hi, 0.0)
            now_lo, now_hi = self.limits[p]
            if lo < now_lo or hi > now_hi:
                span = max(hi - lo, 1e-6)
                self.limits[p] = [min(now_lo, lo - 0.5 * span), max(now_hi, hi + 0.5 * span)]
                changed = True
        return changed

    def image(self) -> np.ndarray:
        """The scope as a ``(height, width, 3)`` uint8 image."""
        data = np.array(self.buffer) if self.buffer else np.zeros((0, 5))
        if self._fit_limits(data) or self._background is None:
            for ax, limits in zip(self.axes, self.limits, strict=True):
                ax.set_ylim(*limits)
            self.canvas.draw()
            self._background = self.canvas.copy_from_bbox(self.figure.bbox)
        self.canvas.restore_region(self._background)
        t = (np.arange(len(data)) - len(data) + 1) * self.servo_dt
        column = 0
        for ax, panel, lines in zip(self.axes, _PANELS, self.lines, strict=True):
            for (_, _, _, scale), line in zip(panel, lines, strict=True):
                line.set_data(t, data[:, column] * scale if len(data) else [])
                ax.draw_artist(line)
                column += 1
        self.clock.set_text(f"{self.title}   t = {self.time:.3f} s")
        self.axes[0].draw_artist(self.clock)
        return np.asarray(self.canvas.buffer_rgba())[:, :, :3].copy()
