"""A live meshcat server for the viewer: started, drawn into, stopped with nothing left running."""

from __future__ import annotations

import contextlib
import io
import signal
import subprocess
import time

import meshcat


class LiveViewer:
    """meshcat's ZeroMQ/web server in a subprocess (a free port from 7000 up) and its Visualizer.

    Use as a context manager, or call :meth:`stop`: the server process is killed and waited for
    (meshcat itself only does so at interpreter exit, which a SIGTERM skips).
    """

    def __init__(self) -> None:
        with contextlib.redirect_stdout(io.StringIO()):          # meshcat prints its URL; we say it once
            self.visualizer = meshcat.Visualizer()
        self.process: subprocess.Popen = self.visualizer.window.server_proc

    @property
    def url(self) -> str:
        return self.visualizer.url()

    def wait(self) -> None:
        """Block until Ctrl-C or SIGTERM (either stops the viewer), or the server exits by itself."""
        previous = signal.signal(signal.SIGTERM, _interrupt)
        try:
            while self.process.poll() is None:
                time.sleep(0.2)
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, previous)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        for stream in (self.process.stdout, self.process.stderr):
            if stream is not None:
                stream.close()

    def __enter__(self) -> "LiveViewer":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _interrupt(signum, frame) -> None:
    """SIGTERM handled as Ctrl-C, so that the server is stopped on the way out."""
    raise KeyboardInterrupt
