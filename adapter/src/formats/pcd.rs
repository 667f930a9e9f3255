//! Organized point clouds in the PCD v0.7 format of the Point Cloud Library (`DATA ascii`,
//! `binary` and `binary_compressed`), read with the `pcd-rs` crate: fields `x y z` (metres, the
//! camera's optical frame), any other fields ignored but an integer `label`, which is kept;
//! NaN (or a non-positive z) is a pixel without a return.
//!
//! Before the crate decodes the data, the header and the sizes it announces are checked
//! against the file (an organized `WIDTH × HEIGHT` = `POINTS`, `binary_compressed` sizes that
//! the file holds and that match the fields), so that a damaged or hostile file is an error,
//! never a panic or an allocation it does not back.

use std::io::Cursor;
use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use gpmp_core::belief::camera::Intrinsics;
use pcd_rs::{DataKind, DynReader, Field, PcdMeta, ValueKind};

/// The largest file read (bytes): a 640 × 480 cloud of `x y z rgba` and more is 10 MB, a
/// 4K one a few hundred.
pub const MAX_FILE: u64 = 1 << 30;

/// The most values one field of a point may hold (PCL's largest, a 308-bin FPFH-like
/// histogram, has fewer).
pub const MAX_COUNT: u64 = 1024;

/// The largest image side (pixels): [`Intrinsics`] count in `u16`.
pub const MAX_SIDE: u64 = u16::MAX as u64;

/// An organized cloud: one point per pixel, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct OrganizedCloud {
    /// Columns.
    pub width: u16,
    /// Rows.
    pub height: u16,
    /// `[x, y, z]` in the optical frame (m); NaN where the sensor gave no return.
    pub points: Vec<[f32; 3]>,
    /// The `label` field, where the file has one.
    pub labels: Option<Vec<u32>>,
}

/// Reads an organized PCD file.
pub fn read(path: &Path) -> Result<OrganizedCloud> {
    let len = std::fs::metadata(path)
        .with_context(|| format!("reading {}", path.display()))?
        .len();
    if len > MAX_FILE {
        bail!(
            "{}: {len} bytes, more than the {MAX_FILE} a cloud is read up to",
            path.display()
        );
    }
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    parse(&bytes).with_context(|| format!("{}", path.display()))
}

/// Parses the bytes of an organized PCD file.
pub fn parse(bytes: &[u8]) -> Result<OrganizedCloud> {
    let mut cur = Cursor::new(bytes);
    let meta = PcdMeta::from_reader(&mut cur).map_err(|e| anyhow!("PCD header: {e}"))?;
    let (width, height) = check_meta(&meta, &bytes[cur.position() as usize..])?;
    let field = |name: &str| meta.field_defs.iter().position(|f| f.name == name);
    let (Some(ix), Some(iy), Some(iz)) = (field("x"), field("y"), field("z")) else {
        bail!(
            "the cloud needs fields x, y and z (it has {})",
            names(&meta)
        );
    };
    for i in [ix, iy, iz] {
        let f = &meta.field_defs.fields[i];
        if !matches!(f.kind, ValueKind::F32 | ValueKind::F64) || f.count != 1 {
            bail!(
                "field {} must be one float (F 4 or F 8), not {:?} × {}",
                f.name,
                f.kind,
                f.count
            );
        }
    }
    let il = field("label").filter(|&i| {
        let f = &meta.field_defs.fields[i];
        f.count == 1 && !matches!(f.kind, ValueKind::F32 | ValueKind::F64)
    });
    let n = meta.num_points as usize;
    let mut points = Vec::with_capacity(n);
    let mut labels = il.map(|_| Vec::with_capacity(n));
    let reader = DynReader::from_bytes(bytes).map_err(|e| anyhow!("PCD data: {e}"))?;
    for (k, rec) in reader.enumerate() {
        let rec = rec.map_err(|e| anyhow!("PCD data, point {k}: {e}"))?;
        if k >= n {
            bail!("more points than the header's POINTS {n}");
        }
        let get = |i: usize| rec.0.get(i).and_then(scalar);
        let (Some(x), Some(y), Some(z)) = (get(ix), get(iy), get(iz)) else {
            bail!("point {k}: x, y or z is not a number");
        };
        points.push([x as f32, y as f32, z as f32]);
        if let (Some(l), Some(i)) = (labels.as_mut(), il) {
            // A label out of u32's range is no object's (0, as for no return).
            l.push(
                get(i)
                    .filter(|v| (0.0..=u32::MAX as f64).contains(v))
                    .unwrap_or(0.0) as u32,
            );
        }
    }
    if points.len() != n {
        bail!(
            "the data holds {} points where the header says {n}",
            points.len()
        );
    }
    Ok(OrganizedCloud {
        width,
        height,
        points,
        labels,
    })
}

