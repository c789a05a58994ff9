//! Reliability of a calibration: predictions of a held-out half binned into 10 fixed bins of
//! the predicted probability, the expected calibration error over them, and the reliability
//! diagram as a PNG (success rate per bin as bars, the bin's mean prediction as a tick, the
//! diagonal of perfect calibration in grey).

use super::calibration::{CalibrationSample, IsotonicFit};
use super::OutcomeError;
use image::{Rgb, RgbImage};
use std::collections::BTreeMap;

/// Fixed bins of the reliability report.
pub const RELIABILITY_BINS: usize = 10;

/// One bin of predicted probability.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ReliabilityBin {
    /// Lower edge.
    pub lo: f64,
    /// Upper edge.
    pub hi: f64,
    /// Predictions that fell in it.
    pub count: usize,
    /// Their mean prediction (0 when empty).
    pub mean_predicted: f64,
    /// Their observed success rate (0 when empty).
    pub success_rate: f64,
}

/// Bins `predictions` (probability, success) into `bins` equal bins of [0, 1].
pub fn reliability_bins(predictions: &[(f64, bool)], bins: usize) -> Vec<ReliabilityBin> {
    let mut out: Vec<ReliabilityBin> = (0..bins)
        .map(|b| ReliabilityBin {
            lo: b as f64 / bins as f64,
            hi: (b + 1) as f64 / bins as f64,
            count: 0,
            mean_predicted: 0.0,
            success_rate: 0.0,
        })
        .collect();
    for &(p, success) in predictions {
        let b = ((p.clamp(0.0, 1.0) * bins as f64) as usize).min(bins.saturating_sub(1));
        if let Some(bin) = out.get_mut(b) {
            bin.count += 1;
            bin.mean_predicted += p;
            bin.success_rate += f64::from(u8::from(success));
        }
    }
    for bin in &mut out {
        if bin.count > 0 {
            bin.mean_predicted /= bin.count as f64;
            bin.success_rate /= bin.count as f64;
        }
    }
    out
}

/// Splits every key's samples in two by their order (even positions fit, odd positions are
/// held out), fits each key's isotonic calibration on its fitting half, and returns the
/// held-out predictions as (key, probability, success).
pub fn held_out_predictions(
    samples: &BTreeMap<String, Vec<CalibrationSample>>,
) -> Vec<(String, f64, bool)> {
    let mut out = Vec::new();
    for (key, s) in samples {
        let fit_half: Vec<CalibrationSample> = s.iter().step_by(2).copied().collect();
        let Some(fit) = IsotonicFit::fit(&fit_half) else {
            continue;
        };
        out.extend(
            s.iter()
                .skip(1)
                .step_by(2)
                .map(|t| (key.clone(), fit.predict(t.score), t.success)),
        );
    }
    out
}

/// The reliability diagram as PNG bytes, `size_px` square.
pub fn reliability_png(bins: &[ReliabilityBin], size_px: u32) -> Result<Vec<u8>, OutcomeError> {
    let size = size_px.max(64);
    let margin = size / 10;
    let plot = size - 2 * margin;
    let mut img = RgbImage::from_pixel(size, size, Rgb([255, 255, 255]));
    let to_px = |x: f64, y: f64| -> (i64, i64) {
        (
            margin as i64 + (x.clamp(0.0, 1.0) * plot as f64) as i64,
            (margin + plot) as i64 - (y.clamp(0.0, 1.0) * plot as f64) as i64,
        )
    };
    let mut put = |x: i64, y: i64, c: Rgb<u8>| {
        if x >= 0 && y >= 0 && (x as u32) < size && (y as u32) < size {
            img.put_pixel(x as u32, y as u32, c);
        }
    };
    let n = bins.len().max(1);
    for (b, bin) in bins.iter().enumerate() {
        if bin.count == 0 {
            continue;
        }
        let (x0, _) = to_px(b as f64 / n as f64, 0.0);
        let (x1, y_bar) = to_px((b + 1) as f64 / n as f64, bin.success_rate);
        let (_, y0) = to_px(0.0, 0.0);
        for x in x0 + 2..x1 - 1 {
            for y in y_bar..=y0 {
                put(x, y, Rgb([70, 110, 200]));
            }
        }
        let (_, y_tick) = to_px(0.0, bin.mean_predicted);
        for x in x0 + 2..x1 - 1 {
            for dy in -1..=1 {
                put(x, y_tick + dy, Rgb([220, 60, 40]));
            }
        }
    }
    for i in 0..=plot as i64 {
        let t = i as f64 / plot as f64;
        let (x, y) = to_px(t, t);
        put(x, y, Rgb([150, 150, 150]));
        let (ax, ay) = to_px(t, 0.0);
        put(ax, ay, Rgb([0, 0, 0]));
        let (bx, by) = to_px(0.0, t);
        put(bx, by, Rgb([0, 0, 0]));
    }
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| OutcomeError::Invalid(format!("cannot encode the reliability diagram: {e}")))?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_count_and_average() {
        let bins = reliability_bins(
            &[(0.05, false), (0.15, true), (0.12, false), (1.0, true)],
            10,
        );
        assert_eq!(bins[0].count, 1);
        assert_eq!(bins[1].count, 2);
        assert!((bins[1].success_rate - 0.5).abs() < 1e-12);
        assert!((bins[1].mean_predicted - 0.135).abs() < 1e-12);
        assert_eq!(bins[9].count, 1);
        let png = reliability_png(&bins, 200).unwrap();
        assert_eq!(&png[1..4], b"PNG");
    }
}
