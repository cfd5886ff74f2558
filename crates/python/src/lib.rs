//! `cpf_tracker`: the CPF depth tracker for Python (PyO3 + numpy), built
//! by maturin (`pip install ./crates/python`; see docs/python.md).
//!
//! A thin layer over the workspace's libraries, on numpy arrays:
//! [`render_depth`] (depth-render's CPU rasteriser), [`kinect`] (the
//! kinect-sim sensor model), [`read_sequence`] and [`simulate`] (the
//! sequence format and scene-sim), and [`PyTracker`], the streaming
//! tracker (`tracker::stream::Tracker`) stepped one depth frame at a time,
//! and [`track`], a whole recorded sequence tracked exactly as
//! `cpf-tracker track` tracks it. The settings are the CLI's flags as
//! keywords ([`settings`]). The GIL is released while rendering,
//! simulating, reading frames and tracking.
//!
//! Conventions (the workspace's): OpenCV camera frame, poses
//! camera-from-object as `(…, 7)` rows `tx, ty, tz, qx, qy, qz, qw`
//! (metres; `(…, 4, 4)` matrices are accepted as input), depth in metres
//! as float32 with NaN where there is no reading.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use depth_render::{Camera, Shape};
use nalgebra::Isometry3;
use numpy::PyArrayDyn;
use pyo3::exceptions::PyStopIteration;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use sequence::{Sequence, SequenceRobot};
use tracker::stream::{Estimate, GroundTruth, TrackScene, Tracker};

mod convert;
mod errors;
mod settings;

use convert::{
    array, depth_from, nan_for_no_surface, placed_poses_array, poses_array, poses_from, value_error,
};
use errors::{to_py, track_error};
use settings::Settings;

/// A pinhole camera (OpenCV frame: x right, y down, z forward; pixel
/// centres at integer coordinates).
#[pyclass(module = "cpf_tracker", name = "Camera", frozen, eq, from_py_object)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyCamera {
    inner: Camera,
}

#[pymethods]
impl PyCamera {
    /// A camera of `width × height` pixels with focal lengths `fx`, `fy`
    /// and principal point (`cx`, `cy`), in pixels.
    #[new]
    fn new(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> PyResult<Self> {
        let inner = Camera {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
        };
        inner.validate().map_err(|e| to_py(&e))?;
        Ok(PyCamera { inner })
    }

    /// The Kinect v1 camera: 640×480, f = 580, centre (320, 240).
    #[staticmethod]
    fn kinect_v1() -> Self {
        PyCamera {
            inner: Camera::KINECT_V1,
        }
    }

    /// This camera with every `k`-th pixel kept (fx, fy, cx, cy divided by `k`).
    fn downsample(&self, k: u32) -> PyResult<Self> {
        if k == 0 || k > self.inner.width.min(self.inner.height) {
            return Err(value_error(format!(
                "downsample: must be in 1..={}, got {k}",
                self.inner.width.min(self.inner.height)
            )));
        }
        Ok(PyCamera {
            inner: self.inner.downsample(k),
        })
    }

    /// Image width, pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.inner.width
    }
    /// Image height, pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.inner.height
    }
    /// Focal length along x, pixels.
    #[getter]
    fn fx(&self) -> f64 {
        self.inner.fx
    }
    /// Focal length along y, pixels.
    #[getter]
    fn fy(&self) -> f64 {
        self.inner.fy
    }
    /// Principal point column.
    #[getter]
    fn cx(&self) -> f64 {
        self.inner.cx
    }
    /// Principal point row.
    #[getter]
    fn cy(&self) -> f64 {
        self.inner.cy
    }

    fn __repr__(&self) -> String {
        let c = &self.inner;
        format!(
            "Camera(width={}, height={}, fx={:?}, fy={:?}, cx={:?}, cy={:?})",
            c.width, c.height, c.fx, c.fy, c.cx, c.cy
        )
    }
}

/// A box centred on its object's origin, with full edge lengths `size`
/// (sx, sy, sz) in metres along the object's x, y and z axes.
#[pyclass(module = "cpf_tracker", name = "Box", frozen, eq, from_py_object)]
#[derive(Debug, Clone, PartialEq)]
pub struct PyBoxShape {
    size: [f64; 3],
    name: Option<String>,
}

impl PyBoxShape {
    fn shape(&self) -> Shape {
        Shape::Box { size: self.size }
    }
}

