//! Ground for a walk of any length in any direction, graded by what it asks of a gait: flat (an
//! unbounded plane in practice), rough (seeded heights at the corners of 5 cm cells), tiles
//! (20 cm tiles, each at its own height, as the paper's tiled ground), pavement (smooth ground
//! turning rough along the way), a slope, and steps. Every ground but flat is a function of world
//! position; the simulator keeps a finite heightfield patch of it under the robot and re-centres
//! it before the robot nears its edge, so the field never runs out and never changes under a
//! foot (heights come from the world cell, wherever the patch is).

use serde::{Deserialize, Serialize};

/// The simulated ground.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Terrain {
    /// A flat floor at height 0.
    #[default]
    Flat,
    /// Heights uniform in ±`amplitude` (m) at the corners of `cell` × `cell` (m) cells, from `seed`.
    Rough {
        /// Seed of the heights.
        seed: u64,
        /// Heights within ±amplitude, m.
        amplitude: f64,
        /// Cell size, m.
        cell: f64,
    },
    /// Steps of `height` (m) every `length` (m) along x, up then down, so the ground stays
    /// bounded; flat for `length` either side of the start.
    Steps {
        /// Step height, m.
        height: f64,
        /// Step length, m.
        length: f64,
    },
    /// Square tiles of side `size` (m), each flat at its own height uniform in ±`amplitude`
    /// (m), from `seed`.
    Tiles {
        /// Seed of the heights.
        seed: u64,
        /// Heights within ±amplitude, m.
        amplitude: f64,
        /// Side of a tile, m.
        size: f64,
    },
    /// Smooth for the first `smooth` m along x, then rough ground whose amplitude grows
    /// linearly to `amplitude` over the next `ramp` m and stays there (the paper's Fig. 4c–d).
    Pavement {
        /// Seed of the heights.
        seed: u64,
        /// Heights within ±amplitude once fully rough, m.
        amplitude: f64,
        /// Smooth stretch from x = 0, m.
        smooth: f64,
        /// Length over which it turns rough, m.
        ramp: f64,
    },
    /// A plane rising along x at `degrees`.
    Slope {
        /// Inclination, degrees (negative: falling along x).
        degrees: f64,
    },
}

/// A terrain name that is not one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownTerrain(pub String);

impl std::fmt::Display for UnknownTerrain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "unknown terrain `{}`: expected flat, rough[:H], tiles[:H], pavement[:H], slope:DEG or \
             steps, H a height in cm, mm or m (rough:1.5cm), DEG in degrees (slope:5)",
            self.0
        )
    }
}

impl std::error::Error for UnknownTerrain {}

impl Terrain {
    /// The default rough ground: ±1.5 cm per 5 cm cell.
    pub fn rough(seed: u64) -> Self {
        Terrain::Rough {
            seed,
            amplitude: 0.015,
            cell: 0.05,
        }
    }

    /// The default steps: 2 cm every 1 m.
    pub fn steps() -> Self {
        Terrain::Steps {
            height: 0.02,
            length: 1.0,
        }
    }

    /// Parses a terrain spec as the CLI takes it: `flat`, `rough` (= `rough:1.5cm`),
    /// `rough:H`, `tiles` (= `tiles:1cm`), `tiles:H`, `pavement` (= `pavement:1.5cm`),
    /// `pavement:H`, `slope:DEG`, `steps`; `seed` seeds the heights.
    ///
    /// ```
    /// use sim::Terrain;
    /// assert_eq!(Terrain::named("rough:1.5cm", 3).unwrap(), Terrain::rough(3));
    /// assert_eq!(Terrain::named("rough:15mm", 3).unwrap(), Terrain::rough(3));
    /// assert!(matches!(Terrain::named("tiles:0.5cm", 1).unwrap(), Terrain::Tiles { size: 0.2, .. }));
    /// assert_eq!(Terrain::named("slope:5", 1).unwrap(), Terrain::Slope { degrees: 5.0 });
    /// assert!(Terrain::named("rough:deep", 1).unwrap_err().to_string().contains("rough:1.5cm"));
    /// ```
    pub fn named(spec: &str, seed: u64) -> Result<Self, UnknownTerrain> {
        let bad = || UnknownTerrain(spec.to_string());
        let (kind, arg) = match spec.split_once(':') {
            Some((k, a)) => (k, Some(a)),
            None => (spec, None),
        };
        let height = |default: f64| arg.map_or(Ok(default), |a| parse_height(a).ok_or_else(bad));
        Ok(match kind {
            "flat" if arg.is_none() => Terrain::Flat,
            "steps" if arg.is_none() => Terrain::steps(),
            "rough" => Terrain::Rough {
                seed,
                amplitude: height(0.015)?,
                cell: 0.05,
            },
            "tiles" => Terrain::Tiles {
                seed,
                amplitude: height(0.01)?,
                size: 0.2,
            },
            "pavement" => Terrain::Pavement {
                seed,
                amplitude: height(0.015)?,
                smooth: 2.0,
                ramp: 6.0,
            },
            "slope" => {
                let degrees: f64 = arg
                    .map(|a| a.strip_suffix("deg").unwrap_or(a))
                    .and_then(|a| a.parse().ok())
                    .filter(|d: &f64| d.abs() <= 30.0)
                    .ok_or_else(bad)?;
                Terrain::Slope { degrees }
            }
            _ => return Err(bad()),
        })
    }