fn names(meta: &PcdMeta) -> String {
    meta.field_defs
        .iter()
        .map(|f| f.name.as_str())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The header's sizes checked against each other and against `data` (the bytes after it):
/// returns the image's width and height.
fn check_meta(meta: &PcdMeta, data: &[u8]) -> Result<(u16, u16)> {
    if meta.height <= 1 {
        bail!(
            "the cloud is not organized (HEIGHT {}): a depth image needs one point per pixel",
            meta.height
        );
    }
    if meta.width == 0 || meta.width > MAX_SIDE || meta.height > MAX_SIDE {
        bail!(
            "an image of {} × {} pixels (each side 1 to {MAX_SIDE})",
            meta.width,
            meta.height
        );
    }
    if meta.width * meta.height != meta.num_points {
        bail!(
            "WIDTH × HEIGHT = {} × {} but POINTS {}: not one point per pixel",
            meta.width,
            meta.height,
            meta.num_points
        );
    }
    if let Some(f) = meta.field_defs.iter().find(|f| f.count > MAX_COUNT) {
        bail!(
            "field {} has COUNT {}, more than the {MAX_COUNT} a field is read with",
            f.name,
            f.count
        );
    }
    let body = meta
        .field_defs
        .iter()
        .try_fold(0u64, |a, f| {
            a.checked_add(f.kind.byte_size() as u64 * f.count)
        })
        .and_then(|record| meta.num_points.checked_mul(record))
        .ok_or_else(|| {
            anyhow!("the header's fields and points need more bytes than a file holds")
        })?;
    let have = data.len() as u64;
    match meta.data {
        DataKind::Ascii => {}
        DataKind::Binary => {
            if have < body {
                bail!("binary data of {have} bytes, where {body} are needed");
            }
        }
        DataKind::BinaryCompressed => {
            let word = |at: usize| {
                data.get(at..at + 4)
                    .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64)
            };
            let (Some(packed), Some(unpacked)) = (word(0), word(4)) else {
                bail!("binary_compressed data without its two sizes");
            };
            if unpacked != body {
                bail!("binary_compressed data unpacks to {unpacked} bytes, where the fields need {body}");
            }
            if packed > have - 8 {
                bail!(
                    "binary_compressed data of {packed} bytes announced, {} in the file",
                    have - 8
                );
            }
        }
    }
    Ok((meta.width as u16, meta.height as u16))
}

/// A field's single value as a number.
fn scalar(f: &Field) -> Option<f64> {
    Some(match f {
        Field::I8(v) => *v.first()? as f64,
        Field::I16(v) => *v.first()? as f64,
        Field::I32(v) => *v.first()? as f64,
        Field::I64(v) => *v.first()? as f64,
        Field::U8(v) => *v.first()? as f64,
        Field::U16(v) => *v.first()? as f64,
        Field::U32(v) => *v.first()? as f64,
        Field::U64(v) => *v.first()? as f64,
        Field::F32(v) => *v.first()? as f64,
        Field::F64(v) => *v.first()?,
    })
}

/// The most points a pixel may miss its projection by for the cloud to count as the pinhole
/// projection of its grid (pixels, RMS).
pub const MAX_REPROJECTION: f64 = 0.5;

impl OrganizedCloud {
    /// Whether pixel `i` has a return.
    pub fn has_return(&self, i: usize) -> bool {
        let [x, y, z] = self.points[i];
        x.is_finite() && y.is_finite() && z.is_finite() && z > 0.0
    }

    /// The pinhole intrinsics the points were projected with, recovered from the grid: for
    /// each axis the least-squares line `u = fx·x/z + cx` (`v = fy·y/z + cy`) through every
    /// point with a return. An error when fewer than 100 points have one, when they span too
    /// little of the image to tell, or when they miss the line by more than
    /// [`MAX_REPROJECTION`] pixels RMS (a cloud resampled or registered to another camera).
    pub fn intrinsics(&self) -> Result<Intrinsics> {
        let w = self.width as usize;
        let mut axes = [LineFit::default(), LineFit::default()];
        for (i, p) in self.points.iter().enumerate() {
            if !self.has_return(i) {
                continue;
            }
            let z = p[2] as f64;
            axes[0].add(p[0] as f64 / z, (i % w) as f64);
            axes[1].add(p[1] as f64 / z, (i / w) as f64);
        }
        if axes[0].n < 100.0 {
            bail!(
                "{} points with a return: too few to recover the intrinsics (give a camera_info)",
                axes[0].n
            );
        }
        let mut k = [(0.0, 0.0); 2];
        for (j, (a, name)) in axes.iter().zip(["x", "y"]).enumerate() {
            let Some((f, c, rms)) = a.solve() else {
                bail!("the points span too little of the image along {name} to recover its focal length (give a camera_info)");
            };
            if !(f > 0.0) || rms > MAX_REPROJECTION {
                bail!(
                    "the points are not a pinhole projection of their grid along {name} (focal {f:.2} px, {rms:.2} px RMS off it): give a camera_info"
                );
            }
            k[j] = (f, c);
        }
        let k = Intrinsics {
            width: self.width,
            height: self.height,
            fx: k[0].0 as f32,
            fy: k[1].0 as f32,
            cx: k[0].1 as f32,
            cy: k[1].1 as f32,
        };
        k.validate()
            .map_err(|e| anyhow!("recovered intrinsics: {e}"))?;
        Ok(k)
    }