#[pymethods]
impl PyBoxShape {
    /// A box of full edge lengths `size` (three numbers, metres), with an
    /// optional `name` (sequences name their boxes).
    #[new]
    #[pyo3(signature = (size, name=None))]
    fn new(size: [f64; 3], name: Option<String>) -> PyResult<Self> {
        Shape::Box { size }.validate("Box").map_err(|e| to_py(&e))?;
        Ok(PyBoxShape { size, name })
    }

    /// Full edge lengths (sx, sy, sz), metres.
    #[getter]
    fn size(&self) -> (f64, f64, f64) {
        (self.size[0], self.size[1], self.size[2])
    }

    /// The box's name (`None` when none was given).
    #[getter]
    fn name(&self) -> Option<String> {
        self.name.clone()
    }

    fn __repr__(&self) -> String {
        let [x, y, z] = self.size;
        match &self.name {
            Some(n) => format!("Box(({x:?}, {y:?}, {z:?}), name={n:?})"),
            None => format!("Box(({x:?}, {y:?}, {z:?}))"),
        }
    }
}

/// A robot: a kinematic tree of boxes from a robot description (the robot
/// crate's RON, or URDF), placed in the camera frame by its root pose,
/// with the joint values it starts from.
#[pyclass(module = "cpf_tracker", name = "Robot", frozen, from_py_object)]
#[derive(Debug, Clone)]
pub struct PyRobot {
    inner: SequenceRobot,
}

#[pymethods]
impl PyRobot {
    /// The robot described by the file `path` (`.urdf`: URDF, else the
    /// robot crate's RON). `name` defaults to the description's;
    /// `root_pose` (7 numbers or a 4×4 matrix, camera-from-root) overrides
    /// the description's; `initial_joints` (one value per joint
    /// coordinate) defaults to the tree's initial joint values.
    #[new]
    #[pyo3(signature = (path, name=None, root_pose=None, initial_joints=None))]
    fn new(
        path: PathBuf,
        name: Option<String>,
        root_pose: Option<&Bound<'_, PyAny>>,
        initial_joints: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let root = match root_pose {
            Some(p) => Some(poses_from(p, "root_pose", 0)?.1[0]),
            None => None,
        };
        let desc = robot::RobotDescription::load(&path).map_err(|e| to_py(&e))?;
        let name = name.unwrap_or(desc.name.clone());
        let r = SequenceRobot::from_file(name, &path, root, Vec::new()).map_err(|e| to_py(&e))?;
        let q = initial_joints.unwrap_or_else(|| r.tree().initial_q().to_vec());
        if q.len() != r.dof() || !q.iter().all(|v| v.is_finite()) {
            return Err(value_error(format!(
                "initial_joints: expected {} finite values (one per joint coordinate), got {q:?}",
                r.dof()
            )));
        }
        Ok(PyRobot {
            inner: r.with_initial_joints(q),
        })
    }

    /// The robot's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }
    /// Number of joint coordinates.
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }
    /// The joint coordinates' names, in joint-vector order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.tree().coordinate_names().to_vec()
    }
    /// The links' names, in the order of `Estimate.links`.
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.inner
            .tree()
            .links()
            .iter()
            .map(|l| l.name.clone())
            .collect()
    }
    /// The joint values at the first frame, shape (dof,).
    #[getter]
    fn initial_joints<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let q = self.inner.initial_joints().to_vec();
        let n = q.len();
        array(py, q, &[n])
    }
    /// Camera-from-root, shape (7,).
    #[getter]
    fn root_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        poses_array(py, &[*self.inner.root_pose()], &[])
    }

    fn __repr__(&self) -> String {
        format!(
            "Robot(name={:?}, dof={}, links={})",
            self.inner.name(),
            self.inner.dof(),
            self.inner.tree().links().len()
        )
    }
}

