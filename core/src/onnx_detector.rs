//! Learned 2D detectors through ONNX Runtime (DESIGN "Interfaces", thesis 5.3.2):
//! standard YOLOv5 and YOLOv8 exports behind the [`Detector2d`] interface.
//!
//! # Behavior
//!
//! - **Runtime library.** ONNX Runtime is loaded at run time (the `ort` crate's
//!   `load-dynamic` mode), from, in this order: an explicit path
//!   ([`OnnxDetectorConfig::library`]), the `ORT_DYLIB_PATH` environment variable,
//!   or the folder `scripts/setup.sh` installs the PyPI `onnxruntime` wheel into,
//!   [`ORT_INSTALL_DIR`] at the workspace root (searched upwards from the current
//!   directory and from the executable). One library per process: the first one
//!   loaded stays.
//! - **Preprocessing.** [`letterbox`]: the image is scaled to fit the model's input
//!   (aspect kept, bilinear), centred on grey 114 padding, RGB, values in 0..1, CHW.
//!   A model with dynamic height and width runs on the smallest canvas, in
//!   multiples of 32, that holds the scaled image ([`OnnxDetectorConfig::canvas_multiple`]):
//!   a 640x480 frame at 320x256 rather than 320x320.
//! - **Decoding.** The output layout is told from its shape and the class count
//!   ([`OutputLayout::of_shape`]): YOLOv5 `[B, N, 5 + C]` (box, objectness, class
//!   probabilities; score = objectness x class probability) or YOLOv8 `[B, 4 + C, N]`
//!   (box, class scores). Boxes are centre/size in input pixels, mapped back through
//!   the letterbox ([`Letterbox::to_image`]) and clipped to the image.
//! - **NMS.** Class-wise greedy NMS in 2D ([`nms_per_class`]).
//! - **Batching.** [`Detector2d::detect_batch`] stacks images into one run when the
//!   model's batch dimension is dynamic (RCV's two pseudo-views per step), and runs
//!   them in chunks of the model's fixed batch size otherwise.
//! - **Classes.** From the model's metadata (`names`, as ultralytics writes it: a
//!   Python dict literal `{0: 'mug', ...}`, or JSON) and/or a side file next to the
//!   model, `<stem>.classes.txt` (one name per line) or `<stem>.classes.json` (a list,
//!   or an object from index to name). When both exist they must agree; the count
//!   must fit the output shape; an expected list
//!   ([`OnnxDetectorConfig::expected_classes`]) must match exactly. Any mismatch is
//!   an error naming both lists.
//!
//! # Performance
//!
//! Sessions are created once per model and reused; `ort`'s `Session::run` needs
//! `&mut`, so each session sits behind a `Mutex`. A model may hold several
//! sessions ([`OnnxDetectorConfig::sessions`]): a batch is then split between
//! them and the parts run side by side, one thread each, which uses the cores
//! far better than ONNX Runtime's intra-op threads on RCV's small views (the
//! two pseudo-views of one target run at once, a full scene's batch in halves).
//! Intra-op threads default to 1 ([`OnnxDetectorConfig::intra_threads`]); a
//! single larger image (the camera frame) does gain from a few
//! ([`CameraAndViewDetectors::load_each`] configures the two models apart).

use crate::detector2d::{Detection2d, Detector2d, DetectorError, DetectorImage};
use crate::BoundingBox2d;
use image::RgbImage;
use ort::environment::Environment;
use ort::session::Session;
use ort::value::{Tensor, TensorElementType, ValueType};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use thiserror::Error;

/// Where `scripts/setup.sh` installs the PyPI `onnxruntime` wheel (`pip install
/// --target`), relative to the workspace root.
pub const ORT_INSTALL_DIR: &str = ".onnxruntime";

/// The ONNX Runtime release the project is tested with (the PyPI wheel's version).
pub const ORT_VERSION: &str = "1.31.1";

/// The environment variable naming the ONNX Runtime library file.
pub const ORT_DYLIB_ENV: &str = "ORT_DYLIB_PATH";

/// Why an ONNX detector could not be set up or run.
#[derive(Debug, Error)]
pub enum OnnxError {
    /// No ONNX Runtime library file where it was looked for.
    #[error(
        "ONNX Runtime library not found (looked for {}); run scripts/setup.sh, which installs the \
         PyPI onnxruntime=={ORT_VERSION} wheel into {ORT_INSTALL_DIR}/ at the workspace root, or set \
         {ORT_DYLIB_ENV} to a libonnxruntime file", .searched.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    )]
    LibraryNotFound {
        /// Every path tried.
        searched: Vec<PathBuf>,
    },
    /// The library exists but could not be loaded.
    #[error("ONNX Runtime library {path}: {message}")]
    LibraryLoad {
        /// The library file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The model file does not exist.
    #[error("ONNX model {0} does not exist")]
    ModelNotFound(PathBuf),
    /// The model file is not a usable ONNX model.
    #[error("ONNX model {path}: {message}")]
    ModelInvalid {
        /// The model file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// The model's output fits neither YOLO layout.
    #[error(
        "ONNX model {model}: output shape {shape:?} fits neither YOLOv5 [batch, N, 5 + C] = [batch, N, {v5}] \
         nor YOLOv8 [batch, 4 + C, N] = [batch, {v8}, N] for its C = {classes} classes"
    , v5 = .classes + 5, v8 = .classes + 4)]
    OutputShape {
        /// The model (file name).
        model: String,
        /// The output's shape (-1 for a dynamic dimension).
        shape: Vec<i64>,
        /// The number of classes.
        classes: usize,
    },
    /// The class lists of the model, its side file and the caller disagree, or there is none.
    #[error("ONNX model {model}: {message}")]
    Classes {
        /// The model (file name).
        model: String,
        /// What disagrees.
        message: String,
    },
    /// Running the model failed.
    #[error("ONNX model {model}: inference failed: {message}")]
    Run {
        /// The model (file name).
        model: String,
        /// What went wrong.
        message: String,
    },
}

impl From<OnnxError> for DetectorError {
    fn from(e: OnnxError) -> DetectorError {
        DetectorError::Model(e.to_string())
    }
}