    /// Grid spacing of the heightfield patch (m); None for flat ground.
    pub fn cell(&self) -> Option<f64> {
        match self {
            Terrain::Flat => None,
            Terrain::Rough { cell, .. } => Some(*cell),
            Terrain::Pavement { .. } => Some(0.05),
            Terrain::Steps { .. } => Some(0.02),
            // 20 cm tiles on 4 cm cells: each tile's edge a 4 cm ramp. On a 2 cm grid (2 cm
            // ramps) the feet's contact queries over 4× the triangles cost 15–21 % of the real-time
            // factor against `rough` (docs/RESULTS.md, issue 17).
            Terrain::Tiles { .. } => Some(0.04),
            Terrain::Slope { .. } => Some(0.1),
        }
    }

    /// Height of the ground at world (x, y), m: bilinear between the corners of its cell. The
    /// engines' triangles differ from it inside a cell by up to a quarter of the cell's corner
    /// spread; at the corners, and on flat ground and slopes, it is exact.
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let Some(cell) = self.cell() else { return 0.0 };
        let (u, v) = (x / cell, y / cell);
        let (i, j) = (u.floor(), v.floor());
        let (fu, fv) = (u - i, v - j);
        let (i, j) = (i as i64, j as i64);
        let h = |di, dj| self.corner_height(i + di, j + dj);
        (1.0 - fu) * ((1.0 - fv) * h(0, 0) + fv * h(0, 1))
            + fu * ((1.0 - fv) * h(1, 0) + fv * h(1, 1))
    }

    /// Height of the ground at grid corner (i, j) = world (i·cell, j·cell).
    pub fn corner_height(&self, i: i64, j: i64) -> f64 {
        match *self {
            Terrain::Flat => 0.0,
            Terrain::Rough {
                seed, amplitude, ..
            } => amplitude * (2.0 * unit_hash(seed, i, j) - 1.0),
            Terrain::Steps { height, length } => {
                let x = i as f64 * self.cell().expect("steps have a grid");
                if (x.abs() / length).floor().rem_euclid(2.0) == 1.0 {
                    height
                } else {
                    0.0
                }
            }
            Terrain::Tiles {
                seed,
                amplitude,
                size,
            } => {
                let cell = self.cell().expect("tiles have a grid");
                // A corner on a tile's edge belongs to the tile on its +x, +y side.
                let tile = |k: i64| ((k as f64 * cell) / size + 1e-9).floor() as i64;
                amplitude * (2.0 * unit_hash(seed ^ TILE_SALT, tile(i), tile(j)) - 1.0)
            }
            Terrain::Pavement {
                seed,
                amplitude,
                smooth,
                ramp,
            } => {
                let x = i as f64 * self.cell().expect("pavement has a grid");
                let grade = ((x - smooth) / ramp).clamp(0.0, 1.0);
                grade * amplitude * (2.0 * unit_hash(seed, i, j) - 1.0)
            }
            Terrain::Slope { degrees } => {
                i as f64 * self.cell().expect("a slope has a grid") * degrees.to_radians().tan()
            }
        }
    }
}

/// Mixed into a tiled ground's seed, so tiles and rough ground of one seed differ.
const TILE_SALT: u64 = 0x7113_5EED_0000_0001;

/// "1.5cm", "15mm" or "0.015m": metres, finite, at least 0 and at most 10 cm.
fn parse_height(s: &str) -> Option<f64> {
    let (number, scale) = [("cm", 100.0), ("mm", 1000.0), ("m", 1.0)]
        .into_iter()
        .find_map(|(unit, per_m)| s.strip_suffix(unit).map(|n| (n, per_m)))?;
    let h = number.parse::<f64>().ok()? / scale;
    (h.is_finite() && (0.0..=0.1).contains(&h)).then_some(h)
}

/// Half the side of the heightfield patch an engine keeps under the robot (m), and how far
/// the robot may stray from its centre before the patch is rebuilt around it.
pub(crate) const PATCH_HALF: f64 = 4.0;
const RECENTRE_AT: f64 = 2.0;