/// Boxes given as a list of `Box`.
fn boxes_of(boxes: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<PyBoxShape>> {
    let Some(b) = boxes else {
        return Ok(Vec::new());
    };
    let list = b
        .try_iter()
        .map_err(|_| value_error("boxes: expected a list of Box"))?;
    list.enumerate()
        .map(|(i, item)| {
            let item = item?;
            item.extract::<PyBoxShape>()
                .map_err(|_| value_error(format!("boxes[{i}]: expected a Box, got {item}")))
        })
        .collect()
}

/// Robots given as a list of `Robot`.
fn robots_of(robots: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<SequenceRobot>> {
    let Some(r) = robots else {
        return Ok(Vec::new());
    };
    let list = r
        .try_iter()
        .map_err(|_| value_error("robots: expected a list of Robot"))?;
    list.enumerate()
        .map(|(i, item)| {
            let item = item?;
            item.extract::<PyRobot>()
                .map(|r| r.inner)
                .map_err(|_| value_error(format!("robots[{i}]: expected a Robot, got {item}")))
        })
        .collect()
}

/// Renders a batch of `B` hypotheses of the same boxes, seen by `camera`:
/// `poses` has shape (B, N, 7) (or (B, N, 4, 4)), one camera-from-box pose
/// per box and hypothesis, and the result has shape (B, H, W), float32
/// metres (camera z), NaN where no box is hit. Poses of shape (N, 7) (or
/// (N, 4, 4)) render one image of shape (H, W). The CPU rasteriser of
/// `cpf-tracker render --backend cpu`, in parallel over hypotheses.
#[pyfunction]
fn render_depth<'py>(
    py: Python<'py>,
    camera: PyCamera,
    boxes: &Bound<'py, PyAny>,
    poses: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let shapes: Vec<Shape> = boxes_of(Some(boxes))?.iter().map(|b| b.shape()).collect();
    let shape = convert::float_array(poses, "poses")?.shape().to_vec();
    // (B, N, 7) and (B, N, 4, 4) are batches; (N, 7) and (N, 4, 4) one image.
    let batched = (shape.len() == 3 && shape[2] == 7) || shape.len() == 4;
    let (lead, poses) = poses_from(poses, "poses", if batched { 2 } else { 1 })?;
    let (b, n) = if batched {
        (lead[0], lead[1])
    } else {
        (1, lead[0])
    };
    if n != shapes.len() {
        return Err(value_error(format!(
            "poses: {n} poses per hypothesis for {} boxes",
            shapes.len()
        )));
    }
    let cam = camera.inner;
    let mut out = vec![0.0f32; b * cam.pixel_count()];
    py.detach(|| depth_render::cpu::render_batch(&cam, &shapes, &poses, &mut out))
        .map_err(|e| to_py(&e))?;
    nan_for_no_surface(&mut out);
    let (h, w) = (cam.height as usize, cam.width as usize);
    if batched {
        array(py, out, &[b, h, w])
    } else {
        array(py, out, &[h, w])
    }
}

/// Passes an ideal depth image (H, W) in metres (NaN, 0 or +inf = nothing
/// there) seen by `camera` through the Kinect v1 simulator (projector
/// shadows, disparity quantisation, edge dropout, noise), as
/// `cpf-tracker render --kinect --seed SEED` does, and returns what that
/// command writes: uint16 in units of `depth_scale` metres (default
/// 0.001: millimetres), 0 = no reading (also for depths beyond 65535
/// units). `config` is a kinect-sim configuration file (RON; fields left
/// out take the defaults). The same seed and frame give the same image.
#[pyfunction]
#[pyo3(signature = (depth, camera, seed=0, frame=0, config=None, depth_scale=0.001))]
fn kinect<'py>(
    py: Python<'py>,
    depth: &Bound<'py, PyAny>,
    camera: PyCamera,
    seed: u64,
    frame: u64,
    config: Option<PathBuf>,
    depth_scale: f64,
) -> PyResult<Bound<'py, PyArrayDyn<u16>>> {
    let cam = camera.inner;
    if !(depth_scale.is_finite() && depth_scale > 0.0) {
        return Err(value_error(format!(
            "depth_scale: must be finite and > 0, got {depth_scale}"
        )));
    }
    let ideal = depth_from(depth, "depth", cam.width, cam.height, 0.001)?;
    let cfg = match &config {
        Some(p) => kinect_sim::KinectConfig::load(p).map_err(|e| to_py(&e))?,
        None => kinect_sim::KinectConfig::default(),
    };
    let values = py.detach(|| -> Result<Vec<u16>, String> {
        let sim = kinect_sim::KinectSim::new(cfg, cam).map_err(|e| errors::one_line(&e))?;
        let out = sim
            .simulate(&ideal, seed, frame)
            .map_err(|e| errors::one_line(&e))?;
        let mut values = vec![0u16; out.len()];
        depth_render::png::depth_to_u16(&out, depth_scale, &mut values)
            .map_err(|e| errors::one_line(&e))?;
        Ok(values)
    });
    let values = values.map_err(value_error)?;
    array(py, values, &[cam.height as usize, cam.width as usize])
}