/// How an [`OnnxDetector`] runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OnnxDetectorConfig {
    /// The ONNX Runtime library file; `None` looks in `ORT_DYLIB_PATH`, then in [`ORT_INSTALL_DIR`].
    pub library: Option<PathBuf>,
    /// Detections scoring below this are dropped before NMS.
    pub score_threshold: f64,
    /// IoU above which a lower-scored box of the same class is suppressed.
    pub nms_iou: f64,
    /// Most detections kept per image, best first.
    pub max_detections: usize,
    /// The model's input `(width, height)`; `None` takes it from the model's input
    /// shape, or else from its `imgsz` metadata.
    pub input_size: Option<(u32, u32)>,
    /// The class list the caller expects, in model order; a different list is an error.
    pub expected_classes: Option<Vec<String>>,
    /// ONNX Runtime intra-op threads (0 lets ONNX Runtime choose).
    pub intra_threads: usize,
    /// Whether ONNX Runtime's intra-op threads spin while waiting for work.
    /// Off by default: spinning threads would take the cores from RCV's
    /// geometry and from the other model's sessions between runs.
    pub intra_op_spinning: bool,
    /// Sessions of the model (at least 1), each used by one thread at a time:
    /// [`Detector2d::detect_batch`] splits a batch of several images between
    /// them and runs the parts side by side.
    pub sessions: usize,
    /// For a model whose input height and width are dynamic: letterbox onto the
    /// smallest canvas that holds the scaled image, each side rounded up to this
    /// multiple (a YOLO network's stride, 32), instead of the full input size.
    /// A 640x480 frame for a 320 px model then runs at 320x256, not 320x320: the
    /// same scale and pixels with less padding, a fifth less work. `None`
    /// always uses the full input size.
    pub canvas_multiple: Option<u32>,
    /// Enlarge images smaller than the input to fill it (YOLO's default). The
    /// pseudo-view model of [`CameraAndViewDetectors`] runs with `false`: RCV
    /// renders views at the model's input scale and cuts them to their points
    /// (`PseudoViewConfig::crop_multiple`), and a cut view must keep that scale.
    pub scale_up: bool,
}

impl Default for OnnxDetectorConfig {
    fn default() -> Self {
        OnnxDetectorConfig {
            library: None,
            score_threshold: 0.25,
            nms_iou: 0.45,
            max_detections: 100,
            input_size: None,
            expected_classes: None,
            intra_threads: 1,
            intra_op_spinning: false,
            sessions: 1,
            canvas_multiple: Some(32),
            scale_up: true,
        }
    }
}

/// The two YOLO output layouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum OutputLayout {
    /// `[B, N, 5 + C]`: per candidate `cx, cy, w, h, objectness, p_0 .. p_{C-1}`.
    YoloV5,
    /// `[B, 4 + C, N]`: per candidate (a column) `cx, cy, w, h, s_0 .. s_{C-1}`.
    YoloV8,
}

impl OutputLayout {
    /// The layout an output of `shape` has for `classes` classes. A dynamic dimension
    /// (`-1`) fits no fixed size, so a model whose class axis is dynamic is judged on
    /// its actual output at run time. When both fit (possible only if the candidate
    /// count happens to equal `4 + C` or `5 + C`), the one whose candidate axis is the
    /// longer wins.
    pub fn of_shape(shape: &[i64], classes: usize) -> Option<OutputLayout> {
        if shape.len() != 3 || classes == 0 {
            return None;
        }
        let fits = |dim: i64, size: usize| dim == size as i64;
        let v5 = fits(shape[2], 5 + classes);
        let v8 = fits(shape[1], 4 + classes);
        match (v5, v8) {
            (true, false) => Some(OutputLayout::YoloV5),
            (false, true) => Some(OutputLayout::YoloV8),
            (true, true) => Some(if shape[1] >= shape[2] { OutputLayout::YoloV5 } else { OutputLayout::YoloV8 }),
            (false, false) => None,
        }
    }

    /// The number of classes an output of `shape` implies in this layout.
    pub fn classes_in(self, shape: &[i64]) -> Option<usize> {
        match self {
            OutputLayout::YoloV5 => shape.get(2).and_then(|&d| usize::try_from(d - 5).ok()),
            OutputLayout::YoloV8 => shape.get(1).and_then(|&d| usize::try_from(d - 4).ok()),
        }
    }
}

/// How an image was fitted into the model's input: `input = image * scale + pad`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Input pixels per image pixel.
    pub scale: f64,
    /// Left padding, input pixels.
    pub pad_x: f64,
    /// Top padding, input pixels.
    pub pad_y: f64,
    /// The image's width and height.
    pub image_size: (u32, u32),
}

impl Letterbox {
    /// The letterbox that fits an `image_size` image into an `input_size` input,
    /// as ultralytics computes it (padding split evenly, rounded); with
    /// `scale_up` false a smaller image keeps its size (ultralytics' `scaleup`).
    pub fn fit(image_size: (u32, u32), input_size: (u32, u32), scale_up: bool) -> Letterbox {
        let (w, h) = (f64::from(image_size.0.max(1)), f64::from(image_size.1.max(1)));
        let (iw, ih) = (f64::from(input_size.0), f64::from(input_size.1));
        let fitted = (iw / w).min(ih / h);
        let scale = if scale_up { fitted } else { fitted.min(1.0) };
        let (nw, nh) = ((w * scale).round(), (h * scale).round());
        Letterbox { scale, pad_x: ((iw - nw) / 2.0 - 0.1).round().max(0.0), pad_y: ((ih - nh) / 2.0 - 0.1).round().max(0.0), image_size }
    }

    /// The scaled image's size inside the input, pixels.
    pub fn scaled_size(&self) -> (u32, u32) {
        (
            (f64::from(self.image_size.0) * self.scale).round().max(1.0) as u32,
            (f64::from(self.image_size.1) * self.scale).round().max(1.0) as u32,
        )
    }

    /// A box in input pixels mapped back to image pixels, clipped to the image.
    pub fn to_image(&self, b: &BoundingBox2d) -> BoundingBox2d {
        let (w, h) = (f64::from(self.image_size.0), f64::from(self.image_size.1));
        let x = |v: f64| ((v - self.pad_x) / self.scale).clamp(0.0, w);
        let y = |v: f64| ((v - self.pad_y) / self.scale).clamp(0.0, h);
        BoundingBox2d { x_min: x(b.x_min), y_min: y(b.y_min), x_max: x(b.x_max), y_max: y(b.y_max) }
    }
}

/// Letterboxes `image` into an `input_size` (width, height) model input: CHW RGB
/// floats in 0..1, padding grey 114, appended to `out` (see [`Letterbox::fit`]
/// for `scale_up`).
pub fn letterbox(image: &RgbImage, input_size: (u32, u32), scale_up: bool, out: &mut Vec<f32>) -> Letterbox {
    let fit = Letterbox::fit(image.dimensions(), input_size, scale_up);
    let (nw, nh) = fit.scaled_size();
    let (nw, nh) = (nw.min(input_size.0), nh.min(input_size.1));
    let resized;
    let (scaled, sw, sh): (&[u8], usize, usize) = if (nw, nh) == image.dimensions() {
        (image.as_raw(), nw as usize, nh as usize)
    } else if nw == 0 || nh == 0 {
        (&[], 0, 0)
    } else {
        resized = resize_rgb(image, nw, nh);
        (&resized, nw as usize, nh as usize)
    };
    let (iw, ih) = (input_size.0 as usize, input_size.1 as usize);
    let plane = iw * ih;
    let start = out.len();
    out.resize(start + 3 * plane, 114.0 / 255.0);
    let (px, py) = (fit.pad_x as usize, fit.pad_y as usize);
    let (columns, rows) = (sw.min(iw.saturating_sub(px)), sh.min(ih.saturating_sub(py)));
    let channels = &mut out[start..];
    for y in 0..rows {
        let source = &scaled[3 * y * sw..3 * (y * sw + columns)];
        let row = (py + y) * iw + px;
        for (c, plane_values) in channels.chunks_exact_mut(plane).enumerate() {
            for (value, pixel) in plane_values[row..row + columns].iter_mut().zip(source.chunks_exact(3)) {
                *value = f32::from(pixel[c]) / 255.0;
            }
        }
    }
    fit
}

