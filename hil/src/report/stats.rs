//! The statistics of 4.2: means with 95 % confidence intervals (one-sample t) and a
//! fixed-effects ANOVA for a balanced full-factorial design.

use statrs::distribution::{ContinuousCDF, FisherSnedecor, StudentsT};

/// The value at fraction `p` (0–1) of `sorted` (ascending; nearest rank), NaN when empty.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Mean and half-width of its 95 % confidence interval (one-sample t); the half-width is 0 for
/// fewer than two values or no spread.
pub fn mean_ci(v: &[f64]) -> (f64, f64) {
    let n = v.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = v.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, 0.0);
    }
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
    if var <= 0.0 {
        return (mean, 0.0);
    }
    let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
        .map(|d| d.inverse_cdf(0.975))
        .unwrap_or(f64::NAN);
    (mean, t * (var / n as f64).sqrt())
}

/// One row of an ANOVA table.
#[derive(Clone, Debug, PartialEq)]
pub struct AnovaRow {
    /// Source ("M", "N", "M*N", "Error", "Total").
    pub source: String,
    /// Sum of squares.
    pub ss: f64,
    /// Degrees of freedom.
    pub df: usize,
    /// Mean square (NaN for Total).
    pub ms: f64,
    /// F statistic (NaN for Error and Total).
    pub f: f64,
    /// P(F' > F) (NaN for Error and Total).
    pub p: f64,
}

