"""A labelled oscilloscope of the servo loop, the ``rgb_array`` frame of the single env.

Three panels share a scrolling time axis (the last ``window`` seconds, the right edge being
now): the device position against the wall surface (or against where it started, for a VE
without a wall) [mm]; the force the actuator delivers and the PC's share of it [N]; the
energy the PO observes against the model reference [mJ]. The title names the scenario and the
controller and gives the time. Drawn with matplotlib's Agg canvas (the ``plot`` extra).

Nothing is drawn until a frame is asked for: the scope keeps the last ``window`` seconds of
samples in a preallocated ring buffer, which each step fills with one array copy, and builds
its figure at the first :meth:`ScopeRenderer.image` (once per env, kept across episodes). An
env made with ``render_mode="rgb_array"`` and never rendered (SB3's ``make_vec_env`` asks for
that mode) thus costs a buffer copy a step. Once drawn, the axes are kept and only the traces
redrawn each frame (blitting), so a frame costs a few milliseconds and Gymnasium's
``RecordVideo`` can write one per step.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["SCOPE_KEYS", "ScopeRenderer"]

#: (info key, legend label, colour, scale to the panel's unit) per panel.
_PANELS = (
    (("position", "device", "tab:blue", 1e3),),
    (("applied_force", "delivered force f", "tab:red", 1.0),
     ("pc_force", "PC force f_PC", "tab:orange", 1.0)),
    (("model_reference", "model reference E_ref", "tab:gray", 1e3),
     ("observed_energy", "observed E_obsv", "tab:green", 1e3)),
)
_YLABELS = ("position [mm]", "force [N]", "energy [mJ]")
#: The columns of a block of samples (:meth:`ScopeRenderer.push_block`), in panel order.
SCOPE_KEYS = tuple(key for panel in _PANELS for key, *_ in panel)


class ScopeRenderer:
    """The scope of one env's last ``window`` seconds, as an RGB image.

    Args:
        servo_dt: the servo period T [s] (one pushed sample per tick).
        title: what the scope shows (scenario and controller).
        wall_position: the wall surface x_w [m]; ``None`` for a VE without a wall.
        window: the time span shown [s].
        size: ``(width, height)`` of the image [px].

    Attributes:
        samples: the ticks the window holds.
        figure, axes, lines, clock: matplotlib's objects, ``None`` until the first
            :meth:`image`.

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
            import matplotlib  # noqa: F401  (checked here; the figure is made when drawn)
        except ModuleNotFoundError as exc:
            raise ModuleNotFoundError(
                "render_mode='rgb_array' draws with matplotlib: pip install "
                "'haptic-gym[plot]'") from exc
        self.servo_dt, self.window, self.size = servo_dt, window, size
        self.samples = max(2, round(window / servo_dt))
        # The ring: sample ``n`` (counting from the episode's first) in row ``n % samples``.
        self._ring = np.zeros((self.samples, len(SCOPE_KEYS)))
        self._pushed = 0
        self.figure: Any = None
        self.axes: Any = None
        self.lines: list[list[Any]] = []
        self.clock: Any = None
        self.clear(title, wall_position)

    def clear(self, title: str | None = None, wall_position: float | None = None) -> None:
        """Forget the traces (new episode), with the new episode's title and wall surface.

        The figure is kept; it is built again only when the wall appears or disappears."""
        if self.figure is not None and (wall_position is None) != (self.wall_position is None):
            self.figure = None
        self.wall_position = wall_position
        if title is not None:
            self.title = title
        self._pushed = 0
        self.limits = [[-1.0, 1.0] for _ in _PANELS]
        self._background = None

    def push_block(self, values: np.ndarray, elapsed: int | None = None) -> None:
        """Record consecutive servo ticks, ``(n, len(SCOPE_KEYS))`` columns in
        :data:`SCOPE_KEYS` order, positions absolute (the wall's is subtracted here): the last
        ``n`` of ``elapsed`` ticks (default ``n``), the earlier ones gone unseen (the clock
        still counts them)."""
        values = np.asarray(values, dtype=float)
        elapsed = values.shape[0] if elapsed is None else elapsed
        if elapsed < values.shape[0]:
            raise ValueError(f"elapsed ({elapsed}) must cover the {values.shape[0]} ticks given")
        # Only the newest window can be shown.
        skipped = max(elapsed - self.samples, elapsed - values.shape[0])
        self._pushed += skipped
        values = values[values.shape[0] - (elapsed - skipped):]
        n = values.shape[0]
        rows = (self._pushed + np.arange(n)) % self.samples
        self._ring[rows] = values
        if self.wall_position is not None:
            self._ring[rows, 0] -= self.wall_position
        self._pushed += n

    @property
    def time(self) -> float:
        """The time of the newest sample since the episode began [s]."""
        return self._pushed * self.servo_dt

    def push(self, info: dict[str, float]) -> None:
        """Record one servo tick's ``info`` (positions relative to the wall surface)."""
        self.push_block(np.array([[info[key] for key in SCOPE_KEYS]]))

    def data(self) -> np.ndarray:
        """The window's samples, oldest first, ``(min(pushed, samples), len(SCOPE_KEYS))``,
        positions relative to the wall surface."""
        if self._pushed <= self.samples:
            return self._ring[: self._pushed].copy()
        head = self._pushed % self.samples
        return np.concatenate([self._ring[head:], self._ring[:head]])

    def _build_figure(self) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100
        self.figure = Figure(figsize=(self.size[0] / dpi, self.size[1] / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        self.axes = self.figure.subplots(3, 1, sharex=True)
        self.lines = []
        for ax, panel, ylabel in zip(self.axes, _PANELS, _YLABELS, strict=True):
            lines = [ax.plot([], [], color=colour, lw=1.2, label=label, animated=True)[0]
                     for _, label, colour, _ in panel]
            self.lines.append(lines)
            ax.set_ylabel(ylabel, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            ax.set_xlim(-self.window, 0.0)
        top = self.axes[0]
        if self.wall_position is not None:
            top.axhline(0.0, color="k", lw=1.0, ls="--", label="wall surface x_w")
            top.set_ylabel("x - x_w [mm]", fontsize=8)
        for ax in self.axes:
            ax.legend(fontsize=6, loc="upper left", ncol=2)
        self.axes[-1].set_xlabel("time relative to now [s]", fontsize=8)
        self.clock = top.set_title("", fontsize=9, animated=True)
        self.figure.tight_layout()
        self.figure.subplots_adjust(top=0.93)  # room for the title, drawn each frame
        self._background = None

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
        if self.figure is None:
            self._build_figure()
        data = self.data()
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