/// The square of grid corners an engine holds as its ground: (2·half + 1)² corners around
/// corner (ci, cj). Both engines build it from the same corners, so they stand on the same
/// ground wherever the robot walks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Patch {
    /// The centre corner.
    pub ci: i64,
    /// The centre corner.
    pub cj: i64,
    /// Corners from the centre to an edge.
    pub half: i64,
}

impl Patch {
    /// The patch centred on the corner nearest `centre` (m); None on flat ground.
    pub(crate) fn around(terrain: &Terrain, centre: (f64, f64)) -> Option<Patch> {
        let cell = terrain.cell()?;
        Some(Patch {
            ci: (centre.0 / cell).round() as i64,
            cj: (centre.1 / cell).round() as i64,
            half: (PATCH_HALF / cell).round() as i64,
        })
    }

    /// Corners per side.
    pub(crate) fn side(&self) -> usize {
        (2 * self.half + 1) as usize
    }

    /// Whether a robot at `position` (m) strayed far enough to rebuild the patch around it.
    pub(crate) fn strayed(&self, cell: f64, position: (f64, f64)) -> bool {
        let (dx, dy) = (
            position.0 - self.ci as f64 * cell,
            position.1 - self.cj as f64 * cell,
        );
        dx.abs() > RECENTRE_AT || dy.abs() > RECENTRE_AT
    }
}

impl Terrain {
    /// The lowest the ground is anywhere (m); None for a slope, which has no lowest point.
    #[cfg(feature = "mujoco")]
    pub(crate) fn lowest(&self) -> Option<f64> {
        match *self {
            Terrain::Flat => Some(0.0),
            Terrain::Rough { amplitude, .. }
            | Terrain::Tiles { amplitude, .. }
            | Terrain::Pavement { amplitude, .. } => Some(-amplitude),
            Terrain::Steps { height, .. } => Some(height.min(0.0)),
            Terrain::Slope { .. } => None,
        }
    }

    /// The largest height difference one patch can hold (m): MuJoCo's heightfield scale, fixed
    /// when its model is compiled.
    #[cfg(feature = "mujoco")]
    pub(crate) fn patch_span(&self) -> f64 {
        match *self {
            Terrain::Flat => 0.0,
            Terrain::Rough { amplitude, .. }
            | Terrain::Tiles { amplitude, .. }
            | Terrain::Pavement { amplitude, .. } => 2.0 * amplitude,
            Terrain::Steps { height, .. } => height.abs(),
            Terrain::Slope { degrees } => 2.0 * PATCH_HALF * degrees.to_radians().tan().abs(),
        }
    }

    /// The highest ground within `reach` (m) of the origin. A robot is built above it: a foot
    /// that started below a heightfield's surface would stay trapped under it (rough seed 3
    /// did that when the build height came from the origin's corner alone).
    pub(crate) fn highest_within(&self, reach: f64) -> f64 {
        let Some(cell) = self.cell() else {
            return 0.0;
        };
        let n = (reach / cell).ceil() as i64 + 1;
        let mut highest = f64::NEG_INFINITY;
        for i in -n..=n {
            for j in -n..=n {
                highest = highest.max(self.corner_height(i, j));
            }
        }
        highest
    }
}

/// A uniform number in [0, 1) from (seed, i, j): SplitMix64 over the mixed inputs. Same
/// corner, same height, in every process and on every machine.
fn unit_hash(seed: u64, i: i64, j: i64) -> f64 {
    let mut z = seed
        ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

impl std::fmt::Display for Terrain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Terrain::Flat => f.write_str("flat ground"),
            Terrain::Rough {
                seed,
                amplitude,
                cell,
            } => {
                write!(
                    f,
                    "rough ground (±{:.1} cm per {:.0} cm cell, seed {seed})",
                    amplitude * 100.0,
                    cell * 100.0
                )
            }
            Terrain::Steps { height, length } => {
                write!(f, "steps ({:.0} cm every {length} m)", height * 100.0)
            }
            Terrain::Tiles {
                seed,
                amplitude,
                size,
            } => write!(
                f,
                "tiles (±{:.1} cm, {:.0} cm square, seed {seed})",
                amplitude * 100.0,
                size * 100.0
            ),
            Terrain::Pavement {
                seed,
                amplitude,
                smooth,
                ramp,
            } => write!(
                f,
                "pavement (smooth for {smooth} m, rough to ±{:.1} cm over {ramp} m, seed {seed})",
                amplitude * 100.0
            ),
            Terrain::Slope { degrees } => write!(f, "a {degrees}° slope"),
        }
    }
}