/// A three-way fixed-effects ANOVA on a balanced design: `y[a][b][c]` holds the replicates of
/// cell (a, b, c), all of the same count r ≥ 1. With r = 1 (cell means, as the thesis computed
/// Table 4.1) the three-way interaction is the error term; with r > 1 it is a term of its own
/// and the error is the spread within cells. Returns the rows in the order A, B, C, A*B, A*C,
/// B*C, [A*B*C,] Error, Total. `None` if the design is unbalanced or empty.
pub fn anova3(names: [&str; 3], y: &[Vec<Vec<Vec<f64>>>]) -> Option<Vec<AnovaRow>> {
    let la = y.len();
    let lb = y.first()?.len();
    let lc = y.first()?.first()?.len();
    let r = y.first()?.first()?.first()?.len();
    if la < 2 || lb < 2 || lc < 2 || r == 0 {
        return None;
    }
    for ya in y {
        if ya.len() != lb
            || ya
                .iter()
                .any(|yb| yb.len() != lc || yb.iter().any(|yc| yc.len() != r))
        {
            return None;
        }
    }
    let cell = |a: usize, b: usize, c: usize| y[a][b][c].iter().sum::<f64>() / r as f64;
    let grand = (0..la)
        .flat_map(|a| (0..lb).flat_map(move |b| (0..lc).map(move |c| (a, b, c))))
        .map(|(a, b, c)| cell(a, b, c))
        .sum::<f64>()
        / (la * lb * lc) as f64;
    let ma: Vec<f64> = (0..la)
        .map(|a| {
            (0..lb)
                .flat_map(|b| (0..lc).map(move |c| (b, c)))
                .map(|(b, c)| cell(a, b, c))
                .sum::<f64>()
                / (lb * lc) as f64
        })
        .collect();
    let mb: Vec<f64> = (0..lb)
        .map(|b| {
            (0..la)
                .flat_map(|a| (0..lc).map(move |c| (a, c)))
                .map(|(a, c)| cell(a, b, c))
                .sum::<f64>()
                / (la * lc) as f64
        })
        .collect();
    let mc: Vec<f64> = (0..lc)
        .map(|c| {
            (0..la)
                .flat_map(|a| (0..lb).map(move |b| (a, b)))
                .map(|(a, b)| cell(a, b, c))
                .sum::<f64>()
                / (la * lb) as f64
        })
        .collect();
    let mab = |a: usize, b: usize| (0..lc).map(|c| cell(a, b, c)).sum::<f64>() / lc as f64;
    let mac = |a: usize, c: usize| (0..lb).map(|b| cell(a, b, c)).sum::<f64>() / lb as f64;
    let mbc = |b: usize, c: usize| (0..la).map(|a| cell(a, b, c)).sum::<f64>() / la as f64;
    let rf = r as f64;
    let ss_a = rf * (lb * lc) as f64 * ma.iter().map(|m| (m - grand).powi(2)).sum::<f64>();
    let ss_b = rf * (la * lc) as f64 * mb.iter().map(|m| (m - grand).powi(2)).sum::<f64>();
    let ss_c = rf * (la * lb) as f64 * mc.iter().map(|m| (m - grand).powi(2)).sum::<f64>();
    let mut ss_ab = 0.0;
    let mut ss_ac = 0.0;
    let mut ss_bc = 0.0;
    let mut ss_abc = 0.0;
    let mut ss_e = 0.0;
    let mut ss_t = 0.0;
    for a in 0..la {
        for b in 0..lb {
            ss_ab += (mab(a, b) - ma[a] - mb[b] + grand).powi(2);
        }
        for c in 0..lc {
            ss_ac += (mac(a, c) - ma[a] - mc[c] + grand).powi(2);
        }
    }
    for b in 0..lb {
        for c in 0..lc {
            ss_bc += (mbc(b, c) - mb[b] - mc[c] + grand).powi(2);
        }
    }
    for a in 0..la {
        for b in 0..lb {
            for c in 0..lc {
                let m = cell(a, b, c);
                ss_abc +=
                    (m - mab(a, b) - mac(a, c) - mbc(b, c) + ma[a] + mb[b] + mc[c] - grand).powi(2);
                for v in &y[a][b][c] {
                    ss_e += (v - m).powi(2);
                    ss_t += (v - grand).powi(2);
                }
            }
        }
    }
    ss_ab *= rf * lc as f64;
    ss_ac *= rf * lb as f64;
    ss_bc *= rf * la as f64;
    ss_abc *= rf;
    let (da, db, dc) = (la - 1, lb - 1, lc - 1);
    let mut terms = vec![
        (names[0].to_string(), ss_a, da),
        (names[1].to_string(), ss_b, db),
        (names[2].to_string(), ss_c, dc),
        (format!("{}*{}", names[0], names[1]), ss_ab, da * db),
        (format!("{}*{}", names[0], names[2]), ss_ac, da * dc),
        (format!("{}*{}", names[1], names[2]), ss_bc, db * dc),
    ];
    let (err_ss, err_df) = if r == 1 {
        (ss_abc, da * db * dc)
    } else {
        terms.push((
            format!("{}*{}*{}", names[0], names[1], names[2]),
            ss_abc,
            da * db * dc,
        ));
        (ss_e, la * lb * lc * (r - 1))
    };
    let ms_e = err_ss / err_df as f64;
    let mut rows: Vec<AnovaRow> = terms
        .into_iter()
        .map(|(source, ss, df)| {
            let ms = ss / df as f64;
            let f = ms / ms_e;
            let p = FisherSnedecor::new(df as f64, err_df as f64)
                .map(|d| d.sf(f))
                .unwrap_or(f64::NAN);
            AnovaRow {
                source,
                ss,
                df,
                ms,
                f,
                p,
            }
        })
        .collect();
    rows.push(AnovaRow {
        source: "Error".into(),
        ss: err_ss,
        df: err_df,
        ms: ms_e,
        f: f64::NAN,
        p: f64::NAN,
    });
    rows.push(AnovaRow {
        source: "Total".into(),
        ss: ss_t,
        df: la * lb * lc * r - 1,
        ms: f64::NAN,
        f: f64::NAN,
        p: f64::NAN,
    });
    Some(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ci_of_a_known_sample() {
        // Mean 3, s = √2.5, t(0.975, 4) = 2.7764: half-width 2.7764·√(2.5/5) = 1.9632.
        let (m, h) = mean_ci(&[1.0, 2.0, 3.0, 4.0, 5.0]);
        assert!((m - 3.0).abs() < 1e-12 && (h - 1.9632).abs() < 1e-3);
        assert_eq!(mean_ci(&[2.0, 2.0]), (2.0, 0.0));
    }

    /// A 2×2×2 design with 2 replicates, checked against the textbook decomposition: the sums
    /// of squares add up to the total, and a pure A effect shows only in A.
    #[test]
    fn anova_partitions_the_total_and_finds_a_pure_effect() {
        let mut y = vec![vec![vec![vec![0.0; 2]; 2]; 2]; 2];
        let noise = [
            0.3, -0.1, 0.2, -0.4, 0.1, 0.0, -0.2, 0.5, 0.3, -0.3, 0.05, -0.05, 0.2, -0.2, 0.1, -0.1,
        ];
        let mut k = 0;
        for (a, ya) in y.iter_mut().enumerate() {
            for yb in ya.iter_mut() {
                for yc in yb.iter_mut() {
                    for v in yc.iter_mut() {
                        *v = 10.0 * a as f64 + noise[k];
                        k += 1;
                    }
                }
            }
        }
        let rows = anova3(["A", "B", "C"], &y).unwrap();
        let total = rows.last().unwrap().ss;
        let parts: f64 = rows[..rows.len() - 1].iter().map(|r| r.ss).sum();
        assert!((total - parts).abs() < 1e-9 * total.max(1.0));
        assert_eq!(rows.len(), 9);
        assert!(rows[0].p < 1e-6, "A is the effect");
        assert!(rows[1].p > 0.05 && rows[2].p > 0.05);
        assert_eq!(rows[7].df, 8);
        assert_eq!(rows[8].df, 15);
    }
}
