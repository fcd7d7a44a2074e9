"""Plots of paths (matplotlib, written to PNG without a display).

The figures are drawn on matplotlib's Agg canvas directly, without pyplot (which would import
every backend and a state machine the command line does not need). ``PathPlotter`` draws one
figure in a child process that imports matplotlib as soon as it starts, so that the import and
the drawing (together about half a second) run on another core while the caller works.
"""
from __future__ import annotations

import multiprocessing
from pathlib import Path
from typing import Mapping, Optional

import numpy as np


def figure(**kwargs):
    """A matplotlib Figure on an Agg canvas (``Figure.savefig`` writes it); kwargs as Figure's.
    matplotlib is imported here, when a plot is drawn: it takes a while to import."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def plot_paths(path: Path, paths: Mapping[str, np.ndarray], truth: Optional[np.ndarray] = None,
               title: str = '', reference: Optional[np.ndarray] = None) -> None:
    """Draw named (k, 2) x-y paths in metres, with truth and reference when given, to ``path``."""
    fig = figure(figsize=(7, 6))
    ax = fig.subplots()
    if reference is not None and len(reference):
        ax.plot(reference[:, 0], reference[:, 1], 'k--', lw=1, label='reference')
    if truth is not None and len(truth):
        ax.plot(truth[:, 0], truth[:, 1], 'k-', lw=2, alpha=0.6, label='ground truth')
    for name, xy in paths.items():
        if len(xy):
            ax.plot(xy[:, 0], xy[:, 1], lw=1.2, label=name)
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best')
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


class PathPlotter:
    """``plot_paths`` in a child process started now; ``plot_paths`` hands it the figure's data and
    returns at once, ``wait`` returns when the PNG is written (None) or why it is not (one line).

    The child is forked: start it before the process starts any thread (the compiled code starts
    none until a parallel call).
    Use it as a context manager: leaving the block unasked ends the child without a figure.
    """

    def __init__(self) -> None:
        context = multiprocessing.get_context('fork')
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_plot_when_asked, args=(child,), daemon=True)
        self._process.start()
        child.close()
        self._asked = False

    def plot_paths(self, path: Path, paths: Mapping[str, np.ndarray], truth: Optional[np.ndarray] = None,
                   title: str = '', reference: Optional[np.ndarray] = None) -> None:
        """As the module's ``plot_paths``, drawn in the child."""
        self._conn.send((path, dict(paths), truth, title, reference))
        self._asked = True

    def wait(self) -> Optional[str]:
        """None once the asked-for figure is written; otherwise what went wrong, as one line."""
        try:
            error = self._conn.recv() if self._asked else None
        except EOFError:
            error = f'the plotting process ended with exit code {self._process.exitcode}'
        self.close()
        return error

    def close(self) -> None:
        if not self._conn.closed:
            if not self._asked:
                self._conn.send(None)
            self._conn.close()
        self._process.join()

    def __enter__(self) -> 'PathPlotter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _plot_when_asked(conn) -> None:
    """The child of PathPlotter: matplotlib imported at once, one figure drawn when asked."""
    try:
        figure()
        job = conn.recv()
        if job is not None:
            plot_paths(*job)
            conn.send(None)
    except (EOFError, KeyboardInterrupt):
        pass
    except Exception as exc:             # reported to the parent as one line, not a traceback here
        conn.send(f'trajectory plot not written: {type(exc).__name__}: {exc}')
    finally:
        conn.close()


def plot_run(path: Path, run) -> None:
    """A closed-loop run: reference, true and estimated paths, and the cross-track error over time."""
    from diffbot.closed_loop import RUN_HEADER
    col = {name: i for i, name in enumerate(RUN_HEADER)}
    r = run.rows
    fig = figure(figsize=(12, 5))
    ax, ax2 = fig.subplots(1, 2, gridspec_kw={'width_ratios': [1.2, 1]})
    ax.plot(run.reference[:, 1], run.reference[:, 2], 'k--', lw=1, label='reference')
    ax.plot(r[:, col['true_x']], r[:, col['true_y']], lw=2, label='true path')
    ax.plot(r[:, col['est_x']], r[:, col['est_y']], lw=1, label=f'estimate ({run.estimator})')
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best')
    ax.set_title(f'{run.scenario}: {run.controller} + {run.estimator}')
    ax2.plot(r[:, col['t']], r[:, col['cross_track']] * 100)
    ax2.set_xlabel('t (s)')
    ax2.set_ylabel('cross-track error of the true pose (cm)')
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
