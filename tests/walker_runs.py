"""Plain-track runs (format D) of four walkers pacing a 10 m x 6 m room, for the
real-data protocol and in-sample tests."""

from __future__ import annotations

import math


def walker_run_csv(r: int, *, actions: bool = False) -> str:
    """Run ``r``: 60 s (150 steps of 0.4 s) of four walkers; with ``actions`` also the
    action and class columns (Walk / DrawCard, Visitors-Alone)."""
    rows = []
    for p in range(4):
        speed = 0.8 + 0.1 * ((p + r) % 3)
        for k in range(150):
            t = 0.4 * k
            phase = (speed * t + 2.0 * p + r) % 16.0
            x = -4.0 + (phase if phase < 8 else 16 - phase)
            y = -2.0 + 1.3 * p + 0.3 * math.sin(0.3 * t + p + r)
            row = f"{t:.6g},p{p},{x:.6g},{y:.6g}"
            if actions:
                action = "Walk" if (k // 20 + p) % 3 else "DrawCard"
                row += f",{action},Visitors-Alone"
            rows.append(row)
    header = "time,id,x,y,action,class" if actions else "time,id,x,y"
    return header + "\n" + "\n".join(rows) + "\n"
