"""Decoding clips with OpenCV, a decoder independent of the PyAV that wrote them."""

from pathlib import Path

import cv2
import numpy as np


def decode_with_opencv(path: Path) -> list[np.ndarray]:
    """Every frame of a clip as BGR uint8."""
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames
