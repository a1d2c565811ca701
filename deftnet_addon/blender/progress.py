"""Progress of long work: the window manager's progress indicator with a status-bar text,
as a context manager around work done at once (:func:`progress`), and chunked jobs run by
operators as modal, cancellable jobs (:class:`JobOperator`).

A job is any object with ``step() -> bool`` (do one chunk; whether chunks remain),
``run(progress)`` (every remaining chunk now), ``done`` and ``total`` (work units) and
``cancelled_message()``, such as :class:`~..core.forecast.BakeJob`.
"""
from contextlib import contextmanager

import bpy

from ..core.errors import DeftNetError, sentence

CANCEL_EVENTS = {'ESC', 'RIGHTMOUSE'}
TICK_SECONDS = 0.01                      # a modal job's timer: one chunk per tick


class Progress:
    """The progress indicator from 0 to ``total`` and, under a window, ``label`` with the
    percentage in the status bar (with ``hint``, e.g. how to cancel). Ended by :meth:`end`."""

    def __init__(self, context, total: float = 1.0, label: str = "", hint: str = ""):
        self._wm = context.window_manager
        show_text = not bpy.app.background and context.window is not None
        self._workspace = getattr(context, "workspace", None) if show_text else None
        self.total, self.label, self.hint = max(float(total), 1e-9), label, hint
        self._wm.progress_begin(0.0, self.total)
        self.update(0.0)

    def update(self, value: float) -> None:
        """Show ``value`` (of ``total``) done."""
        self._wm.progress_update(value)
        if self._workspace is not None and self.label:
            text = f"{self.label}: {100.0 * value / self.total:.0f}%"
            self._workspace.status_text_set(f"{text}  ({self.hint})" if self.hint else text)

    def end(self) -> None:
        """Hide the indicator and the status text (again harmless)."""
        if self._wm is None:
            return
        self._wm.progress_end()
        if self._workspace is not None:
            self._workspace.status_text_set(None)
        self._wm = self._workspace = None


@contextmanager
def progress(context, total: float = 1.0, label: str = ""):
    """``with progress(context, total) as step:`` shows progress while the block runs;
    ``step(value)`` reports ``value`` of ``total`` done. Ended however the block ends."""
    bar = Progress(context, total, label)
    try:
        yield bar.update
    finally:
        bar.end()


class JobOperator:
    """Mixin of operators whose long work is a job (see the module doc). Their code calls
    :meth:`run_job` and implements ``finish(context, job, cancelled) -> set``.

    Invoked under a window the job runs as a modal operator: a timer runs one chunk per
    tick with the progress in the status bar, other events pass through, and Esc or a right
    click stops it after the current chunk. Executed (scripts, ``EXEC_DEFAULT``), or invoked
    in background mode, it runs to the end at once through the same steps.
    """

    def invoke(self, context, event):
        self._modal = not bpy.app.background and context.window is not None
        return self.execute(context)

    def run_job(self, context, job) -> set:
        """Run ``job`` (modal when invoked under a window); returns the operator result."""
        if not getattr(self, "_modal", False):
            with progress(context, job.total, self.bl_label) as step:
                job.run(step)
            return self.finish(context, job, False)
        self._begin(context, job)
        context.window_manager.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def _begin(self, context, job):
        """Hold ``job``, show its progress and start the timer whose ticks run its steps."""
        self._job = job
        self._bar = Progress(context, job.total, self.bl_label, "Esc to cancel")
        self._timer = context.window_manager.event_timer_add(TICK_SECONDS, window=context.window)

    def modal(self, context, event):
        if event.type in CANCEL_EVENTS:
            return self._stop(context, cancelled=True)
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        try:
            more = self._job.step()
        except Exception as err:                       # never leave the timer running
            self._end(context)
            if not isinstance(err, DeftNetError):
                raise
            self.report({'ERROR'}, sentence(str(err)))
            return {'CANCELLED'}
        self._bar.update(self._job.done)
        return {'RUNNING_MODAL'} if more else self._stop(context, cancelled=False)

    def cancel(self, context):
        """Blender ends the job (a file is loaded, the window closes): tidy up."""
        self._end(context)

    def _stop(self, context, cancelled):
        self._end(context)
        return self.finish(context, self._job, cancelled)

    def _end(self, context):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
        self._bar.end()
