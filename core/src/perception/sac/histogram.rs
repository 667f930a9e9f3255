//! Quantiles of a set of values without storing them: a fixed-size histogram over their
//! range (256 bins), for the models' extents and supports.

/// A fixed-size histogram of values, for quantiles without storing the values.
pub struct Histogram {
    lo: f32,
    width: f32,
    bins: [u32; 256],
    /// Values counted.
    pub count: u32,
}

impl Histogram {
    /// The histogram of the values (`None` when there are none). Two passes over a clonable
    /// iterator: one for the range, one for the counts.
    pub fn of<I: Iterator<Item = f32> + Clone>(values: I) -> Option<Histogram> {
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for v in values.clone() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !(hi >= lo) {
            return None;
        }
        let width = ((hi - lo) / 256.0).max(1e-6);
        let mut h = Histogram {
            lo,
            width,
            bins: [0; 256],
            count: 0,
        };
        for v in values {
            let b = (((v - lo) / width) as usize).min(255);
            h.bins[b] += 1;
            h.count += 1;
        }
        Some(h)
    }

    /// The value below which fraction `q` of the values lie (bin centre).
    pub fn quantile(&self, q: f32) -> f32 {
        let target = (q * self.count as f32).max(1.0);
        let mut acc = 0.0;
        for (i, &b) in self.bins.iter().enumerate() {
            acc += b as f32;
            if acc >= target {
                return self.lo + (i as f32 + 0.5) * self.width;
            }
        }
        self.lo + 256.0 * self.width
    }
}