/// Reads a 16-bit grey PNG (a sequence's depth frame, or what
/// `cpf-tracker render` writes) as a uint16 array (H, W) of raw values.
#[pyfunction]
fn read_png<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyArrayDyn<u16>>> {
    let (w, h, values) =
        py.detach(|| depth_render::png::read_u16_png(&path).map_err(|e| to_py(&e)))?;
    array(py, values, &[h as usize, w as usize])
}

/// One frame's estimate ([`PyTracker::step`]).
#[pyclass(module = "cpf_tracker", name = "Estimate", frozen)]
pub struct PyEstimate {
    /// The frame's index (0 for the first step).
    #[pyo3(get)]
    frame: usize,
    /// The frame's time stamp, seconds.
    #[pyo3(get)]
    time: f64,
    /// Camera-from-box of every box, (N, 7).
    #[pyo3(get)]
    poses: Py<PyAny>,
    /// Each box's confidence (0–1), (N,); NaN where too few of its pixels
    /// were unoccluded.
    #[pyo3(get)]
    confidence: Py<PyAny>,
    /// Whether each box is declared lost, (N,) bool.
    #[pyo3(get)]
    lost: Py<PyAny>,
    /// The robots' joint vector, robot after robot, (dof,); empty without robots.
    #[pyo3(get)]
    joints: Py<PyAny>,
    /// Camera-from-link of every robot link, robot after robot, (L, 7);
    /// empty without robots.
    #[pyo3(get)]
    links: Py<PyAny>,
}

#[pymethods]
impl PyEstimate {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let n = self.poses.bind(py).len()?;
        Ok(format!(
            "Estimate(frame={}, time={:?}, boxes={n})",
            self.frame, self.time
        ))
    }
}

impl PyEstimate {
    fn new(py: Python<'_>, e: &Estimate) -> PyResult<Self> {
        let n = e.boxes.len();
        let conf: Vec<f64> = e
            .status
            .iter()
            .map(|s| s.confidence.unwrap_or(f64::NAN))
            .collect();
        let lost: Vec<bool> = e.status.iter().map(|s| s.lost).collect();
        let (nc, nl) = (conf.len(), lost.len());
        Ok(PyEstimate {
            frame: e.frame,
            time: e.time,
            poses: placed_poses_array(py, &e.boxes, &e.placed, &[n])?
                .into_any()
                .unbind(),
            confidence: array(py, conf, &[nc])?.into_any().unbind(),
            lost: array(py, lost, &[nl])?.into_any().unbind(),
            joints: array(py, e.joints.clone(), &[e.joints.len()])?
                .into_any()
                .unbind(),
            links: poses_array(py, &e.links, &[e.links.len()])?
                .into_any()
                .unbind(),
        })
    }
}

/// The streaming tracker of one scene (`tracker::stream::Tracker`).
#[pyclass(module = "cpf_tracker", name = "Tracker")]
pub struct PyTracker {
    inner: Mutex<Tracker>,
    /// The last frame's converted depth (reused: no allocation per frame).
    depth: Mutex<Vec<f32>>,
    camera: Camera,
    boxes: usize,
}

/// The scene of `camera`, `boxes` (with `initial_poses`) and `robots`.
fn scene_of(
    camera: Camera,
    boxes: &[PyBoxShape],
    robots: &[SequenceRobot],
    initial_poses: Option<&Bound<'_, PyAny>>,
) -> PyResult<TrackScene> {
    // Without initial poses the boxes are detected in the first frame.
    let initial = match initial_poses {
        Some(p) => poses_from(p, "initial_poses", 1)?.1,
        None => Vec::new(),
    };
    if initial_poses.is_some() && initial.len() != boxes.len() {
        return Err(value_error(format!(
            "initial_poses: {} poses for {} boxes",
            initial.len(),
            boxes.len()
        )));
    }
    Ok(TrackScene {
        camera,
        box_names: boxes
            .iter()
            .enumerate()
            .map(|(i, b)| b.name.clone().unwrap_or_else(|| format!("box{i}")))
            .collect(),
        box_shapes: boxes.iter().map(|b| b.shape()).collect(),
        initial_poses: initial,
        robots: robots.iter().map(|r| r.tree().clone()).collect(),
        initial_q: robots
            .iter()
            .flat_map(|r| r.initial_joints().iter().copied())
            .collect(),
    })
}

