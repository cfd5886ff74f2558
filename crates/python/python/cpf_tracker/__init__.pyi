"""Real-time multi-object depth tracking with the Coordinate Particle Filter.

Poses are camera-from-object rows ``tx, ty, tz, qx, qy, qz, qw`` (metres,
OpenCV camera frame: x right, y down, z forward); ``(..., 4, 4)`` matrices
are accepted wherever poses are passed in. Depth images are ``(H, W)``
arrays in metres (float32, NaN = no reading) unless said otherwise.
"""

from os import PathLike
from typing import Any, Iterator, Optional, Sequence as Seq, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike[str]]
_Poses = npt.ArrayLike
"""(N, 7) rows tx, ty, tz, qx, qy, qz, qw, or (N, 4, 4) matrices."""

SETTINGS: list[str]
"""Every keyword setting `Tracker` and `track` accept (the flags of
`cpf-tracker track` without their dashes, ``-`` as ``_``)."""

class Camera:
    """A pinhole camera (OpenCV frame; pixel centres at integer coordinates)."""

    def __init__(
        self, width: int, height: int, fx: float, fy: float, cx: float, cy: float
    ) -> None:
        """A camera of ``width × height`` pixels, focal lengths ``fx``, ``fy``
        and principal point (``cx``, ``cy``), all in pixels. Raises
        ValueError for a non-positive size or focal length."""
    @staticmethod
    def kinect_v1() -> Camera:
        """The Kinect v1 camera: 640×480, f = 580, centre (320, 240)."""
    def downsample(self, k: int) -> Camera:
        """This camera with every ``k``-th pixel kept (intrinsics divided by ``k``)."""
    @property
    def width(self) -> int:
        """Image width, pixels."""
    @property
    def height(self) -> int:
        """Image height, pixels."""
    @property
    def fx(self) -> float:
        """Focal length along x, pixels."""
    @property
    def fy(self) -> float:
        """Focal length along y, pixels."""
    @property
    def cx(self) -> float:
        """Principal point column."""
    @property
    def cy(self) -> float:
        """Principal point row."""

class Box:
    """A box centred on its object's origin."""

    def __init__(
        self, size: Tuple[float, float, float], name: Optional[str] = None
    ) -> None:
        """A box with full edge lengths ``size`` (sx, sy, sz) in metres along
        the object's x, y, z axes, and an optional name. Raises ValueError
        for edges that are not finite and > 0."""
    @property
    def size(self) -> Tuple[float, float, float]:
        """Full edge lengths (sx, sy, sz), metres."""
    @property
    def name(self) -> Optional[str]:
        """The box's name, or None."""

class Robot:
    """A robot: a kinematic tree of boxes from a robot description file."""

    def __init__(
        self,
        path: _Path,
        name: Optional[str] = None,
        root_pose: Optional[npt.ArrayLike] = None,
        initial_joints: Optional[Seq[float]] = None,
    ) -> None:
        """The robot described by ``path`` (``.urdf``: URDF, else the robot
        crate's RON). ``name`` defaults to the description's; ``root_pose``
        (7 numbers or a 4×4 matrix, camera-from-root) overrides the
        description's; ``initial_joints`` (one value per joint coordinate)
        defaults to the tree's initial values. OSError if the file cannot
        be read, ValueError if it is not a valid robot."""
    @property
    def name(self) -> str:
        """The robot's name."""
    @property
    def dof(self) -> int:
        """Number of joint coordinates."""
    @property
    def joint_names(self) -> list[str]:
        """Joint coordinate names, in joint-vector order."""
    @property
    def link_names(self) -> list[str]:
        """Link names, in the order of ``Estimate.links``."""
    @property
    def initial_joints(self) -> npt.NDArray[np.float64]:
        """Joint values at the first frame, (dof,)."""
    @property
    def root_pose(self) -> npt.NDArray[np.float64]:
        """Camera-from-root, (7,)."""