    /// The depth image of the cloud: z in millimetres, 0 where there is no return or z is
    /// beyond what a u16 holds (65.535 m).
    pub fn depth_mm(&self) -> Vec<u16> {
        (0..self.points.len())
            .map(|i| {
                let z = self.points[i][2] * 1000.0;
                if self.has_return(i) && z < u16::MAX as f32 {
                    (z.round() as u16).max(1)
                } else {
                    0
                }
            })
            .collect()
    }
}

/// Running sums of a least-squares line `t = f·s + c`, centred on the first sample so that
/// large offsets do not cost precision.
#[derive(Default)]
struct LineFit {
    n: f64,
    s0: f64,
    t0: f64,
    s: f64,
    t: f64,
    ss: f64,
    st: f64,
    tt: f64,
}

impl LineFit {
    fn add(&mut self, s: f64, t: f64) {
        if self.n == 0.0 {
            (self.s0, self.t0) = (s, t);
        }
        let (s, t) = (s - self.s0, t - self.t0);
        self.n += 1.0;
        self.s += s;
        self.t += t;
        self.ss += s * s;
        self.st += s * t;
        self.tt += t * t;
    }

    /// Slope, intercept and the RMS residual; `None` when the samples' spread in s is too
    /// small to give a slope.
    fn solve(&self) -> Option<(f64, f64, f64)> {
        let (ms, mt) = (self.s / self.n, self.t / self.n);
        let vs = self.ss / self.n - ms * ms;
        let cst = self.st / self.n - ms * mt;
        let vt = self.tt / self.n - mt * mt;
        if !(vs > 1e-8) {
            return None;
        }
        let f = cst / vs;
        let c = mt - f * ms + self.t0 - f * self.s0;
        let rms = (vt - f * cst).max(0.0).sqrt();
        Some((f, c, rms))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w × h` cloud of a plane seen by `k`, with a hole at pixel 5 and a `label` field.
    fn cloud_text(k: &Intrinsics, data: &str) -> (String, Vec<[f32; 3]>) {
        let (w, h) = (k.width as usize, k.height as usize);
        let mut pts = Vec::new();
        let mut body = String::new();
        for i in 0..w * h {
            let (u, v) = ((i % w) as f32, (i / w) as f32);
            let z = 1.0 + 0.01 * u + 0.02 * v;
            let p = if i == 5 {
                [f32::NAN; 3]
            } else {
                [(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z]
            };
            pts.push(p);
            body += &format!("{} {} {} {} 7\n", (i % 3) * 10, p[0], p[1], p[2]);
        }
        let head = format!(
            "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS label x y z rgba\nSIZE 4 4 4 4 4\nTYPE U F F F U\nCOUNT 1 1 1 1 1\nWIDTH {w}\nHEIGHT {h}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {}\nDATA {data}\n",
            w * h
        );
        (head + &body, pts)
    }

    fn k() -> Intrinsics {
        Intrinsics {
            width: 16,
            height: 12,
            fx: 20.0,
            fy: 21.0,
            cx: 7.5,
            cy: 5.5,
        }
    }

    /// The same cloud in the three encodings, written by `pcd-rs`'s own writer.
    fn encoded(kind: DataKind) -> (Vec<u8>, Vec<[f32; 3]>) {
        let (text, pts) = cloud_text(&k(), "ascii");
        if kind == DataKind::Ascii {
            return (text.into_bytes(), pts);
        }
        let read = DynReader::from_bytes(text.as_bytes()).unwrap();
        let meta = read.meta().clone();
        let recs: Vec<_> = read.map(|r| r.unwrap()).collect();
        let mut out = Vec::new();
        {
            let mut w = pcd_rs::WriterInit {
                width: meta.width,
                height: meta.height,
                viewpoint: Default::default(),
                data_kind: kind,
                schema: Some(meta.field_defs.clone()),
                version: None,
            }
            .build_from_writer(Cursor::new(&mut out))
            .unwrap();
            for r in &recs {
                w.push(r).unwrap();
            }
            w.finish().unwrap();
        }
        (out, pts)
    }

    fn same(a: &[[f32; 3]], b: &[[f32; 3]]) -> bool {
        a.iter().zip(b).all(|(p, q)| {
            p.iter()
                .zip(q)
                .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
        })
    }

    #[test]
    fn each_encoding_reads_the_same_points_and_labels() {
        for kind in [
            DataKind::Ascii,
            DataKind::Binary,
            DataKind::BinaryCompressed,
        ] {
            let (bytes, pts) = encoded(kind);
            let c = parse(&bytes).unwrap_or_else(|e| panic!("{kind:?}: {e:#}"));
            assert_eq!((c.width, c.height), (16, 12), "{kind:?}");
            assert!(same(&c.points, &pts), "{kind:?}");
            let labels = c.labels.as_ref().unwrap();
            assert_eq!(&labels[..4], &[0, 10, 20, 0], "{kind:?}");
            assert!(!c.has_return(5) && c.has_return(6), "{kind:?}");
        }
    }

    #[test]
    fn the_intrinsics_come_back_from_the_grid() {
        let (bytes, _) = encoded(DataKind::Binary);
        let got = parse(&bytes).unwrap().intrinsics().unwrap();
        let want = k();
        for (g, w) in [
            (got.fx, want.fx),
            (got.fy, want.fy),
            (got.cx, want.cx),
            (got.cy, want.cy),
        ] {
            assert!((g - w).abs() < 1e-3, "{got:?} vs {want:?}");
        }
        assert_eq!((got.width, got.height), (16, 12));
    }

    #[test]
    fn points_that_are_no_projection_of_their_grid_give_no_intrinsics() {
        let (bytes, _) = encoded(DataKind::Ascii);
        let mut c = parse(&bytes).unwrap();
        // Shuffled along rows: the points no longer lie where their pixels look.
        c.points.reverse();
        let n = c.points.len();
        c.points[..n / 2].rotate_left(7);
        let e = c.intrinsics().unwrap_err().to_string();
        assert!(e.contains("not a pinhole projection"), "{e}");
    }

    #[test]
    fn depth_is_z_in_millimetres_and_zero_without_a_return() {
        let (bytes, pts) = encoded(DataKind::BinaryCompressed);
        let d = parse(&bytes).unwrap().depth_mm();
        assert_eq!(d[5], 0);
        assert_eq!(d[0], (pts[0][2] * 1000.0).round() as u16);
        assert_eq!(d[17], (pts[17][2] * 1000.0).round() as u16);
    }

    #[test]
    fn damaged_files_are_errors() {
        let (text, _) = cloud_text(&k(), "ascii");
        let (bin, _) = encoded(DataKind::Binary);
        let (packed, _) = encoded(DataKind::BinaryCompressed);
        // The compressed body after the header: 8 bytes of sizes, then the packed data.
        let marker = b"DATA binary_compressed\n";
        let head = packed
            .windows(marker.len())
            .position(|w| w == marker)
            .unwrap()
            + marker.len();
        let mut cases: Vec<(&str, Vec<u8>, &str)> = vec![
            (
                "unorganized",
                text.replace("HEIGHT 12", "HEIGHT 1")
                    .replace("WIDTH 16", "WIDTH 192")
                    .into_bytes(),
                "not organized",
            ),
            (
                "points off",
                text.replace("POINTS 192", "POINTS 191").into_bytes(),
                "POINTS",
            ),
            (
                "no z",
                text.replace("FIELDS label x y z rgba", "FIELDS label x y w rgba")
                    .into_bytes(),
                "fields x, y and z",
            ),
            ("truncated binary", bin[..bin.len() - 10].to_vec(), "bytes"),
            (
                "truncated ascii",
                text.as_bytes()[..text.len() - 40].to_vec(),
                "",
            ),
            (
                "packed short",
                packed[..packed.len() - 10].to_vec(),
                "announced",
            ),
            ("empty", Vec::new(), "header"),
            (
                "huge count",
                text.replace("COUNT 1 1 1 1 1", "COUNT 1 1 1 1 99999999999999999")
                    .into_bytes(),
                "COUNT",
            ),
        ];
        let mut wrong_size = packed.clone();
        wrong_size[head + 4..head + 8].copy_from_slice(&1000u32.to_le_bytes());
        cases.push(("unpacked size", wrong_size, "unpacks to 1000"));
        let mut garbage = packed.clone();
        for b in &mut garbage[head + 8..] {
            *b = 0xE0;
        }
        cases.push(("garbage", garbage, ""));
        for (name, bytes, says) in cases {
            match parse(&bytes) {
                Ok(_) => panic!("{name}: read"),
                Err(e) => assert!(format!("{e:#}").contains(says), "{name}: {e:#}"),
            }
        }
    }
}