#[pymethods]
impl PyTracker {
    /// A tracker of `boxes` (a list of Box, starting at `initial_poses`,
    /// (N, 7) or (N, 4, 4); without them detected in the first frame) and `robots` (a list of Robot, starting at
    /// their initial joints) seen by `camera`. The settings are the flags
    /// of `cpf-tracker track` as keywords (`--resample-when` as
    /// `resample_when`, on/off flags as bools), with the same defaults; the
    /// same settings give the same TrackConfig and so the same tracks.
    #[new]
    #[pyo3(
        signature = (camera, boxes=None, robots=None, initial_poses=None, filter=None, evals=None, seed=None, **settings),
        text_signature = "(camera, boxes=None, robots=None, initial_poses=None, filter='cpf', evals=2000, seed=0, **settings)"
    )]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        camera: PyCamera,
        boxes: Option<&Bound<'_, PyAny>>,
        robots: Option<&Bound<'_, PyAny>>,
        initial_poses: Option<&Bound<'_, PyAny>>,
        filter: Option<&Bound<'_, PyAny>>,
        evals: Option<&Bound<'_, PyAny>>,
        seed: Option<&Bound<'_, PyAny>>,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let mut s = Settings::from_kwargs(settings)?;
        for (k, v) in [("filter", filter), ("evals", evals), ("seed", seed)] {
            if let Some(v) = v {
                s.set(k, v)?;
            }
        }
        let config = s.config()?;
        let boxes = boxes_of(boxes)?;
        let robots = robots_of(robots)?;
        let scene = scene_of(camera.inner, &boxes, &robots, initial_poses)?;
        let tracker = py
            .detach(|| Tracker::new(&scene, &config))
            .map_err(track_error)?;
        Ok(PyTracker {
            inner: Mutex::new(tracker),
            depth: Mutex::new(Vec::new()),
            camera: camera.inner,
            boxes: boxes.len(),
        })
    }

    /// Tracks one frame: `depth` is its full-resolution depth image (H, W),
    /// float32/float64 metres (NaN or 0 = no reading) or uint16 in units of
    /// `depth_scale` metres (default 0.001: millimetres; 0 = no reading);
    /// `time` its time stamp in seconds, after the previous frame's.
    #[pyo3(signature = (depth, time, depth_scale=0.001))]
    fn step(
        &self,
        py: Python<'_>,
        depth: &Bound<'_, PyAny>,
        time: f64,
        depth_scale: f64,
    ) -> PyResult<PyEstimate> {
        let mut d = self.depth.lock().unwrap_or_else(|p| p.into_inner());
        convert::depth_into(
            depth,
            "depth",
            self.camera.width,
            self.camera.height,
            depth_scale,
            &mut d,
        )?;
        let d = &*d;
        let est = py.detach(|| {
            let mut t = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            t.step(d, time).cloned()
        });
        PyEstimate::new(py, &est.map_err(track_error)?)
    }

    /// Frames tracked so far.
    #[getter]
    fn frames(&self) -> usize {
        self.lock().frames()
    }
    /// Particles the filter runs with.
    #[getter]
    fn particles(&self) -> usize {
        self.lock().particles()
    }
    /// Sampling blocks per frame.
    #[getter]
    fn blocks(&self) -> usize {
        self.lock().blocks()
    }
    /// Number of boxes tracked.
    #[getter]
    fn box_count(&self) -> usize {
        self.boxes
    }
    /// What renders the likelihood's depth images.
    #[getter]
    fn renderer(&self) -> String {
        self.lock().renderer().to_string()
    }
    /// Tracking time so far, seconds (the filter steps, not the frame
    /// conversion).
    #[getter]
    fn tracking_seconds(&self) -> f64 {
        self.lock().tracking_seconds()
    }

    fn __repr__(&self) -> String {
        format!("{:?}", self.lock())
    }
}

impl PyTracker {
    fn lock(&self) -> std::sync::MutexGuard<'_, Tracker> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A recorded sequence ([`read_sequence`]): its camera, boxes, initial
/// state, robots and lazily read frames.
#[pyclass(module = "cpf_tracker", name = "Sequence", frozen)]
pub struct PySequence {
    inner: Arc<Sequence>,
}

/// Frame `f` of `seq` as (time, depth): float32 metres, NaN = no reading.
fn frame_of<'py>(
    py: Python<'py>,
    seq: &Sequence,
    f: usize,
) -> PyResult<(f64, Bound<'py, PyArrayDyn<f32>>)> {
    let mut d = py.detach(|| seq.load_frame(f)).map_err(|e| to_py(&e))?;
    nan_for_no_surface(&mut d);
    let c = seq.camera();
    Ok((
        seq.times()[f],
        array(py, d, &[c.height as usize, c.width as usize])?,
    ))
}