/// `image` resized to `width` x `height` with an antialiased bilinear (triangle)
/// filter, RGB bytes row by row. `fast_image_resize` (SIMD) rather than
/// `image::imageops::resize`, which took about a third of the camera model's
/// stage on a 640x480 frame.
fn resize_rgb(image: &RgbImage, width: u32, height: u32) -> Vec<u8> {
    use fast_image_resize::images::{Image, ImageRef};
    use fast_image_resize::{FilterType, PixelType, ResizeAlg, ResizeOptions, Resizer};
    let fallback = || image::imageops::resize(image, width, height, image::imageops::FilterType::Triangle).into_raw();
    let Ok(source) = ImageRef::new(image.width(), image.height(), image.as_raw(), PixelType::U8x3) else {
        return fallback();
    };
    let mut target = Image::new(width, height, PixelType::U8x3);
    let options = ResizeOptions::new().resize_alg(ResizeAlg::Convolution(FilterType::Bilinear));
    match Resizer::new().resize(&source, &mut target, &options) {
        Ok(()) => target.into_vec(),
        Err(_) => fallback(),
    }
}

/// Decodes one image's rows of a YOLO output into detections in input pixels,
/// keeping those scoring at least `score_threshold`. `data` is that image's slice
/// of the output (`candidates x (5 + C)` for v5, `(4 + C) x candidates` for v8).
/// Each candidate takes its best class, or with `only_class` that class's own score.
pub fn decode(
    data: &[f32],
    layout: OutputLayout,
    candidates: usize,
    classes: &[String],
    score_threshold: f64,
    only_class: Option<usize>,
) -> Vec<Detection2d> {
    let c = classes.len();
    let mut out = Vec::new();
    for i in 0..candidates {
        let (get, offset): (Box<dyn Fn(usize) -> f32>, usize) = match layout {
            OutputLayout::YoloV5 => (Box::new(|k| data[i * (5 + c) + k]), 5),
            OutputLayout::YoloV8 => (Box::new(|k| data[k * candidates + i]), 4),
        };
        let mut best = (0usize, f32::NEG_INFINITY);
        for k in only_class.map_or(0..c, |k| k..k + 1) {
            let s = get(offset + k);
            if s > best.1 {
                best = (k, s);
            }
        }
        let score = match layout {
            OutputLayout::YoloV5 => f64::from(get(4)) * f64::from(best.1),
            OutputLayout::YoloV8 => f64::from(best.1),
        };
        if score.is_nan() || score < score_threshold {
            continue;
        }
        let (cx, cy, w, h) = (f64::from(get(0)), f64::from(get(1)), f64::from(get(2)), f64::from(get(3)));
        if ![cx, cy, w, h].iter().all(|v| v.is_finite()) || w <= 0.0 || h <= 0.0 {
            continue;
        }
        out.push(Detection2d {
            class: classes[best.0].clone(),
            score,
            bbox: BoundingBox2d { x_min: cx - w / 2.0, y_min: cy - h / 2.0, x_max: cx + w / 2.0, y_max: cy + h / 2.0 },
        });
    }
    out
}

/// Class-wise greedy non-maximum suppression: within each class, best score first,
/// a box overlapping a kept one by IoU above `iou` is dropped. Returns at most
/// `max` detections, best first.
pub fn nms_per_class(mut detections: Vec<Detection2d>, iou: f64, max: usize) -> Vec<Detection2d> {
    detections.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut kept: Vec<Detection2d> = Vec::new();
    for d in detections {
        if kept.len() >= max {
            break;
        }
        if kept.iter().all(|k| k.class != d.class || k.bbox.iou(&d.bbox) <= iou) {
            kept.push(d);
        }
    }
    kept
}

/// Parses a class list: a JSON list, a JSON object from index to name, or the
/// Python dict literal ultralytics writes into its metadata (`{0: 'mug', 1: "it's"}`).
pub fn parse_class_names(text: &str) -> Result<Vec<String>, String> {
    let text = text.trim();
    if let Ok(list) = serde_json::from_str::<Vec<String>>(text) {
        return Ok(list);
    }
    if let Ok(map) = serde_json::from_str::<std::collections::BTreeMap<String, String>>(text) {
        let entries: Result<Vec<(usize, String)>, String> = map
            .into_iter()
            .map(|(k, v)| k.trim().parse::<usize>().map(|i| (i, v)).map_err(|_| format!("class index {k:?} is not a number")))
            .collect();
        return indexed_to_list(entries?);
    }
    parse_python_dict(text).and_then(indexed_to_list)
}

fn indexed_to_list(mut entries: Vec<(usize, String)>) -> Result<Vec<String>, String> {
    entries.sort_by_key(|(i, _)| *i);
    for (expected, (i, _)) in entries.iter().enumerate() {
        if *i != expected {
            return Err(format!("class indices are not 0..{}: index {expected} is missing", entries.len()));
        }
    }
    Ok(entries.into_iter().map(|(_, name)| name).collect())
}

fn parse_python_dict(text: &str) -> Result<Vec<(usize, String)>, String> {
    let bad = |what: &str| format!("not a class list ({what}): {text:.80}");
    let chars: Vec<char> = text.chars().collect();
    let mut i = 0;
    let skip_ws = |i: &mut usize| {
        while *i < chars.len() && chars[*i].is_whitespace() {
            *i += 1;
        }
    };
    skip_ws(&mut i);
    if chars.get(i) != Some(&'{') {
        return Err(bad("expected '{'"));
    }
    i += 1;
    let mut entries = Vec::new();
    loop {
        skip_ws(&mut i);
        if chars.get(i) == Some(&'}') {
            break;
        }
        let start = i;
        while i < chars.len() && chars[i].is_ascii_digit() {
            i += 1;
        }
        let key: usize = chars[start..i].iter().collect::<String>().parse().map_err(|_| bad("expected an integer key"))?;
        skip_ws(&mut i);
        if chars.get(i) != Some(&':') {
            return Err(bad("expected ':'"));
        }
        i += 1;
        skip_ws(&mut i);
        let quote = match chars.get(i) {
            Some(&q) if q == '\'' || q == '"' => q,
            _ => return Err(bad("expected a quoted name")),
        };
        i += 1;
        let mut name = String::new();
        loop {
            match chars.get(i) {
                None => return Err(bad("unterminated name")),
                Some('\\') => {
                    if let Some(&c) = chars.get(i + 1) {
                        name.push(c);
                    }
                    i += 2;
                }
                Some(&c) if c == quote => {
                    i += 1;
                    break;
                }
                Some(&c) => {
                    name.push(c);
                    i += 1;
                }
            }
        }
        entries.push((key, name));
        skip_ws(&mut i);
        match chars.get(i) {
            Some(',') => i += 1,
            Some('}') => break,
            _ => return Err(bad("expected ',' or '}'")),
        }
    }
    Ok(entries)
}

