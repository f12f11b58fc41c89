"""Stop training cleanly on SIGTERM: finish the step, checkpoint, export, then die of the signal.

A scheduler (Slurm, Kubernetes, ``timeout``, a session that ends) sends SIGTERM, often to the whole
process group, and kills for good a few seconds later. Two things used to go wrong: the DataLoader
worker died first, so the trainer reported an internal error ("DataLoader worker ... killed by
signal: Terminated"), and the steps since the last periodic checkpoint were lost.

:class:`GracefulStop` turns SIGTERM into a flag that the training loop reads between optimiser steps
(never in the middle of one, so the checkpoint is consistent); :func:`ignore_sigterm` is the
DataLoader ``worker_init_fn`` that leaves the workers to the main process, which shuts them down.
After saving, :meth:`GracefulStop.resignal` restores the previous handler and raises the signal
again: under ``frsnet train`` that is the CLI's (exit 143, "frsnet: terminated"); in a plain Python
process, the default (killed by SIGTERM), just later.
"""
from __future__ import annotations

import signal
import threading


def ignore_sigterm(_worker_id: int = 0) -> None:
    """DataLoader ``worker_init_fn``: the worker ignores SIGTERM (the main process stops it)."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


class GracefulStop:
    """Context manager: while inside, SIGTERM sets :attr:`requested` instead of acting.

    Outside the main thread (where handlers cannot be installed) it does nothing and
    :attr:`armed` is False.
    """

    def __init__(self) -> None:
        self.requested = False
        self.armed = False
        self._previous = None

    def _handler(self, signum, frame) -> None:
        self.requested = True

    def __enter__(self) -> "GracefulStop":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGTERM, self._handler)
            self.armed = True
        return self

    def restore(self) -> None:
        """Put the previous handler back (idempotent)."""
        if self.armed:
            signal.signal(signal.SIGTERM, self._previous if self._previous is not None else signal.SIG_DFL)
            self.armed = False

    def resignal(self) -> None:
        """If SIGTERM was requested: restore the previous handler and raise SIGTERM again."""
        self.restore()
        if self.requested:
            signal.raise_signal(signal.SIGTERM)

    def __exit__(self, *exc) -> None:
        self.restore()