#[pymethods]
impl PySequence {
    /// The camera of every frame.
    #[getter]
    fn camera(&self) -> PyCamera {
        PyCamera {
            inner: *self.inner.camera(),
        }
    }
    /// The boxes (named as in the sequence).
    #[getter]
    fn boxes(&self) -> Vec<PyBoxShape> {
        self.inner
            .objects()
            .iter()
            .map(|o| match o.shape {
                Shape::Box { size } => PyBoxShape {
                    size,
                    name: Some(o.name.clone()),
                },
            })
            .collect()
    }
    /// The boxes' poses at the first frame, (N, 7); None without boxes or
    /// when the sequence does not give them.
    #[getter]
    fn initial_poses<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<f64>>>> {
        let p = self.inner.initial_poses();
        if p.is_empty() {
            return Ok(None);
        }
        poses_array(py, p, &[p.len()]).map(Some)
    }
    /// The boxes' true poses, (frames, N, 7); None without ground truth.
    #[getter]
    fn ground_truth<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArrayDyn<f64>>>> {
        match self.inner.ground_truth() {
            Some(gt) if !self.inner.objects().is_empty() => {
                let flat: Vec<Isometry3<f64>> = gt.iter().flatten().copied().collect();
                poses_array(py, &flat, &[gt.len(), self.inner.objects().len()]).map(Some)
            }
            _ => Ok(None),
        }
    }
    /// The robots, with the sequence's root poses and initial joints.
    #[getter]
    fn robots(&self) -> Vec<PyRobot> {
        self.inner
            .robots()
            .iter()
            .map(|r| PyRobot { inner: r.clone() })
            .collect()
    }
    /// The frames' time stamps, seconds, (frames,).
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let t = self.inner.times().to_vec();
        let n = t.len();
        array(py, t, &[n])
    }
    /// Metres per PNG unit of the depth frames.
    #[getter]
    fn depth_scale(&self) -> f64 {
        self.inner.depth_scale()
    }
    /// A lazy iterator over the frames: `(time, depth)` with depth an
    /// (H, W) float32 array in metres, NaN = no reading (each PNG read when
    /// its frame is reached).
    fn frames(&self) -> PyFrames {
        PyFrames {
            seq: self.inner.clone(),
            next: Mutex::new(0),
        }
    }
    /// Frame `i` as `(time, depth)` (see `frames`).
    fn frame<'py>(
        &self,
        py: Python<'py>,
        i: usize,
    ) -> PyResult<(f64, Bound<'py, PyArrayDyn<f32>>)> {
        if i >= self.inner.frame_count() {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "frame {i} is out of range: the sequence has {} frames",
                self.inner.frame_count()
            )));
        }
        frame_of(py, &self.inner, i)
    }
    fn __len__(&self) -> usize {
        self.inner.frame_count()
    }
    fn __repr__(&self) -> String {
        format!(
            "Sequence({:?}, frames={}, boxes={}, robots={})",
            self.inner.origin(),
            self.inner.frame_count(),
            self.inner.objects().len(),
            self.inner.robots().len()
        )
    }
}

/// The lazy frame iterator of a sequence.
#[pyclass(module = "cpf_tracker", name = "Frames")]
pub struct PyFrames {
    seq: Arc<Sequence>,
    next: Mutex<usize>,
}

#[pymethods]
impl PyFrames {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }
    fn __next__<'py>(&self, py: Python<'py>) -> PyResult<(f64, Bound<'py, PyArrayDyn<f32>>)> {
        let f = {
            let mut n = self.next.lock().unwrap_or_else(|p| p.into_inner());
            let f = *n;
            if f >= self.seq.frame_count() {
                return Err(PyStopIteration::new_err(()));
            }
            *n += 1;
            f
        };
        frame_of(py, &self.seq, f)
    }
    fn __len__(&self) -> usize {
        let n = *self.next.lock().unwrap_or_else(|p| p.into_inner());
        self.seq.frame_count().saturating_sub(n)
    }
}

/// Reads the sequence in the directory `path` (its `sequence.ron`; frames
/// are read lazily by `Sequence.frames()`).
#[pyfunction]
fn read_sequence(py: Python<'_>, path: PathBuf) -> PyResult<PySequence> {
    let seq = py.detach(|| Sequence::load(&path)).map_err(|e| to_py(&e))?;
    Ok(PySequence {
        inner: Arc::new(seq),
    })
}

