//! numpy arrays to and from the workspace's types: poses as `(…, 7)` rows
//! `tx, ty, tz, qx, qy, qz, qw` (or `(…, 4, 4)` matrices), depth images as
//! `(H, W)` arrays in metres (NaN = no reading) or uint16 millimetres.

use depth_render::NO_SURFACE;
use depth_render::scene::QuaternionPoseDef;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// How far a 4×4 pose matrix's rotation block may be from orthonormal
/// (largest entry of RᵀR − I) before it is rejected.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// A ValueError with `msg`.
pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// `obj` as a float64 numpy array (lists and other dtypes converted by
/// `numpy.asarray`); `field` names it in errors.
pub fn float_array<'py>(obj: &Bound<'py, PyAny>, field: &str) -> PyResult<ArrayD<f64>> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let converted = np
        .call_method1("asarray", (obj, np.getattr("float64")?))
        .map_err(|e| value_error(format!("{field}: not an array of numbers ({e})")))?;
    let arr: PyReadonlyArrayDyn<'py, f64> = converted.extract()?;
    Ok(arr.as_array().to_owned())
}

/// The index of pose `k` of an array whose leading dimensions are `lead`,
/// as `[i, j]` for errors.
fn index_of(k: usize, lead: &[usize]) -> String {
    let mut idx = vec![0; lead.len()];
    let mut rest = k;
    for (d, n) in lead.iter().enumerate().rev() {
        idx[d] = rest % n.max(&1);
        rest /= n.max(&1);
    }
    let parts: Vec<String> = idx.iter().map(|i| i.to_string()).collect();
    format!("[{}]", parts.join(", "))
}

/// One pose matrix (row-major 4×4) as an isometry; `field` names it.
fn matrix_pose(m: &[f64], field: &str) -> PyResult<Isometry3<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(value_error(format!("{field}: must be finite, got {m:?}")));
    }
    if m[12..16] != [0.0, 0.0, 0.0, 1.0] {
        return Err(value_error(format!(
            "{field}: the last row of a pose matrix must be (0, 0, 0, 1), got {:?}",
            &m[12..16]
        )));
    }
    let r = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
    let off = (r.transpose() * r - Matrix3::identity()).abs().max();
    if off > ROTATION_TOLERANCE || r.determinant() <= 0.0 {
        return Err(value_error(format!(
            "{field}: the upper-left 3×3 block must be a rotation (orthonormal within {ROTATION_TOLERANCE}, determinant +1)"
        )));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(
        Translation3::new(m[3], m[7], m[11]),
        rot,
    ))
}

/// Poses from an array of shape `lead + (7,)` or `lead + (4, 4)`, where
/// `lead` has `ndim` dimensions; returns the leading shape and the poses in
/// row-major order. Rows are validated as in scene files (finite, a unit
/// quaternion within 1e-3, normalised); `field` names the array in errors.
pub fn poses_from(
    obj: &Bound<'_, PyAny>,
    field: &str,
    ndim: usize,
) -> PyResult<(Vec<usize>, Vec<Isometry3<f64>>)> {
    let arr = float_array(obj, field)?;
    let shape = arr.shape().to_vec();
    let rows = shape.len() == ndim + 1 && shape[ndim] == 7;
    let mats = shape.len() == ndim + 2 && shape[ndim] == 4 && shape[ndim + 1] == 4;
    if !rows && !mats {
        let lead = vec!["N"; ndim].join(", ");
        return Err(value_error(format!(
            "{field}: expected shape ({lead}, 7) (tx, ty, tz, qx, qy, qz, qw) or ({lead}, 4, 4), got {shape:?}"
        )));
    }
    let lead = shape[..ndim].to_vec();
    let flat: Vec<f64> = arr.iter().copied().collect();
    let width = if rows { 7 } else { 16 };
    let poses = flat
        .chunks_exact(width)
        .enumerate()
        .map(|(k, c)| {
            let name = format!("{field}{}", index_of(k, &lead));
            if rows {
                QuaternionPoseDef {
                    translation: [c[0], c[1], c[2]],
                    rotation: [c[3], c[4], c[5], c[6]],
                }
                .to_isometry(&name)
                .map_err(|e| value_error(e.to_string()))
            } else {
                matrix_pose(c, &name)
            }
        })
        .collect::<PyResult<Vec<_>>>()?;
    Ok((lead, poses))
}

/// The seven numbers of a pose row.
pub fn pose_row(p: &Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

/// Poses as a float64 array of shape `lead + (7,)`.
pub fn poses_array<'py>(
    py: Python<'py>,
    poses: &[Isometry3<f64>],
    lead: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let flat: Vec<f64> = poses.iter().flat_map(pose_row).collect();
    let mut shape = lead.to_vec();
    shape.push(7);
    array(py, flat, &shape)
}