/// The class side file of a model, if any: `<stem>.classes.txt` or `<stem>.classes.json`.
pub fn class_side_file(model: &Path) -> Option<PathBuf> {
    ["classes.txt", "classes.json"].iter().map(|ext| model.with_extension(ext)).find(|p| p.is_file())
}

fn read_class_side_file(path: &Path) -> Result<Vec<String>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if path.extension().is_some_and(|e| e == "json") {
        parse_class_names(&text).map_err(|e| format!("{}: {e}", path.display()))
    } else {
        Ok(text.lines().map(str::trim).filter(|l| !l.is_empty()).map(String::from).collect())
    }
}

/// The library file inside an installed `onnxruntime` wheel's `capi` folder.
fn library_in_capi(capi: &Path) -> Option<PathBuf> {
    let exact = capi.join(format!("libonnxruntime.so.{ORT_VERSION}"));
    if exact.is_file() {
        return Some(exact);
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(capi)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            (name.starts_with("libonnxruntime.so") || (name.starts_with("libonnxruntime.") && name.ends_with(".dylib")) || name == "onnxruntime.dll")
                && p.is_file()
        })
        .collect();
    found.sort();
    found.pop()
}

/// The `capi` folders where [`ORT_INSTALL_DIR`] may hold the library: under every
/// ancestor of the current directory and of the executable, and under this
/// workspace's root (known at build time).
pub fn default_library_locations() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = Vec::new();
    if let Ok(dir) = std::env::current_dir() {
        roots.extend(dir.ancestors().map(Path::to_path_buf));
    }
    if let Some(dir) = std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)) {
        roots.extend(dir.ancestors().map(Path::to_path_buf));
    }
    if let Some(workspace) = Path::new(env!("CARGO_MANIFEST_DIR")).parent() {
        roots.push(workspace.to_path_buf());
    }
    let mut out: Vec<PathBuf> = Vec::new();
    for root in roots {
        let capi = root.join(ORT_INSTALL_DIR).join("onnxruntime").join("capi");
        if !out.contains(&capi) {
            out.push(capi);
        }
    }
    out
}

/// The ONNX Runtime library to load: `explicit` if given (it must exist), else
/// `ORT_DYLIB_PATH` if set (it must exist), else the first install found by
/// [`default_library_locations`].
pub fn resolve_library_path(explicit: Option<&Path>) -> Result<PathBuf, OnnxError> {
    let given = explicit.map(Path::to_path_buf).or_else(|| std::env::var_os(ORT_DYLIB_ENV).filter(|v| !v.is_empty()).map(PathBuf::from));
    if let Some(path) = given {
        return if path.is_file() { Ok(path) } else { Err(OnnxError::LibraryNotFound { searched: vec![path] }) };
    }
    let locations = default_library_locations();
    locations.iter().find_map(|capi| library_in_capi(capi)).ok_or(OnnxError::LibraryNotFound { searched: locations })
}

/// The process's ONNX Runtime environment, and the library it came from.
static ENVIRONMENT: Mutex<Option<(PathBuf, Environment)>> = Mutex::new(None);

/// Loads the ONNX Runtime library (once per process) and returns its environment.
/// A second call with another library file is an error: ONNX Runtime cannot be
/// swapped within a process.
pub fn ort_environment(library: Option<&Path>) -> Result<Environment, OnnxError> {
    let path = resolve_library_path(library)?;
    let mut guard = ENVIRONMENT.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some((loaded, env)) = guard.as_ref() {
        let same = loaded == &path || std::fs::canonicalize(loaded).ok() == std::fs::canonicalize(&path).ok();
        return if same {
            Ok(env.clone())
        } else {
            Err(OnnxError::LibraryLoad {
                path,
                message: format!("ONNX Runtime is already loaded from {} in this process", loaded.display()),
            })
        };
    }
    let load_error = |message: String| OnnxError::LibraryLoad { path: path.clone(), message };
    let env = ort::init_from(&path)
        .map_err(|e| load_error(e.to_string()))?
        .with_name("handover")
        .with_telemetry(false)
        .build()
        .map_err(|e| load_error(e.to_string()))?;
    *guard = Some((path, env.clone()));
    Ok(env)
}

/// A YOLOv5 or YOLOv8 ONNX export as a [`Detector2d`].
pub struct OnnxDetector {
    /// At least one; see [`OnnxDetectorConfig::sessions`].
    sessions: Vec<Mutex<Session>>,
    model_name: String,
    input_name: String,
    input_size: (u32, u32),
    /// Fixed batch size of the input, `None` when dynamic.
    fixed_batch: Option<usize>,
    /// Whether the input's height and width are dynamic.
    dynamic_size: bool,
    classes: Vec<String>,
    config: OnnxDetectorConfig,
}

impl std::fmt::Debug for OnnxDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxDetector")
            .field("model", &self.model_name)
            .field("input_size", &self.input_size)
            .field("fixed_batch", &self.fixed_batch)
            .field("classes", &self.classes)
            .finish_non_exhaustive()
    }
}

fn dims_of(value_type: &ValueType) -> Option<(TensorElementType, Vec<i64>)> {
    match value_type {
        ValueType::Tensor { ty, shape, .. } => Some((*ty, shape.iter().copied().collect())),
        _ => None,
    }
}

fn parse_imgsz(text: &str) -> Option<(u32, u32)> {
    let numbers: Vec<u32> = text.split(|c: char| !c.is_ascii_digit()).filter(|s| !s.is_empty()).filter_map(|s| s.parse().ok()).collect();
    match numbers.as_slice() {
        [s] => Some((*s, *s)),
        // ultralytics writes [height, width].
        [h, w] => Some((*w, *h)),
        _ => None,
    }
}

