# SPDX-License-Identifier: GPL-3.0-or-later
"""Runs `weft bake --progress json` as a subprocess and reads its bake protocol.

The protocol (weft's docs/blender.md, "The bake protocol"): one JSON object a line on stdout, `start`,
then `frame` per frame, then `done` or `error`. Two reader threads drain stdout and stderr into
a queue, so neither pipe fills and blocks weft, and `poll()` never blocks Blender's UI.
"""
import json
import os
import queue
import re
import shutil
import subprocess
import threading
import time

PROTOCOL = 1


class WeftError(Exception):
    """A message for the user (a missing binary, a bad mesh, an unstable bake)."""


def find_weft(configured):
    """The weft program: the add-on preference if set, else `weft` on PATH."""
    if configured:
        path = os.path.abspath(os.path.expanduser(configured))
        if not os.path.isfile(path):
            raise WeftError(f"weft was not found at {path} (set its path in the weft cloth "
                            "add-on's preferences, or leave it empty to use weft on PATH)")
        return path
    path = shutil.which("weft")
    if path is None:
        raise WeftError("weft was not found on PATH: install it (cargo install --path . in "
                        "weft's repository) or set its path in the weft cloth add-on's preferences")
    return path


def check_version(path):
    """weft's version after checking that it speaks this add-on's protocol."""
    try:
        out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
    except OSError as e:
        raise WeftError(f"cannot run {path}: {e.strerror or e}") from None
    except subprocess.TimeoutExpired:
        raise WeftError(f"{path} --version did not answer in 30 s") from None
    m = re.match(r"weft (\S+)(?: \(protocol (\d+)\))?", out.stdout.strip())
    if out.returncode != 0 or m is None:
        raise WeftError(f"{path} is not weft (`--version` printed {out.stdout.strip()!r})")
    version, protocol = m.group(1), m.group(2)
    if protocol is None or int(protocol) != PROTOCOL:
        raise WeftError(f"weft {version} at {path} speaks bake protocol {protocol or 'none'}, "
                        f"this add-on needs protocol {PROTOCOL}: install a matching weft")
    return version


def presets(path):
    """weft's presets, as `weft presets list --json` reports them."""
    out = subprocess.run([path, "presets", "list", "--json"], capture_output=True, text=True,
                         timeout=30)
    if out.returncode != 0:
        raise WeftError(out.stderr.strip() or f"{path} presets list failed")
    return json.loads(out.stdout)["presets"]


class BakeJob:
    """One `weft bake` run. `poll()` returns the protocol events that arrived since the last call."""

    def __init__(self, weft, scene_file, output, extra=()):
        self.command = [weft, "bake", scene_file, "-o", output, "--progress", "json", *extra]
        self.events = queue.Queue()
        self.stderr = []
        self.frames = []
        self.done = None
        self.error = None
        self.started = time.monotonic()
        try:
            self.process = subprocess.Popen(
                self.command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                stdin=subprocess.DEVNULL, text=True, bufsize=1)
        except OSError as e:
            raise WeftError(f"cannot run {weft}: {e.strerror or e}") from None
        self._threads = [
            threading.Thread(target=self._read_stdout, daemon=True),
            threading.Thread(target=self._read_stderr, daemon=True),
        ]
        for t in self._threads:
            t.start()

    def _read_stdout(self):
        for line in self.process.stdout:
            line = line.strip()
            if not line:
                continue
            try:
                self.events.put(json.loads(line))
            except json.JSONDecodeError:
                self.events.put({"event": "text", "message": line})

    def _read_stderr(self):
        for line in self.process.stderr:
            self.stderr.append(line.rstrip("\n"))

    def poll(self):
        got = []
        while True:
            try:
                event = self.events.get_nowait()
            except queue.Empty:
                break
            kind = event.get("event")
            if kind == "frame":
                self.frames.append(event["frame"])
            elif kind == "done":
                self.done = event
            elif kind == "error":
                self.error = event
            got.append(event)
        return got

    def finished(self):
        """True once weft has exited and every line it printed has been read."""
        if self.process.poll() is None:
            return False
        for t in self._threads:
            t.join()
        return True

    def wait(self, on_event=None, interval=0.05):
        """Blocks until weft exits; `on_event(event)` for each event as it arrives."""
        while True:
            ended = self.finished()
            for event in self.poll():
                if on_event:
                    on_event(event)
            if ended:
                return self.result()
            time.sleep(interval)

    def cancel(self):
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        for t in self._threads:
            t.join()

    def warnings(self):
        """weft's warnings (a mesh too coarse for the fabric's folds…), as it printed them."""
        return [line[len("warning: "):] for line in self.stderr if line.startswith("warning: ")]

    def result(self):
        """The `done` event, or WeftError with weft's message."""
        self.poll()
        if self.done is not None and self.process.returncode == 0:
            return self.done
        if self.error is not None:
            raise WeftError(self.error["message"])
        tail = "\n".join(self.stderr[-5:]) or f"exit status {self.process.returncode}"
        raise WeftError(f"weft stopped without finishing the bake: {tail}")
