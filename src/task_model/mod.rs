//! Task models (sec. III-C): per-keypoint Gaussian mixtures over encoded grasp points.

pub mod gmm;
