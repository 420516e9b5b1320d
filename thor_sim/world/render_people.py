"""The people of an episode frame (:mod:`thor_sim.world.render`): a disc in the colour
of the person's recording row (who), their action's marker on it (what) and their short
id beside it."""

from __future__ import annotations

import numpy as np
from matplotlib import patheffects
from matplotlib.collections import PatchCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from matplotlib.text import Text

from thor_sim.world.render_style import ACTION_MARKERS, MARKER_COLOR, person_color, person_label
from thor_sim.world.replay import PeopleState


class PeopleArtists:
    """The moving people artists of one matplotlib axes (data units metres).

    Arguments:
        ax: the map axes.
        radius: drawn radius of a person [m].
    """

    def __init__(self, ax: object, radius: float) -> None:
        self._ax = ax
        self.radius = float(radius)
        self._discs: PatchCollection | None = None
        self.labels: list[Text] = []
        self.markers: list[Line2D] = [
            ax.plot(  # type: ignore[attr-defined]
                [],
                [],
                marker=m,
                markersize=5,
                markerfacecolor=MARKER_COLOR,
                markeredgecolor="black",
                markeredgewidth=0.5,
                linestyle="none",
                zorder=5.5,
            )[0]
            for m in ACTION_MARKERS
        ]

    def draw(self, people: PeopleState | None) -> list[str]:
        """Replace the people drawn by ``people``; returns each person's colour (in
        ``people`` order)."""
        if self._discs is not None:
            self._discs.remove()
            self._discs = None
        for label in self.labels:
            label.remove()
        self.labels = []
        for marker in self.markers:
            marker.set_data([], [])
        if people is None or len(people) == 0:
            return []
        colors = [person_color(int(r)) for r in people.index]
        xy = np.asarray(people.positions, dtype=float)
        self._discs = PatchCollection(
            [Circle((float(x), float(y)), self.radius) for x, y in xy],
            facecolors=colors,
            edgecolors="black",
            linewidths=0.6,
            zorder=5,
        )
        self._ax.add_collection(self._discs)  # type: ignore[attr-defined]
        actions = np.asarray(people.actions)
        for a, marker in enumerate(self.markers):
            at = xy[actions == a]
            marker.set_data(at[:, 0], at[:, 1])
        outline = [patheffects.withStroke(linewidth=2.0, foreground="white")]
        offset = 0.8 * self.radius
        for (x, y), ag_id in zip(xy, people.ag_ids, strict=True):
            text = self._ax.text(  # type: ignore[attr-defined]
                x + offset,
                y + offset,
                person_label(str(ag_id)),
                fontsize=6,
                ha="left",
                va="bottom",
                zorder=5.6,
                path_effects=outline,
            )
            self.labels.append(text)
        return colors
