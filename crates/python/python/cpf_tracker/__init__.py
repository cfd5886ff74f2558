"""Real-time multi-object depth tracking with the Coordinate Particle Filter.

Render depth images of boxes, simulate a Kinect v1, read and simulate
recorded sequences, and track boxes (and robots) frame by frame on numpy
arrays. Poses are camera-from-object rows ``tx, ty, tz, qx, qy, qz, qw``
(metres, OpenCV camera frame); depth is metres as float32 with NaN where
there is no reading. See docs/python.md in the repository.
"""

from ._native import (  # noqa: F401
    SETTINGS,
    Box,
    Camera,
    Estimate,
    Frames,
    Robot,
    Sequence,
    Tracker,
    kinect,
    read_png,
    read_sequence,
    render_depth,
    simulate,
    track,
)

__all__ = [
    "Camera",
    "Box",
    "Robot",
    "Tracker",
    "Estimate",
    "Sequence",
    "Frames",
    "render_depth",
    "kinect",
    "read_png",
    "read_sequence",
    "track",
    "simulate",
    "SETTINGS",
]