/// As [`poses_array`], with NaN rows for the poses whose `placed` flag is
/// false (a box not found yet; missing flags count as placed).
pub fn placed_poses_array<'py>(
    py: Python<'py>,
    poses: &[Isometry3<f64>],
    placed: &[bool],
    lead: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let flat: Vec<f64> = poses
        .iter()
        .enumerate()
        .flat_map(|(i, p)| match placed.get(i).copied().unwrap_or(true) {
            true => pose_row(p),
            false => [f64::NAN; 7],
        })
        .collect();
    let mut shape = lead.to_vec();
    shape.push(7);
    array(py, flat, &shape)
}

/// A numpy array of `shape` holding `data` (row-major).
pub fn array<'py, T: numpy::Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| value_error(format!("internal shape error: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// Depth in the workspace's convention ([`NO_SURFACE`] = no reading) as
/// the Python one (NaN = no reading).
pub fn nan_for_no_surface(depth: &mut [f32]) {
    for d in depth.iter_mut() {
        if *d == NO_SURFACE {
            *d = f32::NAN;
        }
    }
}

/// An `(H, W)` depth image from Python: float32/float64 metres (NaN, 0 or
/// +inf = no reading) or uint16 units of `depth_scale` metres (0 = no
/// reading), checked to be `width × height`; returned row-major in the
/// workspace's convention (metres, [`NO_SURFACE`] = no reading).
pub fn depth_from(
    obj: &Bound<'_, PyAny>,
    field: &str,
    width: u32,
    height: u32,
    depth_scale: f64,
) -> PyResult<Vec<f32>> {
    let mut out = Vec::new();
    depth_into(obj, field, width, height, depth_scale, &mut out)?;
    Ok(out)
}

/// [`depth_from`] into `out` (cleared first; its capacity is reused, so a
/// loop over frames does not allocate).
pub fn depth_into(
    obj: &Bound<'_, PyAny>,
    field: &str,
    width: u32,
    height: u32,
    depth_scale: f64,
    out: &mut Vec<f32>,
) -> PyResult<()> {
    out.clear();
    let arr = obj.cast::<PyUntypedArray>().map_err(|_| {
        value_error(format!(
            "{field}: expected a numpy array (float32/float64 metres or uint16), got {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        ))
    })?;
    let shape = arr.shape().to_vec();
    let (w, h) = (width as usize, height as usize);
    if shape != [h, w] {
        return Err(value_error(format!(
            "{field}: expected shape ({h}, {w}) (the camera's height, width), got {shape:?}"
        )));
    }
    let negative = |k: usize, v: f64| {
        value_error(format!(
            "{field}[{}, {}]: depth must be ≥ 0 metres (NaN or 0 = no reading), got {v}",
            k / w,
            k % w
        ))
    };
    // One pass that converts and notes a negative value (the error then
    // looks for it); `v > 0` is false for NaN and 0, +inf stays NO_SURFACE.
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f32>>() {
        let view = a.as_array();
        let owned;
        let src = match view.as_slice() {
            Some(s) => s,
            None => {
                owned = view.iter().copied().collect::<Vec<f32>>();
                &owned
            }
        };
        let mut bad = false;
        out.extend(src.iter().map(|&v| {
            bad |= v < 0.0;
            if v > 0.0 { v } else { NO_SURFACE }
        }));
        if bad && let Some(k) = src.iter().position(|&v| v < 0.0) {
            return Err(negative(k, src[k] as f64));
        }
        return Ok(());
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        let view = a.as_array();
        let owned;
        let src = match view.as_slice() {
            Some(s) => s,
            None => {
                owned = view.iter().copied().collect::<Vec<f64>>();
                &owned
            }
        };
        let mut bad = false;
        out.extend(src.iter().map(|&v| {
            bad |= v < 0.0;
            if v > 0.0 { v as f32 } else { NO_SURFACE }
        }));
        if bad && let Some(k) = src.iter().position(|&v| v < 0.0) {
            return Err(negative(k, src[k]));
        }
        return Ok(());
    }
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, u16>>() {
        if !(depth_scale.is_finite() && depth_scale > 0.0) {
            return Err(value_error(format!(
                "depth_scale: must be finite and > 0, got {depth_scale}"
            )));
        }
        // As `depth_render::png::u16_to_depth` (and so `Sequence::load_frame`).
        let convert = |v: u16| {
            // Computed for every value so that the loop is branch-free.
            let m = (v as f64 * depth_scale) as f32;
            if v == 0 { NO_SURFACE } else { m }
        };
        let view = a.as_array();
        match view.as_slice() {
            Some(src) => out.extend(src.iter().map(|&v| convert(v))),
            None => out.extend(view.iter().map(|&v| convert(v))),
        }
        return Ok(());
    }
    Err(value_error(format!(
        "{field}: dtype {} is not a depth image (expected float32 or float64 metres, or uint16)",
        arr.dtype()
    )))
}
