"""Test helpers for a real X server: start Xvfb, send xdotool input, read its screen.

Xvfb is started with -fbdir, which keeps the screen as an XWD file that we
read directly: a screenshot without any other tool.
"""
from __future__ import annotations

import os
import shutil
import struct
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

SCREEN = (800, 600)


def tools_missing() -> list[str]:
    return [tool for tool in ("Xvfb", "xdotool") if shutil.which(tool) is None]


def stop_process(process: subprocess.Popen, grace: float) -> None:
    """Terminate ``process``, killing it if it has not ended after ``grace`` seconds."""
    if process.poll() is not None:
        return
    process.terminate()
    try:
        process.wait(grace)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def read_xwd(path) -> np.ndarray:
    """An XWD file of a 24/32-bit TrueColor screen as (H, W, 3) uint8."""
    data = Path(path).read_bytes()
    header = struct.unpack(">25I", data[:100])
    header_size, width, height = header[0], header[4], header[5]
    byte_order, bits_per_pixel, bytes_per_line = header[7], header[11], header[12]
    red_mask, ncolors = header[14], header[19]
    if bits_per_pixel != 32:
        raise ValueError(f"expected a 32-bit XWD screen, got {bits_per_pixel} bits per pixel")
    start = header_size + 12 * ncolors
    raw = np.frombuffer(data, dtype=np.uint8, count=bytes_per_line * height, offset=start)
    pixels = raw.reshape(height, bytes_per_line)[:, :width * 4].reshape(height, width, 4)
    if byte_order == 1:  # MSBFirst: bytes are X R G B
        pixels = pixels[:, :, ::-1]
    # now B G R X in memory for the usual red mask 0xff0000
    if red_mask != 0xFF0000:
        raise ValueError(f"unexpected XWD red mask 0x{red_mask:x}")
    return np.ascontiguousarray(pixels[:, :, 2::-1])


class Xvfb:
    """A private X server on a free display number; use as a context manager."""

    def __init__(self, size=SCREEN):
        self.size = size
        self.fbdir = Path(tempfile.mkdtemp(prefix="particles-xvfb-"))
        self.process = None
        self.display = None

    def __enter__(self) -> Xvfb:
        for number in range(90, 190):
            if os.path.exists(f"/tmp/.X{number}-lock") or \
                    os.path.exists(f"/tmp/.X11-unix/X{number}"):
                continue
            process = subprocess.Popen(
                ["Xvfb", f":{number}", "-screen", "0", f"{self.size[0]}x{self.size[1]}x24",
                 "-nolisten", "tcp", "-fbdir", str(self.fbdir)],
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and process.poll() is None:
                if (self.fbdir / "Xvfb_screen0").exists() and \
                        os.path.exists(f"/tmp/.X11-unix/X{number}"):
                    self.process, self.display = process, f":{number}"
                    return self
                time.sleep(0.05)
            process.kill()
            process.wait()
        raise RuntimeError("could not start Xvfb on any display :90 .. :189")

    def __exit__(self, *exc) -> None:
        if self.process is not None:
            stop_process(self.process, 5)
        shutil.rmtree(self.fbdir, ignore_errors=True)

    @property
    def env(self) -> dict:
        env = dict(os.environ, DISPLAY=self.display)
        env.pop("WAYLAND_DISPLAY", None)
        return env

    def screenshot(self) -> np.ndarray:
        return read_xwd(self.fbdir / "Xvfb_screen0")

    def xdotool(self, *args: str) -> str:
        result = subprocess.run(["xdotool", *args], env=self.env, capture_output=True,
                                text=True, timeout=30)
        if result.returncode != 0:
            raise RuntimeError(f"xdotool {' '.join(args)} failed: {result.stderr.strip()}")
        return result.stdout