class Estimate:
    """One frame's estimate (``Tracker.step``)."""

    @property
    def frame(self) -> int:
        """The frame's index (0 for the first step)."""
    @property
    def time(self) -> float:
        """The frame's time stamp, seconds."""
    @property
    def poses(self) -> npt.NDArray[np.float64]:
        """Camera-from-box of every box, (N, 7); NaN for a box not found
        yet (started without its pose)."""
    @property
    def confidence(self) -> npt.NDArray[np.float64]:
        """Each box's confidence (0–1), (N,); NaN where too few of its
        pixels were unoccluded."""
    @property
    def lost(self) -> npt.NDArray[np.bool_]:
        """Whether each box is declared lost, (N,)."""
    @property
    def joints(self) -> npt.NDArray[np.float64]:
        """The robots' joint vector, robot after robot, (dof,); empty without robots."""
    @property
    def links(self) -> npt.NDArray[np.float64]:
        """Camera-from-link of every robot link, robot after robot, (L, 7);
        empty without robots."""

class Tracker:
    """The streaming tracker of one scene: one ``step`` per depth frame."""

    def __init__(
        self,
        camera: Camera,
        boxes: Optional[Seq[Box]] = None,
        robots: Optional[Seq[Robot]] = None,
        initial_poses: Optional[_Poses] = None,
        filter: str = "cpf",
        evals: int = 2000,
        seed: int = 0,
        **settings: Any,
    ) -> None:
        """A tracker of ``boxes`` starting at ``initial_poses`` ((N, 7) or
        (N, 4, 4); without them the boxes are detected in the first frame
        by their sizes, and a box not found yet has NaN poses) and
        ``robots`` (starting at their initial joints), seen by ``camera``
        (the full-resolution camera of the frames).

        The settings are the flags of ``cpf-tracker track`` as keywords,
        with the same defaults and the same meaning (``SETTINGS`` lists
        them): ``filter`` ("cpf", "pf"), ``blocks`` ("coordinate",
        "object", "split", "limb", "coupled"), ``evals``, ``scheme``,
        ``resample_when`` ("kl:2", "ess:0.5", "always", "never"),
        ``order``, ``process`` ("damped", "paper"), ``noise_scale``,
        ``p_occlude``, ``p_stay_occluded``, ``joint_sigma``,
        ``joint_process`` ("wiener", "velocity"), ``pixel_sigma``,
        ``pixel_sigma_quad``, ``tail_weight``, ``fine`` ("off", "auto":
        robot hands scored at a finer resolution too),
        ``fine_downsample``, ``fine_weight``, ``fine_max_area``, ``recover``
        (bool) and the ``recover_*`` knobs (``recover_search``: "regions",
        "detect"), ``camera_motion`` (bool: a moving camera), ``init``
        ("auto", "given", "detect"), ``paper`` (bool),
        ``init_iterations``, ``downsample`` (8), ``renderer`` ("auto",
        "cpu", "wgpu"), ``likelihood`` ("incremental", "full"), ``seed``.

        Raises ValueError naming the setting for a bad value (e.g.
        ``evals: must be ≥ 1``) and TypeError for an unknown keyword."""
    def step(
        self, depth: npt.ArrayLike, time: float, depth_scale: float = 0.001
    ) -> Estimate:
        """Tracks one frame. ``depth`` is the full-resolution (H, W) image:
        float32/float64 metres (NaN or 0 = no reading) or uint16 in units of
        ``depth_scale`` metres (default millimetres; 0 = no reading).
        ``time`` is the frame's time stamp in seconds, after the previous
        frame's. Releases the GIL while tracking. ValueError for a wrong
        shape, dtype, negative depth or a time not after the previous."""
    @property
    def frames(self) -> int:
        """Frames tracked so far."""
    @property
    def particles(self) -> int:
        """Particles the filter runs with."""
    @property
    def blocks(self) -> int:
        """Sampling blocks per frame."""
    @property
    def box_count(self) -> int:
        """Number of boxes tracked."""
    @property
    def renderer(self) -> str:
        """What renders the likelihood's depth images."""
    @property
    def tracking_seconds(self) -> float:
        """Tracking time so far, seconds."""

class Frames(Iterator[Tuple[float, npt.NDArray[np.float32]]]):
    """A lazy iterator over a sequence's frames."""

    def __iter__(self) -> Frames: ...
    def __next__(self) -> Tuple[float, npt.NDArray[np.float32]]:
        """The next ``(time, depth)``: depth (H, W) float32 metres, NaN = no reading."""
    def __len__(self) -> int:
        """Frames left."""

