//! A scene of a BOP dataset split (<https://bop.felk.cvut.cz>) as a
//! sequence: `sequence.ron` refers to the dataset's depth PNGs in place (by
//! absolute path: no copy), with the ground truth as `ground_truth` and its
//! first row as `initial_poses`.
//!
//! Read from `SPLIT/NNNNNN/`: `scene_camera.json` (`cam_K`, and
//! `depth_scale`: millimetres per PNG unit; both must be the same for every
//! image of the scene), `scene_gt.json` (per image, each instance's
//! `obj_id`, `cam_R_m2c`, `cam_t_m2c` in millimetres; the same instances in
//! the same order in every image) and `depth/IMAGE.png`; from
//! `models_info.json` each model's bounding box (`min_x` … `size_z`, mm).
//!
//! - **Boxes.** An object is tracked as its bounding box. BOP's
//!   `models_info` cannot say whether a model is a box, but it can rule
//!   many out: a box's `diameter` (its farthest two points) is its
//!   bounding box's diagonal, while a cylinder's, a bowl's or a sphere's is
//!   shorter. An object whose diameter is below 99 % of its box diagonal is
//!   refused, naming it, unless `as_boxes` is set; one that passes is
//!   tracked as its bounding box (the test is necessary, not sufficient).
//! - **Origin.** The box is centred on the bounding box's centre. Where
//!   that is not the model origin (more than 0.1 mm off), the box's pose is
//!   the model pose moved by the centre (camera-from-box = camera-from-model
//!   · translation(centre)), and a note says so.
//! - **Times.** BOP has no time stamps: image id / 30 s (a 30 Hz camera).
//! - Instances are named `obj_NNNNNN`, and `obj_NNNNNN_K` for the K-th
//!   (K ≥ 2) instance of the same model.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use depth_render::{Camera, QuaternionPoseDef, Shape};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use sequence::{FrameDef, ObjectDef, SEQUENCE_FILE, Sequence, SequenceDef};
use serde::Deserialize;

use crate::BagError;

/// Frames per second assumed for BOP image ids.
pub const FPS: f64 = 30.0;

/// What to import.
#[derive(Debug, Clone, Default)]
pub struct ImportOptions {
    /// The scene number.
    pub scene: u32,
    /// Only these object ids (empty: all).
    pub objects: Vec<u32>,
    /// The `models_info.json` (default: beside the split, see [`import`]).
    pub models_info: Option<PathBuf>,
    /// Track objects that are not boxes as their bounding boxes.
    pub as_boxes: bool,
}

#[derive(Deserialize)]
struct CameraEntry {
    #[serde(rename = "cam_K")]
    cam_k: [f64; 9],
    depth_scale: f64,
}

#[derive(Deserialize)]
struct GtEntry {
    obj_id: u32,
    #[serde(rename = "cam_R_m2c")]
    cam_r_m2c: [f64; 9],
    cam_t_m2c: [f64; 3],
}