/// Tracks the sequence in the directory `path` as `cpf-tracker track`
/// does with the same settings (keywords as for `Tracker`, plus
/// `metrics_from`), and returns its tracks as a dict of arrays: `"times"`
/// (F,), `"poses"` (F, N, 7), `"confidence"` (F, N; NaN where undefined),
/// `"lost"` (F, N, bool), for robots `"joints"` (F, dof) and `"links"`
/// (F, L, 7); and `"particles"`, `"ms_per_frame"`, and with ground truth
/// `"trans_rmse_mm"`, `"rot_rmse_deg"` (boxes) or `"joint_rmse_deg"`
/// (robots), as the CLI's summary.csv.
#[pyfunction]
#[pyo3(signature = (path, **settings))]
fn track<'py>(
    py: Python<'py>,
    path: PathBuf,
    settings: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let s = Settings::from_kwargs(settings)?;
    let config = s.config()?;
    let seq = py.detach(|| Sequence::load(&path)).map_err(|e| to_py(&e))?;
    if s.metrics_from >= seq.frame_count() {
        return Err(value_error(format!(
            "metrics_from: {} is not below the sequence's {} frames",
            s.metrics_from,
            seq.frame_count()
        )));
    }
    if seq.robots().is_empty() {
        tracker::track::blocks_and_particles(&config, seq.objects().len()).map_err(track_error)?;
    }
    let scene = TrackScene::from_sequence(&seq);
    let mut rows: Vec<Estimate> = Vec::with_capacity(seq.frame_count());
    let run = py
        .detach(|| {
            tracker::stream::track(
                &seq,
                &scene,
                &GroundTruth::from_sequence(&seq),
                &config,
                &mut |est, _| {
                    rows.push(est.clone());
                    Ok(())
                },
                &mut |_, _| {},
            )
        })
        .map_err(track_error)?;
    let (f, n) = (rows.len(), scene.box_shapes.len());
    let out = PyDict::new(py);
    let times: Vec<f64> = rows.iter().map(|e| e.time).collect();
    out.set_item("times", array(py, times, &[f])?)?;
    let poses: Vec<Isometry3<f64>> = rows.iter().flat_map(|e| e.boxes.clone()).collect();
    let placed: Vec<bool> = rows
        .iter()
        .flat_map(|e| (0..e.boxes.len()).map(|j| e.placed.get(j).copied().unwrap_or(true)))
        .collect();
    out.set_item("poses", placed_poses_array(py, &poses, &placed, &[f, n])?)?;
    let conf: Vec<f64> = rows
        .iter()
        .flat_map(|e| e.status.iter().map(|s| s.confidence.unwrap_or(f64::NAN)))
        .collect();
    let lost: Vec<bool> = rows
        .iter()
        .flat_map(|e| e.status.iter().map(|s| s.lost))
        .collect();
    let ns = conf.len().checked_div(f).unwrap_or(0);
    out.set_item("confidence", array(py, conf, &[f, ns])?)?;
    out.set_item("lost", array(py, lost, &[f, ns])?)?;
    if scene.has_robots() {
        let dof = scene.initial_q.len();
        let joints: Vec<f64> = rows.iter().flat_map(|e| e.joints.clone()).collect();
        out.set_item("joints", array(py, joints, &[f, dof])?)?;
        let nl = rows.first().map_or(0, |e| e.links.len());
        let links: Vec<Isometry3<f64>> = rows.iter().flat_map(|e| e.links.clone()).collect();
        out.set_item("links", poses_array(py, &links, &[f, nl])?)?;
    }
    out.set_item("particles", run.particles)?;
    out.set_item("ms_per_frame", run.ms_per_frame())?;
    if let Some(m) = &run.box_metrics {
        out.set_item("trans_rmse_mm", m.all.trans_rmse_m * 1e3)?;
        out.set_item("rot_rmse_deg", m.all.rot_rmse_rad.to_degrees())?;
    }
    if let Some(m) = &run.joint_metrics {
        out.set_item("joint_rmse_deg", m.joint_rmse_rad.to_degrees())?;
    }
    Ok(out)
}

/// `--init-error T,R` of `cpf-tracker simulate`, checked as the CLI does.
fn init_error_of(t: f64, r: f64) -> PyResult<(f64, f64)> {
    if !(t.is_finite() && t >= 0.0 && r.is_finite() && (0.0..=180.0).contains(&r)) {
        return Err(value_error(format!(
            "init_error: needs a distance ≥ 0 and an angle in [0, 180], got ({t}, {r})"
        )));
    }
    Ok((t, r))
}