class Sequence:
    """A recorded sequence (``read_sequence``, ``simulate``)."""

    @property
    def camera(self) -> Camera:
        """The camera of every frame."""
    @property
    def boxes(self) -> list[Box]:
        """The boxes, named as in the sequence."""
    @property
    def initial_poses(self) -> Optional[npt.NDArray[np.float64]]:
        """The boxes' poses at the first frame, (N, 7); None without boxes."""
    @property
    def ground_truth(self) -> Optional[npt.NDArray[np.float64]]:
        """The boxes' true poses, (frames, N, 7); None without ground truth."""
    @property
    def robots(self) -> list[Robot]:
        """The robots, with the sequence's root poses and initial joints."""
    @property
    def times(self) -> npt.NDArray[np.float64]:
        """The frames' time stamps, seconds, (frames,)."""
    @property
    def depth_scale(self) -> float:
        """Metres per PNG unit of the depth frames."""
    def frames(self) -> Frames:
        """A lazy iterator of ``(time, depth)``, depth (H, W) float32 metres
        with NaN = no reading, converted as the CLI converts the PNGs."""
    def frame(self, i: int) -> Tuple[float, npt.NDArray[np.float32]]:
        """Frame ``i`` as ``(time, depth)``."""
    def __len__(self) -> int:
        """Number of frames."""

def render_depth(
    camera: Camera, boxes: Seq[Box], poses: npt.ArrayLike
) -> npt.NDArray[np.float32]:
    """Renders ``B`` hypotheses of ``boxes``: ``poses`` (B, N, 7) or
    (B, N, 4, 4) gives (B, H, W) float32 metres (camera z), NaN where no box
    is hit; (N, 7) or (N, 4, 4) gives one (H, W) image. The CPU rasteriser
    of ``cpf-tracker render --backend cpu``; releases the GIL."""

def kinect(
    depth: npt.ArrayLike,
    camera: Camera,
    seed: int = 0,
    frame: int = 0,
    config: Optional[_Path] = None,
    depth_scale: float = 0.001,
) -> npt.NDArray[np.uint16]:
    """Passes an ideal (H, W) depth image in metres (NaN, 0 or inf =
    nothing) through the Kinect v1 simulator, as ``cpf-tracker render
    --kinect --seed SEED`` does, and returns what that command writes:
    uint16 in units of ``depth_scale`` metres (default millimetres), 0 = no
    reading. ``config`` is a kinect-sim RON file."""

def read_png(path: _Path) -> npt.NDArray[np.uint16]:
    """A 16-bit grey PNG as raw (H, W) uint16 values."""

def read_sequence(path: _Path) -> Sequence:
    """Reads the sequence in directory ``path`` (frames are read lazily).
    OSError if a file cannot be read, ValueError if it is malformed."""

def track(path: _Path, **settings: Any) -> dict[str, Any]:
    """Tracks the sequence in directory ``path`` exactly as ``cpf-tracker
    track`` does with the same settings (keywords as for ``Tracker``, plus
    ``metrics_from``). Returns ``"times"`` (F,), ``"poses"`` (F, N, 7),
    ``"confidence"`` (F, N), ``"lost"`` (F, N), for robots ``"joints"``
    (F, dof) and ``"links"`` (F, L, 7), ``"particles"``,
    ``"ms_per_frame"`` and, with ground truth, ``"trans_rmse_mm"`` and
    ``"rot_rmse_deg"`` (boxes) or ``"joint_rmse_deg"`` (robots)."""

def simulate(
    out: _Path,
    boxes: Optional[int] = None,
    frames: int = 90,
    seed: int = 0,
    table: bool = False,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    kinect: bool = True,
    kinect_config: Optional[_Path] = None,
    depth_scale: float = 0.001,
    max_speed: Optional[float] = None,
    max_angular_speed: Optional[float] = None,
    min_visible: Optional[float] = None,
    scenario: str = "default",
    init_error: Tuple[float, float] = (0.0, 0.0),
) -> Sequence:
    """Simulates a sequence of moving boxes with ground truth into the
    directory ``out``, as ``cpf-tracker simulate`` does for the same flags
    (``boxes`` defaults to 3, ``max_angular_speed`` is degrees per second,
    ``init_error`` is (metres, degrees)), and returns it as read back."""