#[derive(Deserialize)]
struct ModelInfo {
    #[serde(default)]
    diameter: Option<f64>,
    min_x: f64,
    min_y: f64,
    min_z: f64,
    size_x: f64,
    size_y: f64,
    size_z: f64,
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, BagError> {
    let text = std::fs::read_to_string(path).map_err(|e| BagError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| BagError::Json {
        path: path.to_path_buf(),
        source: Box::new(e),
    })
}

/// Image ids of a per-image JSON map, numerically sorted.
fn by_id<T>(map: HashMap<String, T>, path: &Path) -> Result<BTreeMap<u32, T>, BagError> {
    map.into_iter()
        .map(|(k, v)| {
            k.parse::<u32>()
                .map(|id| (id, v))
                .map_err(|_| BagError::invalid(path, format!("\"{k}\""), "is not an image id"))
        })
        .collect()
}

fn default_models_info(split: &Path) -> Option<PathBuf> {
    let parent = split.parent().unwrap_or(Path::new("."));
    [
        parent.join("models").join("models_info.json"),
        parent.join("models_eval").join("models_info.json"),
        split.join("models").join("models_info.json"),
    ]
    .into_iter()
    .find(|p| p.is_file())
}

/// Camera-from-model from BOP's row-major `R` and `t` (mm), checked.
fn gt_pose(e: &GtEntry, path: &Path, what: &str) -> Result<Isometry3<f64>, BagError> {
    let r = Matrix3::from_row_slice(&e.cam_r_m2c);
    if r.iter().chain(&e.cam_t_m2c).any(|v| !v.is_finite()) {
        return Err(BagError::invalid(
            path,
            what,
            "cam_R_m2c / cam_t_m2c hold a non-finite value",
        ));
    }
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > 1e-3 || r.determinant() < 0.0 {
        return Err(BagError::invalid(
            path,
            format!("{what}.cam_R_m2c"),
            format!(
                "is not a rotation (|RᵀR − I| = {err:.2e}, det = {:.4})",
                r.determinant()
            ),
        ));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
    let t = Vector3::from(e.cam_t_m2c) * 1e-3;
    Ok(Isometry3::from_parts(Translation3::from(t), rot))
}

/// Imports scene `opts.scene` of the BOP split `split` into `out` (see the
/// module docs). Returns the sequence loaded back and notes to print.
/// `models_info.json` is looked for, unless given, in `split/../models`,
/// `split/../models_eval` and `split/models`.
pub fn import(
    split: &Path,
    out: &Path,
    opts: &ImportOptions,
) -> Result<(Sequence, Vec<String>), BagError> {
    let scene_dir = split.join(format!("{:06}", opts.scene));
    let cam_path = scene_dir.join("scene_camera.json");
    let gt_path = scene_dir.join("scene_gt.json");
    let cams = by_id(
        read_json::<HashMap<String, CameraEntry>>(&cam_path)?,
        &cam_path,
    )?;
    let gts = by_id(
        read_json::<HashMap<String, Vec<GtEntry>>>(&gt_path)?,
        &gt_path,
    )?;
    let info_path = match &opts.models_info {
        Some(p) => p.clone(),
        None => default_models_info(split).ok_or_else(|| {
            BagError::invalid(
                split,
                "models_info.json",
                "not found in ../models, ../models_eval or models (give --models-info)",
            )
        })?,
    };
    let infos = read_json::<HashMap<String, ModelInfo>>(&info_path)?;
    let Some((&first_id, first_cam)) = cams.iter().next() else {
        return Err(BagError::invalid(&cam_path, "images", "lists no image"));
    };
    for (id, c) in &cams {
        if c.cam_k != first_cam.cam_k {
            return Err(BagError::invalid(
                &cam_path,
                format!("\"{id}\".cam_K"),
                format!(
                    "differs from image {first_id}'s: intrinsics change within the scene, and a sequence has one camera"
                ),
            ));
        }
        if c.depth_scale != first_cam.depth_scale {
            return Err(BagError::invalid(
                &cam_path,
                format!("\"{id}\".depth_scale"),
                format!(
                    "{} differs from image {first_id}'s {}",
                    c.depth_scale, first_cam.depth_scale
                ),
            ));
        }
    }
    let depth_file = |id: u32| scene_dir.join("depth").join(format!("{id:06}.png"));
    let first_png = depth_file(first_id);
    let (width, height, _) = depth_render::png::read_u16_png(&first_png)
        .map_err(|e| BagError::invalid(&first_png, "depth", e.to_string()))?;
    let k = first_cam.cam_k;
    let camera = Camera {
        width,
        height,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
    };
    camera.validate().map_err(|e| {
        BagError::invalid(&cam_path, format!("\"{first_id}\".cam_K"), e.to_string())
    })?;
    // The instances of the first image, filtered; every image must list the same.
    let Some(first_gt) = gts.get(&first_id) else {
        return Err(BagError::invalid(
            &gt_path,
            format!("\"{first_id}\""),
            "missing: the image has no ground truth",
        ));
    };
    let instances: Vec<usize> = first_gt
        .iter()
        .enumerate()
        .filter(|(_, e)| opts.objects.is_empty() || opts.objects.contains(&e.obj_id))
        .map(|(i, _)| i)
        .collect();
    if let Some(missing) = opts
        .objects
        .iter()
        .find(|id| !first_gt.iter().any(|e| e.obj_id == **id))
    {
        return Err(BagError::invalid(
            &gt_path,
            format!("\"{first_id}\""),
            format!("object {missing} (--objects) is not in the scene"),
        ));
    }
    if instances.is_empty() {
        return Err(BagError::invalid(
            &gt_path,
            format!("\"{first_id}\""),
            "has no object",
        ));
    }
    let mut notes = Vec::new();
    let mut objects = Vec::new();
    let mut offsets = Vec::new();
    let mut refused = Vec::new();
    let mut seen: HashMap<u32, usize> = HashMap::new();
    for &i in &instances {
        let id = first_gt[i].obj_id;
        let m = infos.get(&id.to_string()).ok_or_else(|| {
            BagError::invalid(
                &info_path,
                format!("\"{id}\""),
                "missing: no bounding box for this object",
            )
        })?;
        let size = [m.size_x, m.size_y, m.size_z];
        if size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(BagError::invalid(
                &info_path,
                format!("\"{id}\".size_x/y/z"),
                format!("must be > 0, got {size:?}"),
            ));
        }
        let diagonal = (size[0].powi(2) + size[1].powi(2) + size[2].powi(2)).sqrt();
        match m.diameter {
            Some(d) if d >= 0.99 * diagonal => {}
            Some(d) if !opts.as_boxes => refused.push(format!(
                "obj {id} (diameter {d:.1} mm < box diagonal {diagonal:.1} mm)"
            )),
            None if !opts.as_boxes => refused.push(format!("obj {id} (no diameter)")),
            _ => {}
        }
        let centre = Vector3::new(
            m.min_x + size[0] / 2.0,
            m.min_y + size[1] / 2.0,
            m.min_z + size[2] / 2.0,
        );
        if centre.norm() > 0.1 && !seen.contains_key(&id) {
            notes.push(format!(
                "{}: obj {id}: the bounding box's centre is ({:.1}, {:.1}, {:.1}) mm from the model origin; the box is placed there",
                info_path.display(),
                centre.x,
                centre.y,
                centre.z
            ));
        }
        let n = seen.entry(id).or_insert(0);
        *n += 1;
        let name = if *n == 1 {
            format!("obj_{id:06}")
        } else {
            format!("obj_{id:06}_{n}")
        };
        objects.push(ObjectDef {
            name,
            shape: Shape::Box {
                size: size.map(|s| s * 1e-3),
            },
        });
        offsets.push(Translation3::from(centre * 1e-3));
    }
    if !refused.is_empty() {
        return Err(BagError::invalid(
            &info_path,
            "objects",
            format!(
                "not boxes by their models_info: {}; track them as their bounding boxes with --as-boxes, or leave them out with --objects",
                refused.join(", ")
            ),
        ));
    }
    let mut frames = Vec::new();
    let mut truth = Vec::new();
    for &id in cams.keys() {
        let row = gts.get(&id).ok_or_else(|| {
            BagError::invalid(
                &gt_path,
                format!("\"{id}\""),
                "missing: the image has no ground truth",
            )
        })?;
        if row.len() != first_gt.len()
            || row.iter().zip(first_gt).any(|(a, b)| a.obj_id != b.obj_id)
        {
            return Err(BagError::invalid(
                &gt_path,
                format!("\"{id}\""),
                format!(
                    "lists other objects than image {first_id}: a sequence tracks the same objects throughout"
                ),
            ));
        }
        let poses = instances
            .iter()
            .zip(&offsets)
            .map(|(&i, off)| {
                gt_pose(&row[i], &gt_path, &format!("\"{id}\"[{i}]"))
                    .map(|p| QuaternionPoseDef::from_isometry(&(p * off)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        truth.push(poses);
        let png = depth_file(id);
        let abs = std::path::absolute(&png).map_err(|e| BagError::io(&png, e))?;
        frames.push(FrameDef {
            time: id as f64 / FPS,
            depth: abs.display().to_string(),
        });
    }
    let def = SequenceDef {
        camera,
        depth_scale: first_cam.depth_scale * 1e-3,
        objects,
        frames,
        initial_poses: truth[0].clone(),
        ground_truth: Some(truth),
        robots: Vec::new(),
        ground_truth_joints: None,
    };
    std::fs::create_dir_all(out).map_err(|e| BagError::io(out, e))?;
    let path = out.join(SEQUENCE_FILE);
    Sequence::from_def(&def, out, &path.display().to_string())?;
    let text = ron::ser::to_string_pretty(&def, ron::ser::PrettyConfig::new().depth_limit(2))
        .map_err(|e| BagError::invalid(&path, "sequence", e.to_string()))?;
    depth_render::atomic::write_atomic(&path, text.as_bytes())
        .map_err(|e| BagError::io(&path, e))?;
    Ok((Sequence::load(out)?, notes))
}
