use std::path::PathBuf;

/// Errors of the sketch job; each names the file or the problem.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    #[error(transparent)]
    Features(#[from] structmdc_features::FeaturesError),
    #[error(transparent)]
    Mesh(#[from] structmdc_mesh::MeshError),
    #[error("{path}: image is {image_w}x{image_h} but the features are for {feat_w}x{feat_h}")]
    SizeMismatch { path: PathBuf, image_w: u32, image_h: u32, feat_w: u32, feat_h: u32 },
    #[error("{path}: cannot encode image: {message}")]
    Encode { path: PathBuf, message: String },
}