impl OnnxDetector {
    /// Loads `model` into a session that is kept for the detector's life.
    ///
    /// # Errors
    ///
    /// [`OnnxError::LibraryNotFound`] / [`OnnxError::LibraryLoad`] for the runtime,
    /// [`OnnxError::ModelNotFound`] / [`OnnxError::ModelInvalid`] for the file,
    /// [`OnnxError::Classes`] when there is no class list or the lists disagree,
    /// [`OnnxError::OutputShape`] when the output fits neither YOLO layout.
    pub fn load(model: &Path, config: OnnxDetectorConfig) -> Result<OnnxDetector, OnnxError> {
        let model_name = model.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| model.display().to_string());
        if !model.is_file() {
            return Err(OnnxError::ModelNotFound(model.to_path_buf()));
        }
        let env = ort_environment(config.library.as_deref())?;
        let invalid = |message: String| OnnxError::ModelInvalid { path: model.to_path_buf(), message };
        if config.sessions == 0 {
            return Err(invalid("the configuration asks for 0 sessions; at least 1 is needed".into()));
        }
        let open_session = || -> Result<Session, OnnxError> {
            let mut builder = Session::builder(&env).map_err(|e| invalid(e.to_string()))?;
            if config.intra_threads > 0 {
                builder = builder.with_intra_threads(config.intra_threads).map_err(|e| invalid(e.to_string()))?;
            }
            if config.intra_threads != 1 {
                builder = builder.with_intra_op_spinning(config.intra_op_spinning).map_err(|e| invalid(e.to_string()))?;
            }
            builder.commit_from_file(model).map_err(|e| invalid(format!("not a loadable ONNX model: {e}")))
        };
        let session = open_session()?;

        // Input: one float tensor [B, 3, H, W].
        let [input] = session.inputs() else {
            return Err(invalid(format!("expected one input [batch, 3, height, width], found {}", session.inputs().len())));
        };
        let input_name = input.name().to_string();
        let input_dims = match dims_of(input.dtype()) {
            Some((TensorElementType::Float32, dims)) if dims.len() == 4 && (dims[1] == 3 || dims[1] < 0) => dims,
            other => return Err(invalid(format!("input {input_name} must be float32 [batch, 3, height, width], found {other:?}"))),
        };
        let Some(output) = session.outputs().first() else {
            return Err(invalid("the model has no output".into()));
        };
        let output_dims = match dims_of(output.dtype()) {
            Some((TensorElementType::Float32, dims)) => dims,
            other => return Err(invalid(format!("output {} must be a float32 tensor, found {other:?}", output.name()))),
        };

        let metadata = session.metadata().map_err(|e| invalid(e.to_string()))?;
        let meta_names = metadata.custom("names");
        let meta_imgsz = metadata.custom("imgsz");
        drop(metadata);

        let classes = Self::class_list(model, &model_name, meta_names.as_deref(), config.expected_classes.as_deref())?;
        let decided_at_run_time = output_dims.len() == 3 && (output_dims[1] < 0 || output_dims[2] < 0);
        if output_dims.len() != 3 || (OutputLayout::of_shape(&output_dims, classes.len()).is_none() && !decided_at_run_time) {
            return Err(OnnxError::OutputShape { model: model_name, shape: output_dims, classes: classes.len() });
        }

