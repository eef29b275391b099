"""Speed and acceleration profiles of runs, one column per planner (the paper's Figure 3 d, e,
i, j form), other runs of each planner faint behind its own. Matplotlib, Agg backend."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


@dataclass(frozen=True)
class Profile:
    """One run: the ego's speed and commanded acceleration at each planning step."""

    t_s: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    outcome: str  # how the run ended, for the column's title


def profiles_plot(runs: Mapping[str, Profile], path: Path, title: str, dpi: int,
                  faint: Mapping[str, Sequence[Profile]] | None = None) -> Path:
    """Speed (top) and acceleration (bottom) of each planner's run, one column per planner.

    Args:
        runs: the run of each planner, in column order.
        path: the PNG to write.
        title: the figure's title.
        dpi: resolution.
        faint: more runs per planner (e.g. other seeds), their speeds drawn faint.
    """
    fig, axes = plt.subplots(2, len(runs), figsize=(4.2 * len(runs), 5.0), sharex=True,
                             squeeze=False)
    for col, (planner, run) in enumerate(runs.items()):
        others = (faint or {}).get(planner, [])
        for other in others:
            axes[0, col].plot(other.t_s, other.speed_mps, color="tab:blue", alpha=0.2,
                              linewidth=0.8)
        axes[0, col].plot(run.t_s, run.speed_mps, color="tab:blue")
        axes[0, col].set_ylabel("speed [m/s]")
        extra = f"; {len(others)} more seeds faint" if others else ""
        axes[0, col].set_title(f"{planner} ({run.outcome}{extra})", fontsize=9)
        axes[1, col].step(run.t_s, run.accel_mps2, where="post", color="tab:red")
        axes[1, col].axhline(-3.0, color="0.6", linestyle=":", linewidth=0.8)
        axes[1, col].set_ylabel("acceleration [m/s²]")
        axes[1, col].set_xlabel("t [s]")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