/// A simulated sequence of moving boxes with ground truth, written to the
/// directory `out` (created; an existing sequence there is replaced) as
/// `cpf-tracker simulate` writes it for the same flags (keywords as the
/// flags; `max_angular_speed` in degrees per second, `init_error` as
/// (metres, degrees)), and returned as read back.
#[pyfunction]
#[pyo3(signature = (
    out, boxes=None, frames=90, seed=0, table=false, fps=30.0, width=640, height=480,
    kinect=true, kinect_config=None, depth_scale=0.001, max_speed=None,
    max_angular_speed=None, min_visible=None, scenario="default", init_error=(0.0, 0.0)
))]
#[allow(clippy::too_many_arguments)]
fn simulate(
    py: Python<'_>,
    out: PathBuf,
    boxes: Option<usize>,
    frames: usize,
    seed: u64,
    table: bool,
    fps: f64,
    width: u32,
    height: u32,
    kinect: bool,
    kinect_config: Option<PathBuf>,
    depth_scale: f64,
    max_speed: Option<f64>,
    max_angular_speed: Option<f64>,
    min_visible: Option<f64>,
    scenario: &str,
    init_error: (f64, f64),
) -> PyResult<PySequence> {
    let scenario = scene_sim::Scenario::from_name(scenario.trim()).ok_or_else(|| {
        value_error(format!(
            "scenario: unknown scenario {scenario:?} (expected default, crowded, fast or hidden)"
        ))
    })?;
    let init_error = init_error_of(init_error.0, init_error.1)?;
    let kinect = match (kinect, &kinect_config) {
        (false, Some(_)) => {
            return Err(value_error(
                "kinect_config: cannot be used with kinect=False",
            ));
        }
        (false, None) => None,
        (true, Some(p)) => Some(kinect_sim::KinectConfig::load(p).map_err(|e| to_py(&e))?),
        (true, None) => Some(kinect_sim::KinectConfig::default()),
    };
    let k = Camera::KINECT_V1;
    let camera = Camera {
        width,
        height,
        fx: k.fx * width as f64 / k.width as f64,
        fy: k.fy * height as f64 / k.height as f64,
        cx: width as f64 / 2.0,
        cy: height as f64 / 2.0,
    };
    let d = scene_sim::SimConfig::default();
    let cfg = scene_sim::SimConfig {
        boxes: boxes.unwrap_or(d.boxes),
        frames,
        seed,
        fps,
        camera,
        table,
        kinect,
        depth_scale,
        max_speed: max_speed.unwrap_or(d.max_speed),
        max_angular_speed: max_angular_speed.unwrap_or(90.0).to_radians(),
        min_visible: min_visible.unwrap_or(d.min_visible),
        scenario,
        init_error: (init_error.0, init_error.1.to_radians()),
        ..d
    };
    let seq = py.detach(|| scene_sim::simulate_sequence(&cfg, &out, &|_, _| {}));
    let seq = seq.map_err(|e| match e {
        scene_sim::SimError::Invalid { field, reason } => {
            let key = match field.as_str() {
                "camera.width" => "width".to_string(),
                "camera.height" => "height".to_string(),
                "kinect" => "kinect_config".to_string(),
                f => f.to_string(),
            };
            value_error(format!("{key}: {reason}"))
        }
        other => to_py(&other),
    })?;
    Ok(PySequence {
        inner: Arc::new(seq),
    })
}

/// The names the module exports (for `from cpf_tracker import *`).
const EXPORTS: &[&str] = &[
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
];

/// The native module, `cpf_tracker._native` (re-exported by the package).
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyCamera>()?;
    m.add_class::<PyBoxShape>()?;
    m.add_class::<PyRobot>()?;
    m.add_class::<PyTracker>()?;
    m.add_class::<PyEstimate>()?;
    m.add_class::<PySequence>()?;
    m.add_class::<PyFrames>()?;
    m.add_function(wrap_pyfunction!(render_depth, m)?)?;
    m.add_function(wrap_pyfunction!(kinect, m)?)?;
    m.add_function(wrap_pyfunction!(read_png, m)?)?;
    m.add_function(wrap_pyfunction!(read_sequence, m)?)?;
    m.add_function(wrap_pyfunction!(track, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add("SETTINGS", PyList::new(m.py(), settings::NAMES)?)?;
    m.add("__all__", PyList::new(m.py(), EXPORTS)?)?;
    Ok(())
}
