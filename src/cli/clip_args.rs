//! The clip-selection flags `chad train` and `chad interpolate` share: `--crop` and `--range`.

use std::path::Path;

use anyhow::Context;

use chad::video::{self, Crop};

/// A `--crop` value; `full` is the whole frame of `clip` (its upright size), the rectangle the
/// editor's default crop is.
pub fn parse_crop(s: &str, clip: &Path) -> anyhow::Result<Crop> {
    if s == "center" || s == "centre" {
        return Ok(Crop::Center);
    }
    if s == "full" {
        let info = video::survey_source(clip).with_context(|| format!("reading {}", clip.display()))?;
        return Ok(Crop::Rect { x: 0, y: 0, w: info.width, h: info.height });
    }
    // X,Y,WxH: a rectangle.
    if let [x, y, wh] = s.split(',').map(str::trim).collect::<Vec<_>>()[..] {
        if let Some((w, h)) = wh.split_once(['x', 'X']) {
            let v: Vec<u32> = [x, y, w, h]
                .iter()
                .map(|p| p.parse::<u32>())
                .collect::<Result<_, _>>()
                .with_context(|| format!("--crop `{s}`: expected X,Y,WxH with whole pixels"))?;
            anyhow::ensure!(v[2] > 0 && v[3] > 0, "--crop `{s}`: the rectangle has no area");
            return Ok(Crop::Rect { x: v[0], y: v[1], w: v[2], h: v[3] });
        }
    }
    let v: Vec<u32> = s
        .split(',')
        .map(|p| p.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--crop `{s}`: expected `full`, `center`, X,Y,SIZE[,MARGIN] or X,Y,WxH"))?;
    match v[..] {
        [x, y, size] => Ok(Crop::Box { x, y, size, margin: 0 }),
        [x, y, size, margin] => Ok(Crop::Box { x, y, size, margin }),
        _ => anyhow::bail!("--crop `{s}`: expected `full`, `center`, X,Y,SIZE[,MARGIN] or X,Y,WxH"),
    }
}

/// A `--range FIRST:LAST` value (inclusive).
pub fn parse_range(s: &str) -> anyhow::Result<(u32, u32)> {
    let (a, b) = s.split_once(':').with_context(|| format!("--range `{s}`: expected FIRST:LAST"))?;
    let (a, b) = (a.trim().parse::<u32>()?, b.trim().parse::<u32>()?);
    anyhow::ensure!(a <= b, "--range `{s}`: FIRST must not exceed LAST");
    Ok((a, b))
}
