//! Ground for a walk of any length in any direction: flat (an unbounded plane in practice), rough
//! (a seeded heightfield) and steps. Rough and stepped ground are a function of world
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
}

/// A terrain name that is not one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownTerrain(pub String);

impl std::fmt::Display for UnknownTerrain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "unknown terrain `{}`: expected flat, rough or steps",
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

    /// Parses `flat`, `rough` or `steps` (the CLI's names); `seed` seeds rough ground.
    pub fn named(name: &str, seed: u64) -> Result<Self, UnknownTerrain> {
        match name {
            "flat" => Ok(Terrain::Flat),
            "rough" => Ok(Terrain::rough(seed)),
            "steps" => Ok(Terrain::steps()),
            other => Err(UnknownTerrain(other.to_string())),
        }
    }

    /// Grid spacing of the heightfield patch (m); None for flat ground.
    pub fn cell(&self) -> Option<f64> {
        match self {
            Terrain::Flat => None,
            Terrain::Rough { cell, .. } => Some(*cell),
            Terrain::Steps { .. } => Some(0.02),
        }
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
        }
    }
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
    /// The lowest and highest the ground can be anywhere (m): MuJoCo's heightfield scale.
    #[cfg(feature = "mujoco")]
    pub(crate) fn height_range(&self) -> (f64, f64) {
        match *self {
            Terrain::Flat => (0.0, 0.0),
            Terrain::Rough { amplitude, .. } => (-amplitude, amplitude),
            Terrain::Steps { height, .. } => (height.min(0.0), height.max(0.0)),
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
        }
    }
}