        let input_size = match config.input_size {
            Some(size) => size,
            None if input_dims[2] > 0 && input_dims[3] > 0 => (input_dims[3] as u32, input_dims[2] as u32),
            None => meta_imgsz.as_deref().and_then(parse_imgsz).ok_or_else(|| {
                invalid("the input's height and width are dynamic and the model has no imgsz metadata; set input_size".into())
            })?,
        };
        if input_size.0 == 0 || input_size.1 == 0 {
            return Err(invalid(format!("input size {input_size:?} is empty")));
        }
        let fixed_batch = (input_dims[0] > 0).then_some(input_dims[0] as usize);
        let dynamic_size = input_dims[2] < 0 && input_dims[3] < 0;
        let mut sessions = vec![Mutex::new(session)];
        for _ in 1..config.sessions {
            sessions.push(Mutex::new(open_session()?));
        }
        Ok(OnnxDetector { sessions, model_name, input_name, input_size, fixed_batch, dynamic_size, classes, config })
    }

    /// Chooses and checks the class list (see the module documentation).
    fn class_list(
        model: &Path,
        model_name: &str,
        meta_names: Option<&str>,
        expected: Option<&[String]>,
    ) -> Result<Vec<String>, OnnxError> {
        let error = |message: String| OnnxError::Classes { model: model_name.to_string(), message };
        let from_meta = meta_names.map(parse_class_names).transpose().map_err(|e| error(format!("metadata 'names': {e}")))?;
        let side = class_side_file(model);
        let from_side = side.as_deref().map(read_class_side_file).transpose().map_err(error)?;
        let classes = match (from_meta, from_side) {
            (Some(m), Some(s)) if m != s => {
                return Err(error(format!(
                    "class list mismatch: the metadata names {m:?} but {} names {s:?}",
                    side.as_deref().map(Path::display).map(|d| d.to_string()).unwrap_or_default()
                )));
            }
            (Some(m), _) => m,
            (None, Some(s)) => s,
            (None, None) => {
                return Err(error(format!(
                    "no class names: neither 'names' metadata nor a side file {} / {}",
                    model.with_extension("classes.txt").display(),
                    model.with_extension("classes.json").display()
                )));
            }
        };
        if classes.is_empty() {
            return Err(error("the class list is empty".into()));
        }
        if let Some(expected) = expected {
            if expected != classes.as_slice() {
                return Err(error(format!("class list mismatch: expected {expected:?}, the model has {classes:?}")));
            }
        }
        Ok(classes)
    }

    /// Class names in model order.
    pub fn classes(&self) -> &[String] {
        &self.classes
    }

    /// The model's input `(width, height)`.
    pub fn input_size(&self) -> (u32, u32) {
        self.input_size
    }

    /// The thresholds in use.
    pub fn config(&self) -> &OnnxDetectorConfig {
        &self.config
    }

    /// The input `(width, height)` a batch runs at: the model's input size, or
    /// for a dynamic-size model the smallest [`OnnxDetectorConfig::canvas_multiple`]
    /// canvas that holds every image of the batch scaled as into the input size.
    pub fn canvas_for(&self, images: &[DetectorImage<'_>]) -> (u32, u32) {
        let (Some(multiple), true) = (self.config.canvas_multiple.filter(|m| *m > 0), self.dynamic_size) else {
            return self.input_size;
        };
        let scaled = images.iter().map(|image| Letterbox::fit(image.color.dimensions(), self.input_size, self.config.scale_up).scaled_size());
        let (nw, nh) = scaled.fold((0, 0), |(w, h), (a, b)| (w.max(a), h.max(b)));
        let round_up = |v: u32, limit: u32| v.div_ceil(multiple).saturating_mul(multiple).clamp(multiple.min(limit), limit);
        (round_up(nw, self.input_size.0), round_up(nh, self.input_size.1))
    }

    /// Runs one batch (at most the model's fixed batch size) through the
    /// session on a `canvas` that holds every image ([`Self::canvas_for`]).
    fn run_chunk(&self, images: &[DetectorImage<'_>], canvas: (u32, u32), preferred_session: usize) -> Result<Vec<Vec<Detection2d>>, OnnxError> {
        self.run_chunk_for(images, canvas, preferred_session, None)
    }

    /// [`Self::run_chunk`], each candidate scored for `only_class` from `min_score` up where one is given ([`decode`]).
    fn run_chunk_for(
        &self,
        images: &[DetectorImage<'_>],
        canvas: (u32, u32),
        preferred_session: usize,
        only_class: Option<(usize, f64)>,
    ) -> Result<Vec<Vec<Detection2d>>, OnnxError> {
        let run_error = |message: String| OnnxError::Run { model: self.model_name.clone(), message };
        let (w, h) = canvas;
        let batch = self.fixed_batch.unwrap_or(images.len()).max(images.len());
        let mut data = Vec::with_capacity(batch * 3 * w as usize * h as usize);
        let mut boxes = Vec::with_capacity(images.len());
        for image in images {
            boxes.push(letterbox(image.color, (w, h), self.config.scale_up, &mut data));
        }
        // A fixed batch larger than the request is filled with padding images.
        data.resize(batch * 3 * w as usize * h as usize, 114.0 / 255.0);
        let tensor = Tensor::from_array(([batch, 3, h as usize, w as usize], data)).map_err(|e| run_error(e.to_string()))?;
        let (shape, values) = {
            let mut session = self.lock_session(preferred_session);
            let outputs = session.run(ort::inputs![self.input_name.as_str() => tensor]).map_err(|e| run_error(e.to_string()))?;
            let (shape, values) = outputs[0].try_extract_tensor::<f32>().map_err(|e| run_error(e.to_string()))?;
            (shape.iter().copied().collect::<Vec<i64>>(), values.to_vec())
        };
        let layout = OutputLayout::of_shape(&shape, self.classes.len())
            .ok_or_else(|| OnnxError::OutputShape { model: self.model_name.clone(), shape: shape.clone(), classes: self.classes.len() })?;
        if shape[0] != batch as i64 {
            return Err(run_error(format!("output batch {} for an input batch of {batch}", shape[0])));
        }
        let per_image = values.len() / batch.max(1);
        let candidates = match layout {
            OutputLayout::YoloV5 => shape[1] as usize,
            OutputLayout::YoloV8 => shape[2] as usize,
        };
        Ok(boxes
            .iter()
            .enumerate()
            .map(|(i, fit)| {
                let slice = &values[i * per_image..(i + 1) * per_image];
                let found: Vec<Detection2d> = decode(slice, layout, candidates, &self.classes, only_class.map_or(self.config.score_threshold, |c| c.1), only_class.map(|c| c.0))
                    .into_iter()
                    .map(|d| Detection2d { bbox: fit.to_image(&d.bbox), ..d })
                    .filter(|d| d.bbox.area() > 0.0)
                    .collect();
                nms_per_class(found, self.config.nms_iou, self.config.max_detections)
            })
            .collect())
    }
}

impl OnnxDetector {
    /// How many sessions of the model run side by side ([`OnnxDetectorConfig::sessions`]).
    pub fn session_count(&self) -> usize {
        self.sessions.len()
    }

    /// The `preferred` session if it is free, else any free one, else waits for `preferred`.
    fn lock_session(&self, preferred: usize) -> std::sync::MutexGuard<'_, Session> {
        let preferred = preferred % self.sessions.len();
        let order = (0..self.sessions.len()).map(|k| (preferred + k) % self.sessions.len());
        for index in order {
            if let Ok(session) = self.sessions[index].try_lock() {
                return session;
            }
        }
        self.sessions[preferred].lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// Images of a batch (their indices) that run together on one canvas.
type CanvasRun = ((u32, u32), Vec<usize>);

/// Each image's detections, by its index in the batch.
type FoundByImage = Vec<(usize, Vec<Detection2d>)>;

/// Splits a batch's canvas groups into runs of at most `chunk` images for
/// `workers` sessions, each group into up to `workers` parts, and gives each
/// run to the worker with the least work so far (pixels), largest runs first.
fn plan_runs(groups: Vec<CanvasRun>, workers: usize, chunk: usize) -> Vec<Vec<CanvasRun>> {
    let workers = workers.max(1);
    let mut runs: Vec<CanvasRun> = Vec::new();
    for (canvas, members) in groups {
        let per_run = members.len().div_ceil(workers).clamp(1, chunk.max(1));
        runs.extend(members.chunks(per_run).map(|part| (canvas, part.to_vec())));
    }
    let work = |(canvas, members): &CanvasRun| u64::from(canvas.0) * u64::from(canvas.1) * members.len() as u64;
    runs.sort_by_key(|run| std::cmp::Reverse(work(run)));
    let mut plan = vec![Vec::new(); workers];
    let mut load = vec![0u64; workers];
    for run in runs {
        let least = (0..workers).min_by_key(|&w| load[w]).unwrap_or(0);
        load[least] += work(&run);
        plan[least].push(run);
    }
    plan.retain(|runs| !runs.is_empty());
    plan
}

impl Detector2d for OnnxDetector {
    fn detect(&self, image: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError> {
        let image = std::slice::from_ref(image);
        Ok(self.run_chunk(image, self.canvas_for(image), 0)?.pop().unwrap_or_default())
    }

    fn detect_class(&self, image: &DetectorImage<'_>, class: &str, min_score: f64) -> Result<Vec<Detection2d>, DetectorError> {
        let Some(index) = self.classes.iter().position(|c| c == class) else { return Ok(Vec::new()) };
        let image = std::slice::from_ref(image);
        Ok(self.run_chunk_for(image, self.canvas_for(image), 0, Some((index, min_score)))?.pop().unwrap_or_default())
    }

    fn detect_batch(&self, images: &[DetectorImage<'_>]) -> Result<Vec<Vec<Detection2d>>, DetectorError> {
        if images.is_empty() {
            return Ok(Vec::new());
        }
        // Images that need the same canvas run together, so a small image is not
        // padded to a large one's canvas (pseudo-views cut to their points differ).
        let mut groups: Vec<CanvasRun> = Vec::new();
        for (i, image) in images.iter().enumerate() {
            let canvas = self.canvas_for(std::slice::from_ref(image));
            match groups.iter_mut().find(|(c, _)| *c == canvas) {
                Some((_, members)) => members.push(i),
                None => groups.push((canvas, vec![i])),
            }
        }
        let chunk = self.fixed_batch.unwrap_or(images.len()).max(1);
        let plan = plan_runs(groups, self.sessions.len().min(images.len()), chunk);
        let run_worker = |worker: usize, runs: &[CanvasRun]| -> Result<FoundByImage, OnnxError> {
            let mut found = Vec::new();
            for (canvas, members) in runs {
                let batch: Vec<DetectorImage<'_>> = members.iter().map(|&i| images[i]).collect();
                found.extend(members.iter().copied().zip(self.run_chunk(&batch, *canvas, worker)?));
            }
            Ok(found)
        };
        // One run list per session: chunk k is worker k's.
        let results = crate::parallel::map_chunks(&plan, plan.len(), |worker, runs| runs.first().map_or(Ok(Vec::new()), |r| run_worker(worker, r)));
        let mut out = vec![Vec::new(); images.len()];
        for result in results {
            for (i, found) in result? {
                out[i] = found;
            }
        }
        Ok(out)
    }

    fn name(&self) -> String {
        self.model_name.clone()
    }
}

/// Detectors loaded so far in this process, by model path and configuration: a
/// model used for many frames keeps one session.
static SHARED: Mutex<Vec<(PathBuf, OnnxDetectorConfig, Arc<OnnxDetector>)>> = Mutex::new(Vec::new());

/// The process-wide detector for `model` with `config`, loading it on first use.
pub fn shared_detector(model: &Path, config: &OnnxDetectorConfig) -> Result<Arc<OnnxDetector>, OnnxError> {
    let key = std::fs::canonicalize(model).unwrap_or_else(|_| model.to_path_buf());
    let mut shared = SHARED.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some((_, _, d)) = shared.iter().find(|(p, c, _)| p == &key && c == config) {
        return Ok(Arc::clone(d));
    }
    let detector = Arc::new(OnnxDetector::load(model, config.clone())?);
    shared.push((key, config.clone(), Arc::clone(&detector)));
    Ok(detector)
}

/// RCV's two learned detectors behind one [`Detector2d`]: images with pixel
/// provenance ([`DetectorImage::source_pixels`], which RCV gives its pseudo-views)
/// go to the pseudo-view model, plain images to the camera model.
#[derive(Debug, Clone)]
pub struct CameraAndViewDetectors {
    /// The camera-image model.
    pub camera: Arc<OnnxDetector>,
    /// The pseudo-view model.
    pub view: Arc<OnnxDetector>,
}

impl CameraAndViewDetectors {
    /// Loads (or reuses, see [`shared_detector`]) both models. Their class lists
    /// must be the same: RCV keeps only pseudo-view detections of the camera
    /// detection's class. The pseudo-view model never enlarges its images
    /// ([`OnnxDetectorConfig::scale_up`]).
    pub fn load(camera: &Path, view: &Path, config: &OnnxDetectorConfig) -> Result<CameraAndViewDetectors, OnnxError> {
        Self::load_each(camera, config, view, config)
    }

    /// [`CameraAndViewDetectors::load`] with a configuration per model (e.g.
    /// one session with several intra-op threads for the single camera frame,
    /// several sessions of one thread for the batches of pseudo-views).
    pub fn load_each(
        camera: &Path,
        camera_config: &OnnxDetectorConfig,
        view: &Path,
        view_config: &OnnxDetectorConfig,
    ) -> Result<CameraAndViewDetectors, OnnxError> {
        let view_config = OnnxDetectorConfig { scale_up: false, ..view_config.clone() };
        let pair = CameraAndViewDetectors { camera: shared_detector(camera, camera_config)?, view: shared_detector(view, &view_config)? };
        if pair.camera.classes() != pair.view.classes() {
            return Err(OnnxError::Classes {
                model: pair.view.name(),
                message: format!(
                    "class list mismatch: the camera model {} has {:?}, the pseudo-view model {:?}",
                    pair.camera.name(),
                    pair.camera.classes(),
                    pair.view.classes()
                ),
            });
        }
        Ok(pair)
    }

    fn route(&self, image: &DetectorImage<'_>) -> &OnnxDetector {
        if image.source_pixels.is_some() { &self.view } else { &self.camera }
    }
}

impl Detector2d for CameraAndViewDetectors {
    fn detect(&self, image: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError> {
        self.route(image).detect(image)
    }

    fn detect_class(&self, image: &DetectorImage<'_>, class: &str, min_score: f64) -> Result<Vec<Detection2d>, DetectorError> {
        self.route(image).detect_class(image, class, min_score)
    }

    fn detect_batch(&self, images: &[DetectorImage<'_>]) -> Result<Vec<Vec<Detection2d>>, DetectorError> {
        // RCV batches the two pseudo-views of a step; a mixed batch is split by model.
        let Some(first) = images.first() else { return Ok(Vec::new()) };
        let model = self.route(first);
        if images.iter().all(|i| std::ptr::eq(self.route(i), model)) {
            return model.detect_batch(images);
        }
        images.iter().map(|i| self.detect(i)).collect()
    }

    fn name(&self) -> String {
        format!("{} + {}", self.camera.name(), self.view.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(class: &str, score: f64, x: f64) -> Detection2d {
        Detection2d { class: class.into(), score, bbox: BoundingBox2d { x_min: x, y_min: 0.0, x_max: x + 10.0, y_max: 10.0 } }
    }

    #[test]
    fn a_batch_is_planned_as_balanced_runs_that_hold_every_image_once() {
        // Ten 64x64 views and three 128x64 ones for two sessions, runs of at most 4.
        let groups = vec![((64, 64), (0..10).collect::<Vec<usize>>()), ((128, 64), vec![10, 11, 12])];
        let plan = plan_runs(groups.clone(), 2, 4);
        assert_eq!(plan.len(), 2);
        let mut seen: Vec<usize> = plan.iter().flatten().flat_map(|(_, members)| members.clone()).collect();
        seen.sort_unstable();
        assert_eq!(seen, (0..13).collect::<Vec<usize>>());
        for (canvas, members) in plan.iter().flatten() {
            assert!(members.len() <= 4, "a run of {} exceeds the batch limit", members.len());
            let group = groups.iter().find(|(c, _)| c == canvas).expect("canvas of the batch");
            assert!(members.iter().all(|m| group.1.contains(m)), "a run mixes canvases");
        }
        // 10 x 4096 + 3 x 8192 pixels = 65536, so each session gets exactly half.
        let pixels: Vec<u64> =
            plan.iter().map(|runs| runs.iter().map(|((w, h), m)| u64::from(*w) * u64::from(*h) * m.len() as u64).sum()).collect();
        assert_eq!(pixels, vec![32768, 32768]);
        // One session: the groups in runs of the batch limit, in order.
        assert_eq!(plan_runs(vec![((64, 64), vec![0, 1, 2])], 1, 2), vec![vec![((64, 64), vec![0, 1]), ((64, 64), vec![2])]]);
        // More sessions than images leaves the spare ones idle.
        assert_eq!(plan_runs(vec![((64, 64), vec![0])], 3, 8).len(), 1);
    }

    #[test]
    fn layouts_are_told_apart_by_shape_and_class_count() {
        assert_eq!(OutputLayout::of_shape(&[1, 6300, 8], 3), Some(OutputLayout::YoloV5));
        assert_eq!(OutputLayout::of_shape(&[1, 7, 2100], 3), Some(OutputLayout::YoloV8));
        assert_eq!(OutputLayout::of_shape(&[-1, 7, -1], 3), Some(OutputLayout::YoloV8));
        assert_eq!(OutputLayout::of_shape(&[1, 300, 6], 3), None, "end-to-end [B, 300, 6] is neither");
        // Both fit (7 candidates as v5, 8 as v8): the longer candidate axis wins.
        assert_eq!(OutputLayout::of_shape(&[1, 7, 8], 3), Some(OutputLayout::YoloV8));
        assert_eq!(OutputLayout::of_shape(&[1, 9, 8], 3), Some(OutputLayout::YoloV5));
        assert_eq!(OutputLayout::of_shape(&[1, 6300], 3), None);
    }

    #[test]
    fn class_wise_nms_keeps_overlapping_boxes_of_other_classes() {
        let kept = nms_per_class(vec![det("a", 0.9, 0.0), det("a", 0.8, 1.0), det("b", 0.7, 1.0), det("a", 0.6, 50.0)], 0.45, 10);
        let summary: Vec<(&str, f64)> = kept.iter().map(|d| (d.class.as_str(), d.score)).collect();
        assert_eq!(summary, vec![("a", 0.9), ("b", 0.7), ("a", 0.6)]);
        assert_eq!(nms_per_class(vec![det("a", 0.9, 0.0), det("a", 0.6, 50.0)], 0.45, 1).len(), 1);
    }

    #[test]
    fn class_names_parse_from_python_dicts_json_and_reject_gaps() {
        assert_eq!(parse_class_names("{0: 'mug', 1: \"it's\", 2: 'a\\'b'}").expect("dict"), vec!["mug", "it's", "a'b"]);
        assert_eq!(parse_class_names(r#"["x", "y"]"#).expect("list"), vec!["x", "y"]);
        assert_eq!(parse_class_names(r#"{"1": "y", "0": "x"}"#).expect("object"), vec!["x", "y"]);
        assert!(parse_class_names("{0: 'x', 2: 'z'}").is_err());
        assert!(parse_class_names("mug, bottle").is_err());
    }

    #[test]
    fn letterbox_centres_the_image_and_maps_boxes_back() {
        // 200x100 into 64x64: scale 0.32, scaled 64x32, 16 rows of padding above.
        let image = RgbImage::from_pixel(200, 100, image::Rgb([255, 0, 0]));
        let mut data = Vec::new();
        let fit = letterbox(&image, (64, 64), true, &mut data);
        assert_eq!(data.len(), 3 * 64 * 64);
        assert!((fit.scale - 0.32).abs() < 1e-12);
        assert_eq!((fit.pad_x, fit.pad_y), (0.0, 16.0));
        let at = |c: usize, x: usize, y: usize| data[c * 64 * 64 + y * 64 + x];
        assert!((at(0, 10, 5) - 114.0 / 255.0).abs() < 1e-6, "padding is grey");
        assert!((at(0, 10, 30) - 1.0).abs() < 1e-6 && at(1, 10, 30).abs() < 1e-6, "image is red, RGB order");
        let back = fit.to_image(&BoundingBox2d { x_min: 16.0, y_min: 16.0 + 8.0, x_max: 32.0, y_max: 48.0 });
        assert!((back.x_min - 50.0).abs() < 1e-9 && (back.y_min - 25.0).abs() < 1e-9);
        assert!((back.x_max - 100.0).abs() < 1e-9 && (back.y_max - 100.0).abs() < 1e-9);
        // Boxes reaching into the padding are clipped to the image.
        let clipped = fit.to_image(&BoundingBox2d { x_min: -5.0, y_min: 0.0, x_max: 70.0, y_max: 64.0 });
        assert_eq!((clipped.x_min, clipped.y_min, clipped.x_max, clipped.y_max), (0.0, 0.0, 200.0, 100.0));
    }

    #[test]
    fn letterboxing_matches_the_image_crates_triangle_filter() {
        // The SIMD resize must give the model what `image::imageops::resize` with
        // the triangle filter gives (the input the shipped models were checked on).
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        let image = RgbImage::from_fn(640, 480, |x, y| {
            let noise: u8 = rand::Rng::random_range(&mut rng, 0..40);
            image::Rgb([((x * 255) / 639) as u8, ((y * 255) / 479) as u8, noise.wrapping_add(((x / 40 + y / 40) % 2 * 200) as u8)])
        });
        let mut data = Vec::new();
        let fit = letterbox(&image, (320, 320), true, &mut data);
        assert_eq!((fit.pad_x, fit.pad_y), (0.0, 40.0));
        let reference = image::imageops::resize(&image, 320, 240, image::imageops::FilterType::Triangle);
        let mut worst = 0.0f32;
        for (x, y, pixel) in reference.enumerate_pixels() {
            for c in 0..3 {
                let got = data[c * 320 * 320 + (y as usize + 40) * 320 + x as usize];
                worst = worst.max((got - f32::from(pixel.0[c]) / 255.0).abs());
            }
        }
        assert!(worst <= 2.0 / 255.0 + 1e-6, "largest difference {} levels", worst * 255.0);
        assert!((data[5] - 114.0 / 255.0).abs() < 1e-6 && (data[320 * 320 - 1] - 114.0 / 255.0).abs() < 1e-6, "padding rows stay grey");
    }

    #[test]
    fn decoding_reads_both_layouts_the_same() {
        let classes: Vec<String> = vec!["a".into(), "b".into()];
        // Two candidates: (cx 10, cy 20, w 4, h 6) class b, and a weak one.
        let v5 = [10.0, 20.0, 4.0, 6.0, 0.9, 0.1, 0.8, 50.0, 50.0, 2.0, 2.0, 0.2, 0.5, 0.1];
        let v8 = [10.0, 50.0, 20.0, 50.0, 4.0, 2.0, 6.0, 2.0, 0.1 * 0.9, 0.5, 0.8 * 0.9, 0.1];
        let a = decode(&v5, OutputLayout::YoloV5, 2, &classes, 0.25, None);
        let b = decode(&v8, OutputLayout::YoloV8, 2, &classes, 0.25, None);
        assert_eq!(a.len(), 1);
        assert_eq!(a[0].class, "b");
        assert!((a[0].score - 0.72).abs() < 1e-6);
        assert_eq!(a[0].bbox, BoundingBox2d { x_min: 8.0, y_min: 17.0, x_max: 12.0, y_max: 23.0 });
        assert_eq!(b.len(), 2, "v8 has no objectness: the second candidate scores 0.5");
        assert_eq!(b[0].bbox, a[0].bbox);
        assert!((b[0].score - a[0].score).abs() < 1e-6);
        // For class a alone the first candidate scores a's own 0.09 and
        // drops out; the second, best at a (0.5), stays.
        let only_a = decode(&v8, OutputLayout::YoloV8, 2, &classes, 0.05, Some(0));
        assert_eq!(only_a.len(), 2);
        assert!(only_a.iter().all(|d| d.class == "a"));
        assert!((only_a[0].score - 0.09).abs() < 1e-6 && (only_a[1].score - 0.5).abs() < 1e-6);
        assert_eq!(only_a[0].bbox, a[0].bbox);
        assert_eq!(decode(&v8, OutputLayout::YoloV8, 2, &classes, 0.25, Some(0)).len(), 1);
    }
}
