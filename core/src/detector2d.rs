//! The 2D-detector interface RCV runs on (DESIGN "Interfaces", thesis 5.2.2 and
//! 5.3.2): an image in, class-labelled scored boxes out. RCV uses two: one for
//! camera images and one for pseudo-view images.

use crate::BoundingBox2d;
use image::RgbImage;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// One detected object in an image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection2d {
    /// Class name.
    pub class: String,
    /// Confidence in 0..=1.
    pub score: f64,
    /// Box in the image's pixels.
    pub bbox: BoundingBox2d,
}

/// An image given to a detector. `source_pixels`, when present, says for each
/// pixel (row-major) which camera pixel it shows: the identity for a camera
/// image, the pixel a point came from for a pseudo-view, `None` for an empty
/// pixel. Learned detectors ignore it; the ground-truth detector uses it to
/// look up the simulator's 2D labels.
#[derive(Debug, Clone, Copy)]
pub struct DetectorImage<'a> {
    /// The colour image.
    pub color: &'a RgbImage,
    /// Where each pixel came from in the camera image.
    pub source_pixels: Option<&'a [Option<(u32, u32)>]>,
}

impl<'a> DetectorImage<'a> {
    /// A plain image with no provenance.
    pub fn plain(color: &'a RgbImage) -> DetectorImage<'a> {
        DetectorImage { color, source_pixels: None }
    }
}

/// Why a detector failed.
#[derive(Debug, Error)]
pub enum DetectorError {
    /// The model could not be loaded or run.
    #[error("detector model: {0}")]
    Model(String),
    /// The input cannot be used by this detector.
    #[error("detector input: {0}")]
    Input(String),
}

/// A 2D object detector.
pub trait Detector2d: Send + Sync {
    /// Detects objects in one image.
    fn detect(&self, image: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError>;

    /// Detects objects in several images; learned detectors batch them.
    fn detect_batch(&self, images: &[DetectorImage<'_>]) -> Result<Vec<Vec<Detection2d>>, DetectorError> {
        images.iter().map(|image| self.detect(image)).collect()
    }

    /// Detections of `class` only, each scored by that class's own score and
    /// kept from `min_score` up, below the detector's usual threshold where it
    /// can: where a detector scores every class of a candidate box (YOLO's
    /// independent class scores), a box whose best class is another still
    /// counts for `class`. Used for a class a user asked for that [`detect`](Self::detect)
    /// does not find with confidence: an object half hidden behind another
    /// scores low, often lower than for a look-alike. Detectors with one class
    /// per box filter [`detect`](Self::detect)'s.
    fn detect_class(&self, image: &DetectorImage<'_>, class: &str, min_score: f64) -> Result<Vec<Detection2d>, DetectorError> {
        Ok(self.detect(image)?.into_iter().filter(|d| d.class == class && d.score >= min_score).collect())
    }

    /// A short name for reports (`"ground-truth"`, a model file name).
    fn name(&self) -> String;
}
